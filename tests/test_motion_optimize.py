"""The relaxed ID/FD optimization: the required results of the issue, convergence, reports and bad input.

Each test motion of ``tests/motions.py`` is interpolated linearly at 30 fps ("plain interpolation"),
its foot (and seat) contacts are detected at the keys, and it is optimized with default settings.
Where a required result is not reached the test is marked xfail with the measured number; nothing
is loosened silently.
"""

from __future__ import annotations

from functools import cache

import motions
import numpy as np
import pytest

from modan_usd.errors import InputError
from modan_usd.solvers.motion import (
    ContactSchedule,
    Keyframes,
    Motion,
    OptimizeOptions,
    OptimizeStatus,
    RepairSettings,
    compute_metrics,
    detect_contacts_at_keys,
    foot_contact_points,
    interpolate_configurations,
    optimize_motion,
)
from modan_usd.solvers.motion.friction import DistributionSettings

G = 9.80665
MOTIONS = ("vertical_jump", "walk", "stand_up", "backflip")
FLIGHT = ("vertical_jump", "backflip")

# measured on this machine with the default settings; see docs/motion.md ("Results")
KNOWN: dict[tuple[str, str, str], str] = {}  # (motion, keys, result) -> the measured shortfall


@cache
def case(name: str, keys: str = "keep"):
    kin = motions.humanoid()
    out = getattr(motions, name)(kin)
    motion, extra = out if isinstance(out, tuple) else (out, ())
    points = foot_contact_points(kin) + tuple(extra)
    schedule = detect_contacts_at_keys(kin, motion, points=points)
    before = compute_metrics(kin, motion, schedule)
    result = optimize_motion(kin, motion, schedule, OptimizeOptions(keys=keys))
    after = compute_metrics(kin, result.motion, schedule, reference=motion.keyframes())
    return kin, motion, schedule, before, result, after


def _xfail_if_known(request, name, keys, what):
    reason = KNOWN.get((name, keys, what))
    if reason:
        request.applymarker(pytest.mark.xfail(reason=reason, strict=False))


@pytest.mark.parametrize("keys", ["keep", "replace"])
@pytest.mark.parametrize("name", MOTIONS)
def test_root_residual_drops_by_90_percent(request, name, keys):
    _xfail_if_known(request, name, keys, "residual")
    *_, before, result, after = case(name, keys)
    assert after.root_force_rms_N <= 0.1 * before.root_force_rms_N, result.message
    assert after.root_torque_rms_Nm <= 0.1 * before.root_torque_rms_Nm, result.message


@pytest.mark.parametrize("name", MOTIONS)
def test_kept_keys_move_at_most_1_mm(name):
    after = case(name)[-1]
    assert after.key_deviation_mm <= 1.0


@pytest.mark.parametrize("name", MOTIONS)
def test_no_joint_leaves_its_range(name):
    assert case(name)[-1].range_violations == 0


@pytest.mark.parametrize("name", MOTIONS)
def test_no_torque_above_its_limit(request, name):
    _xfail_if_known(request, name, "keep", "torque")
    assert case(name)[-1].torque_violations == 0


@pytest.mark.parametrize("keys", ["keep", "replace"])
def test_joints_the_contacts_can_relieve_end_within_their_limits(keys):
    """The backflip's take-off asks for more moment than the balls of the feet give: only the toe tips can, and
    the limit rows' aims go below zero until the toes are on their 28 N m (they were 60 % over with the aims
    held at zero or above); the root residual takes the rest. No over-limit joint is one a contact acts on."""
    from modan_usd.solvers.motion.evaluation import Evaluator
    from modan_usd.solvers.motion.layout import joint_layout

    kin, motion, schedule, before, result, after = case("backflip", keys)
    layout = joint_layout(kin)
    ev = Evaluator(kin, layout, schedule).evaluate(result.motion.Q, motion.fps, inertia=False)
    names = [kin.model.names[j] for j in range(kin.model.njoints)]
    toes = [int(kin.model.joints[j].idx_v) for j, n in enumerate(names) if n.endswith("ToeBase")]
    assert len(toes) == 2
    limit = layout.torque_limit_nm[toes]
    assert (np.abs(ev.tau_wanted[:, toes]) <= limit * (1 + 1e-4)).all()
    if keys == "keep":  # the held take-off key: on the limit (replaced, the torque-limit repair moves it)
        assert np.isclose(np.abs(ev.tau_wanted[24, toes]), limit, rtol=1e-3).all()
    over = np.abs(ev.tau_wanted[:, layout.actuated_v]) > layout.torque_limit_nm[layout.actuated_v] * (1 + 1e-4)
    moved_by_contacts = np.abs(ev.distribution.generalized_N[:, layout.actuated_v]) > 1e-6
    assert not (over & moved_by_contacts).any()


