"""A line-search retry's evaluation (only the frames whose q, v, a changed) is the full evaluation, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from motions import humanoid, vertical_jump, walk

from modan_usd.solvers.motion import detect_contacts_at_keys
from modan_usd.solvers.motion.evaluation import Evaluator
from modan_usd.solvers.motion.layout import joint_layout


@pytest.mark.parametrize("make", [walk, vertical_jump])
def test_evaluation_like_the_last_one_recomputes_only_what_changed(make):
    kin = humanoid()
    out = make(kin)
    motion = out[0] if isinstance(out, tuple) else out
    schedule = detect_contacts_at_keys(kin, motion)
    layout = joint_layout(kin)
    Q0 = motion.Q
    Q1 = Q0.copy()
    F = Q1.shape[0]
    a, b = F // 3, F // 3 + 4  # a few frames move, as one segment's retry moves them
    Q1[a:b, 7:] += 1e-3
    evaluator = Evaluator(kin, layout, schedule)
    first = evaluator.evaluate(Q0, motion.fps, slot=1)
    again = evaluator.evaluate(Q1, motion.fps, slot=1, like=(first, Q0))
    fresh = Evaluator(kin, layout, schedule)
    fresh._free = first.distribution.free_sets  # the same warm start
    full = fresh.evaluate(Q1, motion.fps, slot=1)
    for name in ("V", "A", "tau_wanted", "tau", "delta", "root_residual", "force_rows"):
        np.testing.assert_array_equal(getattr(again, name), getattr(full, name), err_msg=name)
    np.testing.assert_array_equal(again.sweep.g, full.sweep.g)
    for name in ("forces_N", "generalized_N", "remainder", "free_sets", "root_columns"):
        np.testing.assert_array_equal(getattr(again.distribution, name), getattr(full.distribution, name),
                                      err_msg=name)
    moved = np.any(again.V != first.V, axis=1) | np.any(again.A != first.A, axis=1)
    assert moved.sum() < F  # some frames were taken from the last evaluation
