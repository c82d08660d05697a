"""One-operation posing: accuracy, Jacobians against finite differences, limits, priorities, importance, errors."""

from __future__ import annotations

import io

import numpy as np
import pinocchio as pin
import pytest

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.errors import InputError
from modan_usd.solvers.ik import (
    CenterOfMass,
    Drag,
    DragSession,
    IkOptions,
    IkStatus,
    Pin,
    Posture,
    solve_ik,
)
from modan_usd.solvers.ik.assembly import LevelRows
from modan_usd.solvers.ik.limits import JointLimits, rotvec_jacobian
from modan_usd.solvers.ik.problem import Problem, joint_space_scale
from modan_usd.solvers.ik.tasks import ComTask, FrameTask, support_polygon
from modan_usd.solvers.ik.tasks.com_task import closest_point

FEET = ("LeftFoot", "RightFoot")
# forward-inward, straight forward, up, down, across the chest, backwards
DIRECTIONS = [(-0.12, 0.0, 0.275), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (-1.0, 0.0, 0.2),
              (0.0, 0.3, -1.0)]


@pytest.fixture(scope="module")
def kin54():
    return build_model(build_humanoid(54, 1.75, 70.0))


def _placements(kin, q):
    T = link_placements(kin, q)
    return {name: T[i] for i, name in enumerate(kin.character.link_names)}


def _random_pose(kin, rng, spread=0.6):
    """A configuration inside the joint ranges (rotation vectors drawn in a shrunk box)."""
    limits = JointLimits(kin)
    v = np.zeros(kin.nv)
    mid = 0.5 * (limits.low + limits.high)
    half = 0.5 * (limits.high - limits.low)
    v[limits.v_index] = mid + spread * half * rng.uniform(-1.0, 1.0, limits.size)
    v[:3] = rng.normal(0.0, 0.05, 3)
    v[3:6] = rng.normal(0.0, 0.2, 3)
    return pin.integrate(kin.model, kin.neutral(), v)


def _assert_inside(kin, q, tol=1e-9):
    limits = JointLimits(kin)
    c = limits.coordinates(q)
    assert np.all(c >= limits.low - tol) and np.all(c <= limits.high + tol), limits.violations(c, tol)


# -- accuracy ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", DIRECTIONS)
def test_feet_pinned_hand_dragged_30cm_54dof(kin54, direction):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    d = np.array(direction) / np.linalg.norm(direction) * 0.30
    target = T0["LeftHand"][:3, 3] + d
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", target)])
    assert report.status is IkStatus.CONVERGED, report.summary()
    T = _placements(kin54, q)
    for foot in FEET:
        assert np.linalg.norm(T[foot][:3, 3] - T0[foot][:3, 3]) <= 1e-4
        assert np.linalg.norm(pin.log3(T0[foot][:3, :3].T @ T[foot][:3, :3])) <= 1e-3
    assert np.linalg.norm(T["LeftHand"][:3, 3] - target) <= 1e-4
    _assert_inside(kin54, q)
    assert not report.unmet


def test_report_residuals_are_the_placements_and_the_report_is_frozen(kin54):
    """The report's residuals (gathered from the solver's buffers) are the distances measured on the returned pose."""
    import dataclasses

    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    target = T0["LeftHand"][:3, 3] + np.array([0.9, 0.4, 0.2])  # out of reach: a compromise with residuals
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target), Pin(FEET[1])])
    T = _placements(kin54, q)
    by_label = {r.label: r for r in report.residuals}
    assert [r.index for r in report.residuals] == [0, 1, 2]
    assert by_label["drag LeftHand"].position_error_m == pytest.approx(np.linalg.norm(T["LeftHand"][:3, 3] - target))
    for foot in FEET:
        assert by_label[f"pin {foot}"].position_error_m == pytest.approx(
            np.linalg.norm(T[foot][:3, 3] - T0[foot][:3, 3]), abs=1e-12)
    assert "drag LeftHand" in [r.label for r in report.unmet]  # one level: the pins give way a little too
    for r in report.unmet:
        assert r.excess_m == pytest.approx(max(0.0, r.position_error_m - 1e-5))  # default tolerance 1e-5 m
    with pytest.raises(dataclasses.FrozenInstanceError):
        report.status = IkStatus.CONVERGED  # type: ignore[misc]
    assert report == dataclasses.replace(report)


