"""Dynamics checks with known answers: a falling rigid body, inverse dynamics of forward dynamics, the sweep."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from motions import humanoid, random_configurations
from scipy.spatial.transform import Rotation

from modan_usd.character.model import Character, Link
from modan_usd.character.pinocchio_model import build_model
from modan_usd.solvers.motion import ContactSchedule, Keyframes, OptimizeOptions, OptimizeStatus, optimize_motion
from modan_usd.solvers.motion.configuration import interpolate_configurations
from modan_usd.solvers.motion.contacts import foot_contact_points
from modan_usd.solvers.motion.correction import acceleration_correction
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace, root_wrench_world
from modan_usd.solvers.motion.projection import ConstraintRows

G = 9.80665


def rigid_body() -> Character:
    """One free link: a 10 kg box, principal inertia (0.2, 0.3, 0.4) kg m^2, resting 2 m up."""
    T = np.eye(4)
    T[:3, 3] = [0.0, 2.0, 0.0]
    link = Link(name="Body", joint_path="Body", parent=-1, joint_type="free", T_parent_joint=T, mass_kg=10.0,
                com_m=np.zeros(3), inertia_kgm2=np.diag([0.2, 0.3, 0.4]))
    return Character(name="Box", links=(link,))


def _no_contacts(frames: int) -> ContactSchedule:
    return ContactSchedule((), np.zeros((frames, 0), dtype=bool))


def test_falling_rigid_body_matches_the_closed_form():
    """Keys 1 s apart at the heights of a free fall from rest; the optimized in-betweens follow -g t^2 / 2."""
    kin = build_model(rigid_body())
    q0 = kin.neutral()
    q1 = q0.copy()
    q1[0:3] = [0.5, -0.5 * G, 0.0]  # drift 0.5 m/s sideways, fall for 1 s
    motion = interpolate_configurations(kin, Keyframes([0.0, 1.0], [q0, q1]), 30.0)
    options = OptimizeOptions(epsilon=1e-12, max_iter=300)
    result = optimize_motion(kin, motion, _no_contacts(motion.n_frames), options)
    assert result.status is OptimizeStatus.CONVERGED, result.message
    t = motion.times_s
    np.testing.assert_allclose(result.motion.Q[:, 1], -0.5 * G * t ** 2, atol=1e-5)
    np.testing.assert_allclose(result.motion.Q[:, 0], 0.5 * t, atol=1e-5)
    assert np.abs(result.root_residual).max() < 0.01 * 10.0 * G


def test_torque_free_spin_is_left_alone():
    """A body spinning at a constant rate about a principal axis needs only gravity: the fall is fixed, the spin kept.

    The first and last frames borrow their neighbour's acceleration (see finite_differences), which on a
    spinning body is off by the turn of one frame, so they are left out of the check.
    """
    kin = build_model(rigid_body())
    keys = []
    for t in (0.0, 0.5, 1.0):
        q = kin.neutral()
        q[0:3] = [0.0, -0.5 * G * t * t, 0.0]
        q[3:7] = Rotation.from_rotvec([0.0, 0.0, 3.0 * t]).as_quat()
        keys.append(q)
    motion = interpolate_configurations(kin, Keyframes([0.0, 0.5, 1.0], keys), 30.0)
    result = optimize_motion(kin, motion, _no_contacts(motion.n_frames), OptimizeOptions(epsilon=1e-12,
                                                                                          max_iter=300))
    inner = slice(2, -2)
    assert np.abs(result.root_residual[inner]).max() < 0.01 * 10.0 * G  # 1% of the weight
    turn = Rotation.from_quat(result.motion.Q[:, 3:7]).as_rotvec()[:, 2]
    np.testing.assert_allclose(turn, 3.0 * motion.times_s, atol=1e-3)


def test_inverse_dynamics_of_forward_dynamics_returns_the_torques():
    kin = humanoid()
    model, data = kin.model, kin.create_data()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(kin.nq), np.ones(kin.nq))
        v, tau = rng.normal(size=kin.nv), rng.normal(size=kin.nv) * 20.0
        a = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(pin.rnea(model, data, q, v, a), tau, atol=1e-8)


def test_forward_correction_is_aba_of_the_feasible_forces():
    """``a - M^-1 Delta`` with ``Delta = g - tau``: the sweep's inverse inertia reproduces ABA."""
    kin = humanoid()
    rng = np.random.default_rng(2)
    F = 4
    Q = random_configurations(kin, F)
    V, A = rng.normal(size=(F, kin.nv)), rng.normal(size=(F, kin.nv))
    tau = rng.normal(size=(F, kin.nv)) * 10.0
    sweep = DynamicsWorkspace(kin, foot_contact_points(kin)).sweep(Q, V, A)
    no_rows = ConstraintRows(np.zeros(0, dtype=int), np.zeros((0, 0, kin.nv)), np.zeros((0, 0)))
    da = acceleration_correction(sweep.g - tau, sweep.M, sweep.Minv, np.ones((F, kin.nv), bool), no_rows, "forward")
    data = kin.create_data()
    for i in range(F):
        np.testing.assert_allclose(A[i] + da[i], pin.aba(kin.model, data, Q[i], V[i], tau[i]), atol=1e-7)
        np.testing.assert_allclose(sweep.M[i] @ sweep.Minv[i], np.eye(kin.nv), atol=1e-8)
        np.testing.assert_allclose(sweep.M[i], sweep.M[i].T, atol=1e-12)


