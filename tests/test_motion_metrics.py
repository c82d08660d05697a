"""The metrics on motions whose values are known by construction."""

from __future__ import annotations

import numpy as np
import pytest
from motions import humanoid
from test_motion_dynamics import rigid_body

from modan_usd.character.pinocchio_model import build_model
from modan_usd.solvers.motion import METRIC_KEYS, ContactSchedule, Keyframes, Motion, compute_metrics
from modan_usd.solvers.motion.contacts import detect_contacts, foot_contact_points
from modan_usd.solvers.motion.metrics import friction_violations

G = 9.80665
FPS = 30.0


@pytest.fixture(scope="module")
def kin():
    return humanoid()


def _standing(kin, F=10):
    Q = np.tile(kin.neutral(), (F, 1))
    return Q, Motion(np.arange(F) / FPS, Q, np.zeros(F, dtype=bool), FPS)


def test_json_keys_are_exactly_the_documented_ones(kin):
    Q, motion = _standing(kin)
    m = compute_metrics(kin, motion)
    assert tuple(m.as_dict()) == METRIC_KEYS == (
        "root_force_rms_N", "root_torque_rms_Nm", "root_force_max_N", "skate_mm_per_frame", "penetration_mm",
        "float_mm", "range_violations", "torque_violations", "friction_violations", "key_deviation_mm",
        "flight_com_accel_error_mps2", "jerk_rms")


def test_standing_still_is_perfect(kin):
    Q, motion = _standing(kin)
    m = compute_metrics(kin, motion)
    weight = kin.character.total_mass_kg * G
    # the distribution's Tikhonov term (lambda = 1e-2) leaves a bias of a few 1e-5 of the weight
    assert m.root_force_rms_N < 1e-4 * weight and m.root_torque_rms_Nm < 1e-4 * weight
    assert m.skate_mm_per_frame == 0 and m.penetration_mm < 1e-9 and m.float_mm < 1e-9
    assert m.range_violations == m.torque_violations == m.friction_violations == 0
    assert m.key_deviation_mm is None and m.flight_com_accel_error_mps2 is None and m.jerk_rms < 1e-9


def test_skating_sinking_and_floating(kin):
    Q, motion = _standing(kin)
    schedule = detect_contacts(kin, Q, FPS)
    slide = Q.copy()
    slide[:, 2] += 0.003 * np.arange(len(Q))  # 3 mm per frame forwards
    assert compute_metrics(kin, motion.with_Q(slide), schedule).skate_mm_per_frame == pytest.approx(3.0)
    low = Q.copy()
    low[:, 1] -= 0.005
    assert compute_metrics(kin, motion.with_Q(low), schedule).penetration_mm == pytest.approx(5.0)
    high = Q.copy()
    high[:, 1] += 0.004
    m = compute_metrics(kin, motion.with_Q(high), schedule)
    assert m.float_mm == pytest.approx(4.0) and m.penetration_mm == 0.0


def test_range_violations_count_coordinates_past_the_tolerance(kin):
    Q, motion = _standing(kin)
    knee = int(kin.idx_q[kin.character.index("LeftLeg")])
    bad = Q.copy()
    bad[[2, 5], knee] = -0.1
    bad[7, knee] = -5e-7  # within 1e-6 rad
    assert compute_metrics(kin, motion.with_Q(bad)).range_violations == 2


def test_torque_violations_of_a_joint_whipped_too_hard(kin):
    Q, motion = _standing(kin)
    elbow = int(kin.idx_q[kin.character.index("LeftForeArm")])
    whip = Q.copy()
    whip[:, elbow] = 0.5 + 0.5 * (-1.0) ** np.arange(len(Q))  # 1 rad back and forth every frame
    assert compute_metrics(kin, motion.with_Q(whip)).torque_violations > 0


def test_friction_violations_of_given_forces():
    up = np.array([0.0, 1.0, 0.0])
    forces = np.array([[[0.0, 100.0, 70.0], [0.0, 100.0, 90.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0]]])
    assert friction_violations(forces, np.full((1, 4), 0.8), up) == 2


def test_key_deviation_against_the_reference(kin):
    Q, motion = _standing(kin)
    mask = np.zeros(len(Q), dtype=bool)
    mask[[0, 9]] = True
    moved = Q.copy()
    moved[9, 0] += 0.003
    reference = Keyframes(motion.times_s[[0, 9]], Q[[0, 9]])
    m = compute_metrics(kin, Motion(motion.times_s, moved, mask, FPS), reference=reference)
    assert m.key_deviation_mm == pytest.approx(3.0)


def test_flight_com_acceleration_of_a_ballistic_and_of_a_drifting_body():
    kin = build_model(rigid_body())
    t = np.arange(20) / FPS
    Q = np.tile(kin.neutral(), (20, 1))
    none = ContactSchedule((), np.zeros((20, 0), dtype=bool))
    Q[:, 1] = -0.5 * G * t ** 2
    m = compute_metrics(kin, Motion(t, Q, np.zeros(20, dtype=bool), FPS), none)
    assert m.flight_com_accel_error_mps2 == pytest.approx(0.0, abs=1e-8)
    assert m.root_force_rms_N == pytest.approx(0.0, abs=1e-6)
    Q[:, 1] = -t
    m = compute_metrics(kin, Motion(t, Q, np.zeros(20, dtype=bool), FPS), none)
    assert m.flight_com_accel_error_mps2 == pytest.approx(G)
    assert m.root_force_rms_N == pytest.approx(10.0 * G)


def test_jerk_of_a_cubic_translation(kin):
    t = np.arange(12) / FPS
    Q = np.tile(kin.neutral(), (12, 1))
    Q[:, 2] = 0.5 * t ** 3
    motion = Motion(t, Q, np.zeros(12, dtype=bool), FPS)
    none = ContactSchedule(foot_contact_points(kin), np.zeros((12, 10), dtype=bool))
    assert compute_metrics(kin, motion, none).jerk_rms == pytest.approx(3.0, rel=1e-9)