def test_drag_at_a_lower_level_never_moves_the_pins(kin54):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    target = T0["LeftHand"][:3, 3] + [0.0, 0.0, 0.3]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", target, level=1)])
    assert report.converged, report.summary()
    T = _placements(kin54, q)
    assert np.linalg.norm(T["LeftHand"][:3, 3] - target) <= 1e-4
    assert np.linalg.norm(T["LeftFoot"][:3, 3] - T0["LeftFoot"][:3, 3]) <= 1e-4


def test_pinned_point_off_the_link_origin_stays_put(kin54):
    q0 = kin54.neutral()
    data = kin54.create_data()
    fid = int(kin54.frame_ids[kin54.character.index("Spine1")])
    point = np.array([0.08, 0.05, 0.10])
    pin.framesForwardKinematics(kin54.model, data, q0)
    p_before = data.oMf[fid].act(point)
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [-0.1, -0.3, 0.25]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Pin("Spine1", hold="position", point_m=point),
                                     Drag("LeftHand", target)])
    assert report.converged, report.summary()
    pin.framesForwardKinematics(kin54.model, data, q)
    assert np.linalg.norm(data.oMf[fid].act(point) - p_before) <= 1e-4
    assert np.linalg.norm(data.oMf[fid].translation - p_before + data.oMf[fid].rotation @ point) <= 1e-4
    # the link itself did move (only the point is held)
    assert not np.allclose(data.oMf[fid].rotation, np.eye(3), atol=1e-3)


def test_pin_at_a_given_placement_and_orientation_pin(kin54):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    R_head = pin.exp3(np.array([0.0, 0.3, 0.0]))
    conditions = [Pin(FEET[0]), Pin(FEET[1]), Pin("Head", hold="orientation", R_world_target=R_head),
                  Drag("LeftHand", T0["LeftHand"][:3, 3] + [0.0, -0.2, 0.2])]
    q, report = solve_ik(kin54, q0, conditions)
    assert report.converged, report.summary()
    T = _placements(kin54, q)
    assert np.linalg.norm(pin.log3(R_head.T @ T["Head"][:3, :3])) <= 1e-3


def test_drag_with_orientation_and_point(kin54):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    R = pin.exp3(np.array([0.4, 0.0, 0.2])) @ T0["RightHand"][:3, :3]
    point = np.array([-0.08, 0.0, 0.0])
    target = T0["RightHand"][:3, 3] + T0["RightHand"][:3, :3] @ point + [0.1, 0.1, 0.2]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]),
                                     Drag("RightHand", target, R_world_target=R, point_m=point)])
    assert report.converged, report.summary()
    T = _placements(kin54, q)["RightHand"]
    assert np.linalg.norm(T[:3, 3] + T[:3, :3] @ point - target) <= 1e-4
    assert np.linalg.norm(pin.log3(R.T @ T[:3, :3])) <= 1e-3


def test_spherical_joints_stay_unit_quaternions(kin54):
    rng = np.random.default_rng(3)
    q0 = _random_pose(kin54, rng)
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [0.3, 0.4, 0.1]
    q, _ = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target)])
    for i, link in enumerate(kin54.character.links):
        if link.joint_type in ("spherical", "free"):
            iq = int(kin54.idx_q[i]) + (3 if link.joint_type == "free" else 0)
            assert abs(np.linalg.norm(q[iq:iq + 4]) - 1.0) < 1e-12