def test_hybrid_correction_in_flight_moves_the_root_only():
    """With only the root's force given, the minimal correction is the composite rigid body's response."""
    kin = humanoid()
    q = pin.neutral(kin.model)
    sweep = DynamicsWorkspace(kin, ()).sweep(q[None], np.zeros((1, kin.nv)), np.zeros((1, kin.nv)))
    delta = np.zeros((1, kin.nv))
    delta[0, :6] = [0.0, 700.0, 0.0, 0.0, 0.0, 5.0]
    rows = np.zeros((1, kin.nv), dtype=bool)
    rows[0, :6] = True
    none = ConstraintRows(np.zeros(0, dtype=int), np.zeros((0, 0, kin.nv)), np.zeros((0, 0)))
    da = acceleration_correction(delta, sweep.M, sweep.Minv, rows, none, "hybrid")
    assert np.abs(da[0, 6:]).max() < 1e-9
    np.testing.assert_allclose(sweep.M[0, :6, :6] @ da[0, :6], -delta[0, :6], atol=1e-9)


def test_root_wrench_world_is_about_the_centre_of_mass():
    kin = humanoid()
    data = kin.create_data()
    q = pin.randomConfiguration(kin.model, -np.ones(kin.nq), np.ones(kin.nq))
    sweep = DynamicsWorkspace(kin, ()).sweep(q[None], np.zeros((1, kin.nv)), np.zeros((1, kin.nv)))
    np.testing.assert_allclose(sweep.com[0], pin.centerOfMass(kin.model, data, q), atol=1e-12)
    # gravity alone: the root must supply m g upwards through the centre of mass, no torque about it
    w = root_wrench_world(sweep.g[:, :6], sweep.R_root, sweep.p_root, sweep.com)
    np.testing.assert_allclose(w[0, :3], [0.0, kin.character.total_mass_kg * G, 0.0], atol=1e-8)
    np.testing.assert_allclose(w[0, 3:], 0.0, atol=1e-8)


@pytest.mark.parametrize("up", ["Y", "Z"])
def test_ballistic_flight_in_either_up_axis(up):
    character = rigid_body().with_(up_axis=up)
    kin = build_model(character)
    axis = 1 if up == "Y" else 2
    q0 = kin.neutral()
    q1 = q0.copy()
    q1[axis] = -0.5 * G * 0.25
    motion = interpolate_configurations(kin, Keyframes([0.0, 0.5], [q0, q1]), 30.0)
    result = optimize_motion(kin, motion, _no_contacts(motion.n_frames), OptimizeOptions(epsilon=1e-14,
                                                                                          max_iter=200))
    np.testing.assert_allclose(result.motion.Q[:, axis], -0.5 * G * motion.times_s ** 2, atol=1e-6)