def test_a_pass_that_lowers_no_merit_damps_the_root_step_and_goes_on():
    """Levenberg-Marquardt on the root step: the backflip's replaced keys reach passes where no step lowers the
    merit (the run used to end there, at pass 14, 23 torque violations); such a pass keeps the motion (step 0
    in the log) and the next passes step again with a more damped root step."""
    *_, result, after = case("backflip", "replace")
    log = result.iterations
    stalled = [i for i, r in enumerate(log[:-1]) if r.step == 0.0]
    assert stalled
    assert any(log[i + 1].step > 0.0 or log[i + 2].step > 0.0 for i in stalled if i + 2 < len(log))
    merits = [r.merit for r in log]
    assert all(b <= a for a, b in zip(merits, merits[1:], strict=False))
    assert all(log[i + 1].merit == log[i].merit for i in stalled)  # (a record holds the merit its pass started at)
    assert len(log) > stalled[0] + 10


@pytest.mark.parametrize("name", ["walk", "stand_up"])
def test_limit_rows_move_their_aims_until_no_joint_is_over(name):
    """The single weighted limit solve leaves the push-off toes a little over 28 N m (the compromise with
    the root rows); moving the aims puts them on the limit and the root residual grows only a little."""
    from dataclasses import replace

    from modan_usd.solvers.motion.evaluation import Evaluator
    from modan_usd.solvers.motion.friction import DistributionSettings
    from modan_usd.solvers.motion.layout import joint_layout

    kin, motion, schedule, before, result, after = case(name)
    layout = joint_layout(kin)
    act, limit = layout.actuated_v, layout.torque_limit_nm[layout.actuated_v]
    out = {}
    for updates in (0, DistributionSettings().limit_updates):
        settings = replace(DistributionSettings(), limit_updates=updates)
        ev = Evaluator(kin, layout, schedule, settings).evaluate(result.motion.Q, motion.fps, inertia=False)
        out[updates] = ev
    weighted, exact = out[0], out[DistributionSettings().limit_updates]
    assert (np.abs(weighted.tau_wanted[:, act]) > limit * 1.001).any()
    assert (np.abs(exact.tau_wanted[:, act]) <= limit * (1 + 1e-4)).all()
    rms = [np.sqrt(np.mean(np.sum(e.root_residual[:, :3] ** 2, axis=1))) for e in (weighted, exact)]
    assert rms[1] <= 1.2 * rms[0] + 0.1


@pytest.mark.parametrize("name", MOTIONS)
def test_planted_feet_do_not_skate_or_sink(name):
    after = case(name)[-1]
    assert after.skate_mm_per_frame <= 2.0
    assert after.penetration_mm <= 2.0
    assert after.friction_violations == 0


@pytest.mark.parametrize("name", FLIGHT)
def test_flight_falls_with_g(request, name):
    _xfail_if_known(request, name, "keep", "flight")
    kin, motion, schedule, before, result, after = case(name)
    assert schedule.flight.any()
    assert after.flight_com_accel_error_mps2 <= 0.3
    assert before.flight_com_accel_error_mps2 > 5.0  # plain interpolation does not


