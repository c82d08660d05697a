"""The segment line search's candidate order, with and without the joints' part."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from modan_usd.solvers.motion.line_search import Backtracking, frame_merits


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


@pytest.mark.parametrize("nv", [3, 8, 12, 54, 130])
def test_frame_merits_are_the_numpy_row_sums_bit_for_bit(nv):
    rng = np.random.default_rng(nv)
    F = 25
    res = rng.normal(size=(F, 6)) * 10.0 ** rng.uniform(-4, 4, size=(F, 6))
    tau_wanted = rng.normal(size=(F, nv)) * 50.0
    tau = np.clip(tau_wanted, -40.0, 40.0)
    tau_wanted[3] = tau[3]  # a frame with no excess
    ev = SimpleNamespace(root_residual=res, torque_excess=tau_wanted - tau)
    for ell, w in ((1.0, 1.0), (0.7, 3.0)):
        expected = (np.sum(res[:, :3] ** 2, axis=1) + np.sum(res[:, 3:] ** 2, axis=1) / ell**2
                    + np.sum(ev.torque_excess**2, axis=1) * (w / ell) ** 2)
        assert np.array_equal(frame_merits(ev, ell, w), expected)


def test_a_segments_window_holds_every_frame_merit_its_frames_change():
    """The real evaluation as the judge: move one free frame, see which frames' merits change.

    On the benchmark's 30-frame walk with kept keys the last two frames are held and the last segment ends
    at frame 27: the end frame's acceleration is its neighbour's (a_29 = a_28), so m_29 depends on q_27 too.
    """
    import motions

    from modan_usd.solvers.motion import OptimizeOptions, detect_contacts_at_keys
    from modan_usd.solvers.motion.relaxation import Relaxation

    kin = motions.humanoid(54)
    short = motions.cut(motions.walk(kin, steps=2), 30)
    run = Relaxation(kin, short, detect_contacts_at_keys(kin, short), OptimizeOptions(), 0.5)
    seg, F = run.segments, short.n_frames
    base = frame_merits(run.evaluator.evaluate(run.Q, run.fps, slot=1), run.ell, 3.0)
    base = frame_merits(run.evaluator.evaluate(run.Q, run.fps, slot=1), run.ell, 3.0)  # same warm start as below
    free = np.flatnonzero(seg.index >= 0)
    assert F - 3 in free and F - 2 not in free  # the case the windows once missed
    for j in sorted({free[0], free[1], free[-2], free[-1], F // 2} & set(free)):
        Q = run.Q.copy()
        Q[j, :3] += 1e-4  # the root, m
        Q[j, 7:10] += 1e-3  # a few joint coordinates, rad
        m = frame_merits(run.evaluator.evaluate(Q, run.fps, slot=1), run.ell, 3.0)
        changed = np.flatnonzero(np.abs(m - base) > 1e-9 * (1.0 + base))
        s = seg.index[j]
        assert changed.size and changed.min() >= seg.low[s] and changed.max() < seg.high[s], (j, changed, s)
        base = frame_merits(run.evaluator.evaluate(run.Q, run.fps, slot=1), run.ell, 3.0)