# -- Jacobians against finite differences ------------------------------------------------------------------------
def _fd_frame(kin, q, fid, point, eps=1e-6):
    model, data = kin.model, kin.create_data()
    J = np.zeros((6, kin.nv))
    pin.framesForwardKinematics(model, data, q)
    R0 = data.oMf[fid].rotation.copy()
    for k in range(kin.nv):
        dv = np.zeros(kin.nv)
        dv[k] = eps
        out = []
        for sign in (1.0, -1.0):
            pin.framesForwardKinematics(model, data, pin.integrate(model, q, sign * dv))
            out.append((data.oMf[fid].act(point), pin.log3(data.oMf[fid].rotation @ R0.T)))
        J[:3, k] = (out[0][0] - out[1][0]) / (2 * eps)
        J[3:, k] = (out[0][1] - out[1][1]) / (2 * eps)
    return J


@pytest.mark.parametrize("link, point", [("LeftHand", (0.0, 0.0, 0.0)), ("LeftHand", (0.07, -0.02, 0.03)),
                                         ("RightToeBase", (0.0, -0.02, 0.05)), ("Hips", (0.1, 0.0, 0.0))])
def test_frame_task_jacobian_matches_finite_differences(kin54, link, point):
    rng = np.random.default_rng(7)
    q = _random_pose(kin54, rng)
    index = kin54.character.index(link)
    fid = int(kin54.frame_ids[index])
    task = FrameTask(kin54.model, fid, label="t", link_index=index, point_m=np.array(point), position=True,
                     orientation=True, p_world_target_m=np.zeros(3), R_world_target=np.eye(3), importance=1.0,
                     level=0, rotation_length_m=1.0)
    data = kin54.create_data()
    pin.computeJointJacobians(kin54.model, data, q)
    task.update(kin54.model, data, q, np.zeros(6))
    J = task.compute_jacobian(kin54.model, data)
    np.testing.assert_allclose(J, _fd_frame(kin54, q, fid, np.array(point)), atol=1e-6)
    J_rows = np.zeros((6, kin54.nv))
    task.jacobian(kin54.model, data, q, J_rows)
    np.testing.assert_allclose(J_rows, J, atol=1e-12)


def test_batched_level_rows_equal_the_tasks_own_rows(kin54):
    rng = np.random.default_rng(11)
    q = _random_pose(kin54, rng)
    conditions = [Pin("LeftFoot"), Pin("RightHand", hold="position", point_m=[0.05, 0.0, 0.02], importance=4.0),
                  Pin("Head", hold="orientation", importance=0.5), Drag("LeftHand", [0.5, 1.2, 0.3])]
    problem = Problem(kin54, q, conditions, IkOptions(joint_weights={"Spine": 3.0}))
    rows = LevelRows(kin54.model, problem.levels[0], problem.winv_sqrt)
    data = problem.data
    pin.computeJointJacobians(kin54.model, data, q)
    rows.update(kin54.model, data, q)
    A, e = rows.matrices(kin54.model, data, q)
    stacked_J, stacked_e = [], []
    for order in ("position", "orientation"):
        for t in rows.tasks:
            J = t.compute_jacobian(kin54.model, data)
            err = np.zeros(6)
            t.update(kin54.model, data, q, err)
            if order == "position" and t.position:
                stacked_J.append(J[:3] * t.scale_position)
                stacked_e.append(err[:3])
            if order == "orientation" and t.orientation:
                stacked_J.append(J[3:] * t.scale_orientation)
                stacked_e.append(err[3 * t.position:3 * t.position + 3])
    np.testing.assert_allclose(A, np.vstack(stacked_J) * problem.winv_sqrt, atol=1e-12)
    np.testing.assert_allclose(e, np.concatenate(stacked_e), atol=1e-12)


def test_com_task_jacobian_matches_finite_differences(kin54):
    rng = np.random.default_rng(5)
    q = _random_pose(kin54, rng)
    task = ComTask(horizontal_axes=(0, 2), importance=1.0, level=0, target_h=np.zeros(2))
    data = kin54.create_data()
    com, J = task.com_and_jacobian(kin54.model, data, q)
    eps = 1e-6
    J_fd = np.zeros((3, kin54.nv))
    for k in range(kin54.nv):
        dv = np.zeros(kin54.nv)
        dv[k] = eps
        plus = pin.centerOfMass(kin54.model, data, pin.integrate(kin54.model, q, dv)).copy()
        minus = pin.centerOfMass(kin54.model, data, pin.integrate(kin54.model, q, -dv)).copy()
        J_fd[:, k] = (plus - minus) / (2 * eps)
    np.testing.assert_allclose(J, J_fd, atol=1e-7)
    np.testing.assert_allclose(com, pin.centerOfMass(kin54.model, data, q), atol=1e-12)