@pytest.mark.parametrize("k", [0.1, 0.3, 0.5, 0.9])
def test_every_relaxation_converges_or_says_so(k):
    kin = motions.humanoid()
    motion = motions.vertical_jump(kin)
    result = optimize_motion(kin, motion, options=OptimizeOptions(relaxation=k, max_iter=150))
    log = result.iterations
    assert all(np.isfinite([r.correction_sq, r.merit, r.residual_rms_force_N]).all() for r in log)
    assert np.isfinite(result.motion.Q).all() and np.isfinite(result.root_residual).all()
    merits = [r.merit for r in log]
    assert all(b <= a for a, b in zip(merits, merits[1:], strict=False))  # the line search never goes up
    if result.status is OptimizeStatus.CONVERGED:
        assert log[-1].correction_sq < 1e-6 < log[0].correction_sq
    else:
        assert result.status in (OptimizeStatus.ITERATION_LIMIT, OptimizeStatus.INFEASIBLE)
        assert result.message.startswith(result.status.value)
    assert result.status is not OptimizeStatus.DIVERGED


def test_segments_no_step_improves_do_not_hold_the_run_open():
    # on the benchmark's 30-frame walk, k = 0.8 leaves two stance segments whose every step factor raises
    # their window's merit: their correction stayed at 1.7e-6 and the run used all its passes
    kin = motions.humanoid(54)
    short = motions.cut(motions.walk(kin, steps=2), 30)
    result = optimize_motion(kin, short, detect_contacts_at_keys(kin, short), OptimizeOptions(relaxation=0.8))
    log = result.iterations
    assert result.status is OptimizeStatus.CONVERGED and len(log) < 30
    assert log[-1].correction_sq < 1e-6 < log[-1].correction_sq + log[-1].stuck_correction_sq
    assert all(r.stuck_correction_sq == 0.0 for r in log[:3])


def test_segments_barely_moved_do_not_hold_the_run_open():
    # the stand-up with kept keys: from pass 14 its seated segments take at most 1/16 of their relaxed step
    # (what they ask for cannot be taken with the keys held); without the rule the run crawled on to the
    # 100-pass limit (2.7 s) for 1.6 more points of residual reduction
    _, _, _, before, result, after = case("stand_up", "keep")
    log = result.iterations
    assert result.status is OptimizeStatus.INFEASIBLE and len(log) < 30
    assert log[-1].correction_sq < 1e-6 < log[-1].correction_sq + log[-1].stuck_correction_sq
    assert after.root_force_rms_N <= 0.1 * before.root_force_rms_N


def test_iteration_log_and_progress():
    kin = motions.humanoid()
    motion = motions.walk(kin)
    seen = []
    result = optimize_motion(kin, motion, options=OptimizeOptions(max_iter=5), progress=seen.append)
    assert seen and seen == list(result.iterations[:len(seen)])
    record = result.iterations[0]
    with pytest.raises(AttributeError):
        record.iteration = 99  # frozen
    assert [r.iteration for r in result.iterations] == list(range(1, len(result.iterations) + 1))
    assert result.tau_Nm.shape == (motion.n_frames, kin.nv) and np.all(result.tau_Nm[:, :6] == 0.0)
    assert result.contact_forces_N.shape == (motion.n_frames, 10, 3)
    assert result.root_residual.shape == (motion.n_frames, 6)
    limit = np.asarray(kin.model.effortLimit)[6:]
    assert (np.abs(result.tau_Nm[:, 6:]) <= limit + 1e-9).all()


def test_contacts_that_cannot_hold_the_motion_are_reported():
    """A body kept at one height three times with nothing to stand on: between keys it can only fly, and
    the middle key, where one parabola must turn into the next, needs a ghost force the report names."""
    kin = motions.humanoid()
    q = kin.neutral()
    motion = interpolate_configurations(kin, Keyframes([0.0, 0.5, 1.0], [q, q, q]), 30.0)
    none = ContactSchedule(foot_contact_points(kin), np.zeros((motion.n_frames, 10), dtype=bool))
    result = optimize_motion(kin, motion, none)
    assert result.status is OptimizeStatus.INFEASIBLE
    assert 15 in result.infeasible_frames
    assert "the contacts cannot hold frames 0-30" in result.message and "worst frame" in result.message
    assert np.linalg.norm(result.root_residual[15, :3]) > 0.1 * kin.character.total_mass_kg * G