def _same_sweep(a, b) -> None:
    for name in ("g", "M", "Minv", "J_points", "p_points", "R_root", "p_root", "com"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_sweep_reuses_frames_of_equal_configurations_bit_for_bit():
    """Frames whose ``q`` a slot (or the other slot) last saw keep or copy ``M``, ``M^-1``, the Jacobians.

    Every sweep equals a fresh workspace's, bit for bit, and its Jacobians and placements equal those
    of the sweep without inertia (``computeJointJacobians`` instead of ``computeMinverse``'s pass).
    """
    kin = humanoid()
    rng = np.random.default_rng(5)
    F = 6

    def configurations() -> np.ndarray:
        return random_configurations(kin, F)

    Q0, Q1, Q2 = configurations(), configurations(), configurations()
    Q1[:3] = Q0[:3]                                # copied from slot 0
    Q2[:2], Q2[2:4] = Q1[:2], Q0[2:4]              # kept in slot 1, copied from slot 0, the rest fresh
    points = foot_contact_points(kin)
    ws = DynamicsWorkspace(kin, points)
    for Q, slot in ((Q0, 0), (Q1, 1), (Q2, 1), (Q0, 1)):
        V, A = rng.normal(size=(F, kin.nv)), rng.normal(size=(F, kin.nv))
        got = ws.sweep(Q, V, A, slot=slot)
        _same_sweep(got, DynamicsWorkspace(kin, points).sweep(Q, V, A))
        plain = DynamicsWorkspace(kin, points).sweep(Q, V, A, inertia=False)
        assert np.array_equal(got.J_points, plain.J_points) and np.array_equal(got.p_points, plain.p_points)
    ws.forget()
    _same_sweep(ws.sweep(Q2, V, A, slot=1), DynamicsWorkspace(kin, points).sweep(Q2, V, A))


def test_frame_table_is_a_live_view_of_the_frame_placements():
    from modan_usd.solvers.se3_table import frame_table, homogeneous

    kin = humanoid()
    data = kin.create_data()
    table = frame_table(kin.model, data)
    pin.framesForwardKinematics(kin.model, data, pin.randomConfiguration(kin.model, -np.ones(kin.nq), np.ones(kin.nq)))
    for f in range(kin.model.nframes):
        assert np.array_equal(homogeneous(table[f]), data.oMf[f].homogeneous)


def test_contact_point_jacobians_match_pinocchio():
    """The sweep's contact points (compiled from ``data.J`` and the joint placements) against Pinocchio's frame
    Jacobian of each point's link (``LOCAL_WORLD_ALIGNED``) shifted to the point, and its placement."""
    kin = humanoid()
    model, data = kin.model, kin.create_data()
    rng = np.random.default_rng(7)
    F = 5
    Q = np.array([pin.randomConfiguration(model, -np.ones(kin.nq), np.ones(kin.nq)) for _ in range(F)])
    points = foot_contact_points(kin)
    for inertia in (True, False):
        sweep = DynamicsWorkspace(kin, points).sweep(Q, rng.normal(size=(F, kin.nv)), rng.normal(size=(F, kin.nv)),
                                                     inertia=inertia)
        for i in range(F):
            pin.computeJointJacobians(model, data, Q[i])
            pin.updateFramePlacements(model, data)
            for k, point in enumerate(points):
                fid = int(kin.frame_ids[kin.character.index(point.link)])
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                offset = data.oMf[fid].rotation @ np.asarray(point.point_m)
                np.testing.assert_allclose(sweep.p_points[i, k], data.oMf[fid].translation + offset, atol=1e-12)
                shifted = J[:3] - np.cross(offset, J[3:].T).T
                np.testing.assert_allclose(sweep.J_points[i, k], shifted, atol=1e-12)


def test_minv_is_computed_on_demand_and_kept_with_its_frames():
    kin = humanoid()
    rng = np.random.default_rng(8)
    F = 4
    Q = random_configurations(kin, F)
    V, A = rng.normal(size=(F, kin.nv)), rng.normal(size=(F, kin.nv))
    ws = DynamicsWorkspace(kin, foot_contact_points(kin))
    first = ws.sweep(Q, V, A).Minv.copy()
    data = kin.create_data()
    for i in range(F):
        assert np.array_equal(first[i], pin.computeMinverse(kin.model, data, Q[i]))
    Q2 = Q.copy()
    Q2[1:] = random_configurations(kin, F - 1)
    again = ws.sweep(Q2, V, A, slot=0)
    assert np.array_equal(again.Minv[0], first[0])  # a kept frame keeps its inverse
    np.testing.assert_allclose(again.M[1] @ again.Minv[1], np.eye(kin.nv), atol=1e-8)
    ws.sweep(Q, V, A, slot=0)
    with pytest.raises(RuntimeError, match="swept again"):
        _ = again.Minv


def test_spd_kernels_match_lapack():
    from modan_usd.solvers.motion.spd_kernels import spd_inverse, spd_solve

    rng = np.random.default_rng(9)
    X = rng.normal(size=(7, 5, 9))
    A = X @ X.transpose(0, 2, 1) + 1e-3 * np.eye(5)
    B = rng.normal(size=(7, 5, 3))
    np.testing.assert_allclose(spd_solve(A, B), np.linalg.solve(A, B), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(spd_solve(A, B[..., 0]), np.linalg.solve(A, B[..., :1])[..., 0], rtol=1e-10)
    np.testing.assert_allclose(spd_inverse(A), np.linalg.inv(A), rtol=1e-10, atol=1e-12)
    A[2] = -np.eye(5)  # not positive definite: that frame by LU
    np.testing.assert_allclose(spd_solve(A, B)[2], -B[2])


@pytest.mark.parametrize("k", [1, 5, 8, 12, 24, 33])
def test_regularize_diagonal_is_the_einsum_shift_bit_for_bit(k):
    from modan_usd.solvers.motion.spd_kernels import regularize_diagonal

    rng = np.random.default_rng(k)
    X = rng.normal(size=(20, k, k + 3)) * 10.0 ** rng.uniform(-6.0, 6.0, (20, 1, 1))
    A = X @ X.transpose(0, 2, 1)
    expected = A.copy()
    scale = np.einsum("fii->f", expected) / k
    expected[:, np.arange(k), np.arange(k)] += 1e-10 * scale[:, None] + 1e-12
    regularize_diagonal(A, float(k))
    assert np.array_equal(A, expected)
