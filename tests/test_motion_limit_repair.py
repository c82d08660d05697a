"""The torque-limit repair after the passes (modan_usd.solvers.motion.limit_repair).

The backflip's passes end with the lumbar spine and the shoulders a few per cent over their limits (joints
no contact acts on, see docs/motion.md); the repair must bring them within, keep every other required
result, and not run at all on motions that need no repair.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_optimize import case

from modan_usd.solvers.motion import ContactSchedule, OptimizeOptions, compute_metrics, optimize_motion
from modan_usd.solvers.motion.limit_repair import RepairSettings, free_joint_excess, pass_evaluator
from modan_usd.solvers.motion.relaxation import Relaxation


@pytest.mark.parametrize("keys", ["keep", "replace"])
def test_the_repair_brings_the_backflip_within_its_limits(keys):
    *_, before, result, after = case("backflip", keys)
    log = result.repairs
    assert log, "the passes left no violation: this test no longer tests the repair"
    assert log[0].violations > 0
    assert after.torque_violations == 0
    assert all(b.merit < a.merit for a, b in zip(log, log[1:], strict=False))  # every kept round lowers it
    assert all(r.damping > 0.0 for r in log)  # it ended because nothing was left over, not stuck
    assert "torque-limit repair" in result.message
    # the guard: a kept round raises the final residual's (weighted) sum of squares by at most 5 %
    w2 = 1.0 / OptimizeOptions().distribution.length_scale_m ** 2
    sq = [r.residual_rms_force_N ** 2 + w2 * r.residual_rms_torque_Nm ** 2 for r in log]
    assert all(b <= 1.05 * a * (1 + 1e-9) for a, b in zip(sq, sq[1:], strict=False))
    assert after.root_force_rms_N ** 2 + w2 * after.root_torque_rms_Nm ** 2 <= 1.05 ** len(log) * sq[0]


@pytest.mark.parametrize("name", ["vertical_jump", "walk", "stand_up"])
def test_motions_within_their_limits_are_not_repaired(name):
    *_, result, after = case(name)
    assert result.repairs == ()
    assert after.torque_violations == 0


def test_without_the_repair_the_passes_leave_what_its_first_round_found():
    """Disabled, the run is the passes alone: the violations its log starts from, no repair record."""
    kin, motion, schedule, _, result, _ = case("backflip", "replace")
    options = OptimizeOptions(keys="replace", limit_repair=RepairSettings(enabled=False))
    alone = optimize_motion(kin, motion, schedule, options)
    assert alone.repairs == () and "repair" not in alone.message
    assert alone.iterations == result.iterations  # the passes are the same
    metrics = compute_metrics(kin, alone.motion, schedule, reference=motion.keyframes())
    assert metrics.torque_violations == result.repairs[0].violations > 0


def test_a_span_evaluates_its_inner_frames_as_the_whole_motion_does():
    """The repair's finite differences evaluate only the frames around the violations: on every frame
    but the span's first and last (one-sided differences there) the outputs equal the whole motion's."""
    kin, motion, schedule, _, result, _ = case("backflip", "replace")
    run = Relaxation(kin, motion, schedule, OptimizeOptions(keys="replace"), 0.5)
    Q = result.motion.Q
    whole = pass_evaluator(run, schedule).evaluate(Q, motion.fps, inertia=False)
    span = slice(12, 40)  # contact, take-off and flight frames
    part = ContactSchedule(schedule.points, schedule.active[span],
                           None if schedule.sliding is None else schedule.sliding[span])
    inner = pass_evaluator(run, part).evaluate(Q[span], motion.fps, inertia=False)
    np.testing.assert_allclose(inner.root_residual[1:-1], whole.root_residual[span][1:-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(inner.tau_wanted[1:-1], whole.tau_wanted[span][1:-1], rtol=0, atol=1e-6)


def test_the_excess_counts_only_joints_no_contact_acts_on():
    """On the plain interpolation of the backflip both kinds are over their limits: the joints a contact
    acts on (the distribution's) count zero, the others (lumbar spine, shoulders) their torque above the limit."""
    kin, motion, schedule, _, result, _ = case("backflip", "keep")
    run = Relaxation(kin, motion, schedule, OptimizeOptions(), 0.5)
    ev = run.final_evaluator.evaluate(motion.Q, motion.fps, inertia=False)
    layout = run.layout
    act, limit = layout.actuated_v, layout.torque_limit_nm[layout.actuated_v]
    over = np.zeros(ev.tau_wanted.shape, dtype=bool)
    over[:, act] = np.abs(ev.tau_wanted[:, act]) > limit * (1 + 1e-4)
    moved = np.abs(ev.distribution.generalized_N) > 1e-6
    assert (over & moved).any() and (over & ~moved).any()  # both kinds are there to tell apart
    excess = free_joint_excess(run, ev)
    assert not excess[moved].any()
    expected = np.abs(ev.tau_wanted) - layout.torque_limit_nm
    np.testing.assert_allclose(excess[over & ~moved], expected[over & ~moved])
    assert not excess[~over].any()
    # after the repair nothing is left over
    assert not free_joint_excess(run, run.final_evaluator.evaluate(result.motion.Q, motion.fps, inertia=False)).any()


def test_progress_receives_the_passes_then_the_repair_rounds():
    kin, motion, schedule, _, result, _ = case("backflip", "replace")
    seen: list = []
    again = optimize_motion(kin, motion, schedule, OptimizeOptions(keys="replace"), progress=seen.append)
    assert seen == [*again.iterations, *again.repairs]
    assert again.repairs == result.repairs  # the same run, record for record