def test_rotation_vector_limit_jacobian_matches_finite_differences(kin54):
    rng = np.random.default_rng(9)
    q = _random_pose(kin54, rng, spread=0.95)
    limits = JointLimits(kin54)
    c = limits.coordinates(q)
    L = limits.rows(c, np.arange(limits.size), kin54.nv)
    eps = 1e-7
    L_fd = np.zeros_like(L)
    for k in range(kin54.nv):
        dv = np.zeros(kin54.nv)
        dv[k] = eps
        plus = limits.coordinates(pin.integrate(kin54.model, q, dv))
        minus = limits.coordinates(pin.integrate(kin54.model, q, -dv))
        L_fd[:, k] = (plus - minus) / (2 * eps)
    np.testing.assert_allclose(L, L_fd, atol=1e-6)
    # and the closed form is Pinocchio's Jlog3 at the joint's rotation
    r = np.array([0.3, -1.1, 2.0])
    np.testing.assert_allclose(rotvec_jacobian(r), pin.Jlog3(pin.exp3(r)), atol=1e-12)


def test_limit_coordinates_are_the_principal_rotation_vectors(kin54):
    rng = np.random.default_rng(2)
    q = pin.randomConfiguration(kin54.model, -np.ones(kin54.nq), np.ones(kin54.nq))
    q[:3] = 0.0
    limits = JointLimits(kin54)
    c = limits.coordinates(q)
    for i, link in enumerate(kin54.character.links):
        if link.joint_type != "spherical":
            continue
        iq = int(kin54.idx_q[i])
        x, y, z, w = q[iq:iq + 4]
        r = pin.log3(pin.Quaternion(w, x, y, z).toRotationMatrix())
        k = limits.names.index(f"{link.name}.rotX")
        np.testing.assert_allclose(c[k:k + 3], r, atol=1e-9)
    q_in, c_in, changed = limits.project(q)
    assert changed
    np.testing.assert_allclose(limits.coordinates(q_in), c_in, atol=1e-12)
    assert rng is not None


# -- joint ranges -----------------------------------------------------------------------------------------------
def test_limits_hold_for_far_unreachable_drags(kin54):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q0 = _random_pose(kin54, rng)
        target = rng.normal(0.0, 2.0, 3)
        q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target), Drag("RightFoot", -target)],
                             IkOptions(max_iterations=30))
        assert np.all(np.isfinite(q))
        _assert_inside(kin54, q)
        assert report.status in (IkStatus.INFEASIBLE, IkStatus.ITERATION_LIMIT, IkStatus.CONVERGED)
        assert all(np.isfinite(r.position_error_m) for r in report.residuals)


def test_start_outside_the_ranges_is_moved_inside(kin54):
    q0 = kin54.neutral()
    iq = int(kin54.idx_q[kin54.character.index("LeftLeg")])
    q0[iq] = -0.5  # knee hyperextended beyond its 0 rad bound
    q, report = solve_ik(kin54, q0, [Pin(FEET[0])])
    assert report.start_projected
    _assert_inside(kin54, q)


def test_joint_at_its_bound_is_released_when_the_task_pulls_inwards(kin54):
    q0 = kin54.neutral()  # elbows straight: at their 0 rad bound
    T0 = _placements(kin54, q0)
    target = T0["LeftArm"][:3, 3] + [0.15, 0.0, 0.2]  # with the trunk locked, needs a bent elbow
    locked = {name: float("inf") for name in ("Hips", "Spine", "Spine1", "LeftShoulder")}
    q, report = solve_ik(kin54, q0, [Drag("LeftHand", target)], IkOptions(joint_weights=locked))
    assert report.converged, report.summary()
    iq = int(kin54.idx_q[kin54.character.index("LeftForeArm")])
    assert q[iq] > 0.5
    assert "LeftForeArm.angle" not in report.active_limits