@pytest.mark.parametrize(("options", "message"), [
    (OptimizeOptions(relaxation=0.0), "relaxation k=0 must be strictly between 0 and 1"),
    (OptimizeOptions(relaxation=1.0), "strictly between 0 and 1"),
    (OptimizeOptions(relaxation=1.5), "strictly between 0 and 1"),
    (OptimizeOptions(epsilon=-1e-3), "epsilon -0.001 must be a non-negative number"),
    (OptimizeOptions(keys="merge"), "key modes are: keep, replace"),
    (OptimizeOptions(max_iter=0), "max_iter 0 must be >= 1"),
    (OptimizeOptions(dynamics="magic"), "modes are: hybrid, forward"),
    (OptimizeOptions(limit_repair=RepairSettings(window=0)), "limit_repair: window >= 1"),
    (OptimizeOptions(limit_repair=RepairSettings(margin=1.0)), "limit_repair: margin 1 must be in [0, 1)"),
    (OptimizeOptions(limit_repair=RepairSettings(fd_step=0.0)), "fd_step 0 > 0"),
    # these were taken as given: a NaN damping ran to the end and returned a result
    (OptimizeOptions(stance_damping=float("nan")), "stance_damping nan must be a finite number >= 0"),
    (OptimizeOptions(proximity=-1.0), "proximity -1 must be a finite number >= 0"),
    (OptimizeOptions(joint_proximity=0.0), "joint_proximity 0 must be a finite number > 0"),
    (OptimizeOptions(excess_weight=float("inf")), "excess_weight inf must be a finite number >= 0"),
    (OptimizeOptions(residual_tolerance_force_N=0.0), "residual_tolerance_force_N 0 must be a finite number > 0"),
    (OptimizeOptions(torque_margin=1.0), "torque_margin 1 must be in [0, 1)"),
    (OptimizeOptions(line_search_steps=-1), "line_search_steps -1 must be >= 0"),
    (OptimizeOptions(distribution=DistributionSettings(regularization=0.0)), "distribution: length_scale_m and"),
])
def test_bad_options_are_one_line_errors(options, message):
    kin = motions.humanoid()
    motion = motions.walk(kin)
    with pytest.raises(InputError) as info:
        optimize_motion(kin, motion, options=options)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_frame_ranges():
    from modan_usd.solvers.motion.optimize import frame_ranges

    assert frame_ranges((0, 1, 2, 5, 7, 8)) == "0-2, 5, 7-8"
    assert frame_ranges(()) == ""


def test_bad_motion_or_schedule_is_refused():
    kin = motions.humanoid()
    motion = motions.walk(kin)
    short = ContactSchedule(foot_contact_points(kin), np.zeros((5, 10), dtype=bool))
    with pytest.raises(InputError, match="contact schedule has 5 frames; the motion has 33"):
        optimize_motion(kin, motion, short)
    two = Motion(motion.times_s[:2], motion.Q[:2], [True, True], motion.fps)
    with pytest.raises(InputError, match="at least 3 frames"):
        optimize_motion(kin, two)


def test_the_papers_pipeline_on_the_jump_keys_ends_within_every_limit():
    """What `modan demo` and `modan interpolate` + `modan optimize` do: link-space (dynamic) interpolation of the
    jump's keys, contacts detected by the optimizer. Pinning the head's lerped position bent the neck to its range
    limits in between keys and left 12 neck/head torques over their limits; with hands and toes pinned only it
    converges within every limit."""
    from modan_usd.solvers.motion import interpolate_dynamic

    kin = motions.humanoid()
    keys = motions.vertical_jump(kin).keyframes()
    motion, _ = interpolate_dynamic(kin, keys, 30.0)
    before = compute_metrics(kin, motion, reference=keys)
    result = optimize_motion(kin, motion)
    after = compute_metrics(kin, result.motion, result.contacts, reference=keys)
    assert result.status is OptimizeStatus.CONVERGED, result.message
    assert after.torque_violations == 0 and after.range_violations == 0 and after.friction_violations == 0
    assert after.root_force_rms_N <= 0.1 * before.root_force_rms_N
    assert after.root_torque_rms_Nm <= 0.1 * before.root_torque_rms_Nm
    assert after.key_deviation_mm <= 1.0 and after.skate_mm_per_frame <= 2.0 and after.penetration_mm <= 2.0
    assert after.flight_com_accel_error_mps2 <= 0.3
