"""The segment line search's candidate order, with and without the joints' part."""

from __future__ import annotations

import numpy as np

from modan_usd.solvers.motion.line_search import Backtracking, segments


def _walk(search: Backtracking, segment: int) -> list[tuple[float, float]]:
    """The candidates ``segment`` goes through when its window never improves (the others always do)."""
    seen = []
    while True:
        seen.append(tuple(search.factors[segment]))
        if search.dropped[segment]:
            return seen
        ok = np.ones(search.at.size, dtype=bool)
        ok[segment] = False
        search.update(ok)


def test_a_segment_tries_the_step_without_its_joints_before_halving():
    assert _walk(Backtracking(2, 2), 1) == [(1, 1), (1, 0), (0.5, 0.5), (0.5, 0), (0.25, 0.25), (0.25, 0), (0, 0)]


def test_a_segment_with_a_minor_joint_part_only_halves():
    search = Backtracking(3, 2, minor=np.array([False, True, False]))
    assert _walk(search, 1) == [(1, 1), (0.5, 0.5), (0.25, 0.25), (0, 0)]
    assert (search.at[[0, 2]] == 0).all()  # the others stay at their full step


def test_largest_is_per_segment_over_its_run():
    free = np.array([False, True, True, False, True, True, True, False])
    seg = segments(free, np.zeros(free.size, dtype=bool))
    x = np.array([9.0, 1.0, 3.0, 9.0, 2.0, 5.0, 4.0, 9.0])
    np.testing.assert_array_equal(seg.largest(x), [3.0, 5.0])