# -- weights and levels -----------------------------------------------------------------------------------------
def test_stiffer_joint_moves_less(kin54):
    q0 = kin54.neutral()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [-0.2, 0.1, 0.3]
    conditions = [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", target)]
    iv = int(kin54.idx_v[kin54.character.index("Spine")])
    motion = []
    for weight in (1.0, 50.0):
        q, report = solve_ik(kin54, q0, conditions, IkOptions(joint_weights={"Spine": weight, "Spine1": weight}))
        assert report.converged
        motion.append(np.linalg.norm(pin.difference(kin54.model, q0, q)[iv:iv + 3]))
    assert motion[1] < 0.5 * motion[0]
    scale = joint_space_scale(kin54, {"Spine": float("inf")})
    assert np.all(scale[iv:iv + 3] == 0.0)


def test_locked_joint_does_not_move(kin54):
    q0 = kin54.neutral()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [-0.2, 0.1, 0.2]
    q, _ = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", target)],
                    IkOptions(joint_weights={"LeftShoulder": float("inf")}))
    iq = int(kin54.idx_q[kin54.character.index("LeftShoulder")])
    np.testing.assert_allclose(q[iq:iq + 4], q0[iq:iq + 4], atol=1e-12)


def _residual(report, label_index):
    return report.residuals[label_index]


@pytest.mark.parametrize("far", [False, True])
def test_level_zero_residual_unchanged_by_a_conflicting_level_one(kin54, far):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    hand = T0["LeftHand"][:3, 3] + ([1.5, 0.0, 0.0] if far else [-0.1, 0.0, 0.3])  # unreachable when far
    level0 = [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", hand)]
    conflict = [Pin("RightHand", p_world_target_m=T0["RightHand"][:3, 3] + [0.0, -1.0, 1.0], level=1),
                Pin("Head", hold="orientation", R_world_target=pin.exp3(np.array([1.0, 0.0, 0.0])), level=1)]
    _, alone = solve_ik(kin54, q0, level0)
    _, both = solve_ik(kin54, q0, level0 + conflict)
    for i in range(3):
        assert both.residuals[i].met == alone.residuals[i].met
    if far:
        # level 0 is unreachable: its best compromise is a valley (the two feet and the hand trade their errors
        # along it, and a longer run moves along it), so what the priority guarantees is the level's cost
        assert not alone.converged
        assert both.cost_per_level[0] <= alone.cost_per_level[0] * (1.0 + 1e-3)
    else:
        for i in range(3):
            assert both.residuals[i].position_error_m <= alone.residuals[i].position_error_m + 1e-4
            assert both.residuals[i].orientation_error_rad <= alone.residuals[i].orientation_error_rad + 1e-3
    assert any(not r.met for r in both.residuals[3:])


def test_more_important_of_two_conflicting_pins_ends_closer(kin54):
    q0 = kin54.neutral()
    p = _placements(kin54, q0)["LeftHand"][:3, 3]
    a, b = p + [0.0, 0.15, 0.1], p + [0.0, -0.15, 0.1]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]),
                                     Pin("LeftHand", hold="position", p_world_target_m=a, importance=4.0),
                                     Pin("LeftHand", hold="position", p_world_target_m=b, importance=1.0)])
    ra, rb = report.residuals[2].position_error_m, report.residuals[3].position_error_m
    assert report.status is IkStatus.INFEASIBLE
    assert ra < rb
    # weighted least squares of one point: the residuals are inversely proportional to the importance
    assert ra * 4.0 == pytest.approx(rb, rel=1e-3)
    assert {r.label for r in report.unmet} == {"pin LeftHand"}
    assert report.unmet[0].excess_m > 0.0


def test_posture_pulls_towards_the_reference_in_the_null_space(kin54):
    q0 = kin54.neutral()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [-0.1, 0.0, 0.3]
    base = [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", target)]
    q_ref = kin54.neutral()
    iv = int(kin54.idx_v[kin54.character.index("Spine")])
    v = np.zeros(kin54.nv)
    v[iv] = 0.3
    q_ref = pin.integrate(kin54.model, q_ref, v)
    q_free, _ = solve_ik(kin54, q0, base)
    q_post, report = solve_ik(kin54, q0, base + [Posture(q_ref, weights={"Spine": 10.0})])
    assert report.converged, report.summary()
    assert all(r.met for r in report.residuals[:3])
    d_free = np.linalg.norm(pin.difference(kin54.model, q_free, q_ref)[6:])
    d_post = np.linalg.norm(pin.difference(kin54.model, q_post, q_ref)[6:])
    assert d_post < d_free


def test_center_of_mass_over_a_point_and_inside_the_feet(kin54):
    q0 = kin54.neutral()
    T0 = _placements(kin54, q0)
    target = np.array([0.02, 0.0, 0.03])
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), CenterOfMass(p_world_target_m=target),
                                     Drag("LeftHand", T0["LeftHand"][:3, 3] + [0.0, 0.0, 0.3])])
    assert report.converged, report.summary()
    com = pin.centerOfMass(kin54.model, kin54.create_data(), q)
    np.testing.assert_allclose(com[[0, 2]], target[[0, 2]], atol=1e-4)
    # reaching far forward with the balance condition above the drag: the CoM stays over the feet
    far = T0["LeftHand"][:3, 3] + [0.0, -0.3, 1.2]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), CenterOfMass(margin_m=0.01),
                                     Drag("LeftHand", far, level=1)])
    com = pin.centerOfMass(kin54.model, kin54.create_data(), q)
    points = []
    for foot in FEET:
        points += [T0[foot][:3, 3], T0[foot.replace("Foot", "ToeBase")][:3, 3]]
    polygon = support_polygon(np.array(points)[:, [0, 2]], 0.01)
    closest, inside = closest_point(polygon, com[[0, 2]])
    assert inside or np.linalg.norm(closest - com[[0, 2]]) <= 1e-4
    assert report.residuals[2].met
    assert not report.residuals[3].met


def test_support_polygon_and_closest_point():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    hull = support_polygon(square)
    assert len(hull) == 4
    shrunk = support_polygon(square, 0.1)
    np.testing.assert_allclose(np.sort(shrunk[:, 0]), [0.1, 0.1, 0.9, 0.9], atol=1e-12)
    p, inside = closest_point(hull, np.array([0.5, 0.5]))
    assert inside
    p, inside = closest_point(hull, np.array([2.0, 0.5]))
    assert not inside and np.allclose(p, [1.0, 0.5])
    segment = support_polygon(np.array([[0.0, 0.0], [1.0, 0.0]]))
    p, inside = closest_point(segment, np.array([0.5, 1.0]))
    assert not inside and np.allclose(p, [0.5, 0.0])
    assert len(support_polygon(square, 5.0)) == 1  # the margin ate the polygon: its centroid


# -- interactive drags ------------------------------------------------------------------------------------------
def test_drag_session_warm_starts_a_sequence(kin54):
    q0 = kin54.neutral()
    p0 = _placements(kin54, q0)["LeftHand"][:3, 3]
    session = DragSession(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Drag("LeftHand", p0)])
    step = np.array([-0.12, 0.0, 0.275]) / np.linalg.norm([-0.12, 0.0, 0.275]) * 0.01
    iterations = []
    for k in range(30):
        q, report = session.move(p0 + step * (k + 1))
        assert report.converged, (k, report.summary())
        iterations.append(report.iterations)
    T = _placements(kin54, q)
    assert np.linalg.norm(T["LeftHand"][:3, 3] - (p0 + 30 * step)) <= 1e-4
    assert max(iterations) <= 2
    np.testing.assert_array_equal(session.q, q)
    session.reset()
    np.testing.assert_array_equal(session.q, session.start)
    with pytest.raises(InputError, match="position only"):
        session.move(p0, R_world_target=np.eye(3))
    with pytest.raises(InputError, match="NaN or inf"):
        session.move([np.nan, 0.0, 0.0])


def test_report_records_and_log(kin54):
    q0 = kin54.neutral()
    stream = io.StringIO()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [0.0, 0.0, 0.3]
    _, report = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target)], IkOptions(log=stream))
    assert report.records and report.records[0].iteration == 0
    assert len(stream.getvalue().splitlines()) == len(report.records)
    with pytest.raises(AttributeError):
        report.records[0].step = 1.0  # frozen
    assert "converged" in report.summary()
    _, quiet = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target)], IkOptions(record_iterations=False))
    assert quiet.records == ()


def test_switched_off_condition_still_reports_its_residual(kin54):
    q0 = kin54.neutral()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [0.0, 0.0, 0.3]
    _, report = solve_ik(kin54, q0, [Pin(FEET[0]), Drag("LeftHand", target, importance=0.0)])
    assert report.residuals[1].position_error_m == pytest.approx(0.3, abs=1e-9)


# -- bad input --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("conditions, message", [
    ([Pin("LeftFooot")], "link 'LeftFooot' does not exist; links are: Hips, Spine"),
    ([Pin("LeftHand"), Drag("LeftHand", [0.0, 1.0, 0.5])], "a drag and a pin on link 'LeftHand' have different"),
    ([Drag("LeftHand", [np.nan, 1.0, 0.5])], "NaN or inf"),
    ([Drag("LeftHand", [np.inf, 1.0, 0.5])], "NaN or inf"),
    ([Pin("LeftHand", importance=-1.0)], "importance must be finite and >= 0"),
    ([Pin("LeftHand", hold="all")], "hold 'all' is not valid"),
    ([Pin("LeftHand", level=-1)], "level must be an integer >= 0"),
    ([Drag("LeftHand", [0.0, 1.0])], "must have 3 entries"),
    ([Drag("LeftHand", [0.0, 1.0, 0.5], R_world_target=np.ones((3, 3)))], "not a rotation matrix"),
    ([Posture(reference="previous")], "posture reference 'previous' is not valid"),
    ([Posture(weights={"Tail": 1.0})], "link 'Tail' does not exist"),
    ([CenterOfMass()], "needs a pinned foot or toe link"),
    (["LeftHand"], "unknown condition"),
])
def test_bad_input_raises_one_line_input_error(kin54, conditions, message):
    with pytest.raises(InputError) as info:
        solve_ik(kin54, kin54.neutral(), conditions)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_start_and_options_raise_input_error(kin54):
    with pytest.raises(InputError, match="start configuration must have 69 entries"):
        solve_ik(kin54, np.zeros(3), [Pin("LeftFoot")])
    q = kin54.neutral()
    q[0] = np.nan
    with pytest.raises(InputError, match="NaN or inf"):
        solve_ik(kin54, q, [Pin("LeftFoot")])
    with pytest.raises(InputError, match="position_tolerance_m must be a finite number > 0"):
        solve_ik(kin54, kin54.neutral(), [Pin("LeftFoot")], IkOptions(position_tolerance_m=-1.0))
    with pytest.raises(InputError, match="link 'Nope' does not exist"):
        solve_ik(kin54, kin54.neutral(), [Pin("LeftFoot")], IkOptions(joint_weights={"Nope": 2.0}))


def test_pin_and_drag_on_one_link_with_compatible_components_are_fine(kin54):
    q0 = kin54.neutral()
    target = _placements(kin54, q0)["LeftHand"][:3, 3] + [0.0, -0.1, 0.2]
    q, report = solve_ik(kin54, q0, [Pin(FEET[0]), Pin(FEET[1]), Pin("LeftHand", hold="orientation"),
                                     Drag("LeftHand", target)])
    assert report.converged, report.summary()
