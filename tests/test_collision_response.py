"""Collision response: optimizer contacts, Jacobians, penalty forces, a hand at a wall, a body landing."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.errors import InputError
from modan_usd.solvers.collision.kinematics import batch_link_frames
from modan_usd.solvers.collision.query import query_motion
from modan_usd.solvers.collision.response import (
    contacts_to_constraints,
    friction_pyramid,
    generalized_forces,
    penalty_forces,
    point_jacobians,
    project_configuration,
    project_motion,
    simulate_contact_response,
    stiffness_for,
)
from modan_usd.solvers.collision.scene import build_scene, environment_body


@pytest.fixture(scope="module")
def kin54():
    return build_model(build_humanoid(54))


def _random_q(kin, seed):
    rng = np.random.default_rng(seed)
    q = pin.randomConfiguration(kin.model, -np.ones(kin.nq), np.ones(kin.nq))
    q[3:7] = Rotation.random(random_state=int(rng.integers(1000))).as_quat()
    return q


def test_point_jacobians_match_finite_differences(kin54):
    q = _random_q(kin54, 0)
    links = np.array([0, 8, 15, 12])
    R, p = batch_link_frames(kin54, q)
    local = np.array([[0.1, 0.0, 0.02], [0.05, 0.01, 0.0], [0.0, -0.03, 0.1], [0.02, 0.02, 0.02]])
    world = np.einsum("kij,kj->ki", R[0, links], local) + p[0, links]
    J = point_jacobians(kin54, q, links, world)
    rng = np.random.default_rng(1)
    dv = rng.normal(size=kin54.nv)
    eps = 1e-7
    R2, p2 = batch_link_frames(kin54, pin.integrate(kin54.model, q, eps * dv))
    moved = np.einsum("kij,kj->ki", R2[0, links], local) + p2[0, links]
    np.testing.assert_allclose((moved - world) / eps, J @ dv, atol=2e-6)


def test_generalized_forces_match_rnea_with_external_forces(kin54):
    q = _random_q(kin54, 2)
    links = np.array([15, 19])
    R, p = batch_link_frames(kin54, q)
    points = p[0, links] + np.array([[0.0, -0.05, 0.1], [0.02, -0.05, 0.08]])
    forces = np.array([[10.0, 300.0, -5.0], [0.0, 250.0, 20.0]])
    tau = generalized_forces(kin54, q, links, points, forces)
    data = kin54.create_data()
    pin.framesForwardKinematics(kin54.model, data, q)
    fext = [pin.Force.Zero() for _ in range(kin54.model.njoints)]
    for link, x, f in zip(links, points, forces, strict=True):
        joint = int(kin54.joint_ids[link])
        oMi = data.oMi[joint]
        local_f = oMi.rotation.T @ f
        local_x = oMi.rotation.T @ (x - oMi.translation)
        fext[joint] += pin.Force(local_f, np.cross(local_x, local_f))
    zero = np.zeros(kin54.nv)
    reference = pin.rnea(kin54.model, data, q, zero, zero) - pin.rnea(kin54.model, data, q, zero, zero, fext)
    np.testing.assert_allclose(tau, reference, atol=1e-9)


def test_contacts_become_optimizer_constraints(kin54):
    scene = build_scene(kin54)
    q = kin54.neutral()
    # the builder's feet rest on the ground (soles at y = 0)
    contacts, _ = query_motion(scene, np.tile(q, (3, 1)), 0.01)
    R, p = batch_link_frames(kin54, np.tile(q, (3, 1)))
    constraints = contacts_to_constraints(contacts, R, p, friction=0.7)
    assert len(constraints) == int((contacts.body_b >= scene.n_links).sum())
    np.testing.assert_allclose(constraints.normal_world, np.tile([0.0, 1.0, 0.0], (len(constraints), 1)))
    back = np.einsum("kij,kj->ki", R[constraints.frame, constraints.link], constraints.point_link_m)
    np.testing.assert_allclose(back + p[constraints.frame, constraints.link], constraints.point_world_m, atol=1e-12)
    schedule = constraints.schedule(max_distance_m=0.01)
    names = kin54.character.link_names
    assert {names[i] for i in np.flatnonzero(schedule[0])} == {"LeftFoot", "LeftToeBase", "RightFoot",
                                                                 "RightToeBase"}
    assert (schedule == schedule[0]).all() and len(constraints.at_frame(1)) == len(constraints) // 3
    both = contacts_to_constraints(contacts, R, p, include_self=True)
    self_rows = int((contacts.body_b < scene.n_links).sum())
    assert len(both) == len(constraints) + 2 * self_rows


def test_friction_pyramid_edges_lie_on_the_cone():
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0] / np.sqrt(2)])
    edges = friction_pyramid(normals, 0.5, edges=4)
    along = np.einsum("kei,ki->ke", edges, normals)
    across = np.linalg.norm(edges - along[..., None] * normals[:, None], axis=-1)
    np.testing.assert_allclose(along, 1.0)
    np.testing.assert_allclose(across, 0.5)
    np.testing.assert_allclose(edges.sum(1) / 4, normals, atol=1e-12)  # symmetric around the normal


def test_penalty_forces():
    n = np.array([[0.0, 0.0, 1.0]] * 4)
    d = np.array([-0.002, -0.002, -0.002, 0.01])
    v = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
    f = penalty_forces(d, n, v, stiffness_npm=1e5, damping_nspm=100.0, friction=0.5)
    np.testing.assert_allclose(f[0], [0.0, 0.0, 200.0])
    np.testing.assert_allclose(f[1], [-100.0, 0.0, 200.0])  # sliding fast: capped at mu f_n, against the motion
    np.testing.assert_allclose(f[2], [0.0, -50.0, 200.0])  # creeping: the regularized (viscous) part
    np.testing.assert_allclose(f[3], 0.0)
    assert stiffness_for(686.0, 4, 0.002) == pytest.approx(85750.0)


def _wall_scene(kin, approximation):
    shapes_scene = build_scene(kin, ground=False, self_collision=False)
    hand = kin.character.index("LeftHand")
    R, p = batch_link_frames(kin, kin.neutral())
    tip = float((shapes_scene.link_shapes[hand].vertices @ R[0, hand].T + p[0, hand])[:, 0].max())
    box = trimesh.creation.box(extents=[0.2, 3.0, 3.0])
    box.apply_translation([tip + 0.05 + 0.1, 1.0, 0.0])
    wall = environment_body(f"/World/Wall_{approximation}", box.vertices, box.faces, approximation)
    return build_scene(kin, shapes_scene.link_shapes, environment=[wall], ground=False, self_collision=False), tip


@pytest.mark.parametrize("approximation", ["convexHull", "none"])
def test_a_hand_pushed_into_a_wall_stops_at_its_surface(kin54, approximation):
    scene, tip = _wall_scene(kin54, approximation)
    wall_x = tip + 0.05
    F = 21
    Q = np.tile(kin54.neutral(), (F, 1))
    Q[:, 0] = np.linspace(0.0, 0.15, F)  # the whole character slides 15 cm towards the wall
    before, _ = query_motion(scene, Q, 0.002)
    assert before.min_distance_per_frame().min() < -0.06  # without a response the hand goes 7 cm in
    out, reports = project_motion(scene, Q, tolerance_m=2e-4)
    after, _ = query_motion(scene, out, 0.05)
    assert after.distance.min() >= -2e-4
    hand = kin54.character.index("LeftHand")
    R, p = batch_link_frames(kin54, out)
    tip_x = np.array([(scene.link_shapes[hand].vertices @ R[f, hand].T + p[f, hand])[:, 0].max() for f in range(F)])
    pushed = np.flatnonzero(Q[:, 0] > 0.05 + 1e-9)
    assert np.all(np.abs(tip_x[pushed] - wall_x) < 2e-3)  # held at the surface, not in it, not bounced off
    free = np.flatnonzero(Q[:, 0] < 0.05 - 1e-9)
    np.testing.assert_allclose(out[free], Q[free])  # frames before the contact are untouched
    assert {r.status for r in reports[: len(free)]} == {"clear"}
    assert {r.status for r in reports[len(free) + 1:]} == {"resolved"}


def test_projection_can_lock_links(kin54):
    scene, _ = _wall_scene(kin54, "convexHull")
    q = kin54.neutral()
    q[0] = 0.1
    fixed, report = project_configuration(scene, q, locked_links=["Hips"])
    assert report.status == "resolved" and report.depth_after_m <= 1e-4
    np.testing.assert_allclose(fixed[:7], q[:7])  # the root did not move: the arm gave way
    with pytest.raises(InputError, match="link 'Tail' does not exist"):
        project_configuration(scene, q, locked_links=["Tail"])


def test_a_falling_body_settles_on_the_ground(kin54):
    scene = build_scene(kin54, self_collision=False)
    q0 = kin54.neutral()
    q0[3:7] = (Rotation.from_euler("x", 90, degrees=True) * Rotation.from_euler("z", 4, degrees=True)).as_quat()
    q0[1] = -0.55  # lying, tilted 4 degrees, its lowest point about 30 cm above the ground
    F = 46
    out, report = simulate_contact_response(scene, np.tile(q0, (F, 1)), 1 / 30, substeps=6)
    assert report.status == "settled" and report.final_speed_mps < 0.02
    assert report.depth_m.max() <= 0.002
    assert report.impulse_ns.sum() > 0
    lowest, _ = query_motion(scene, out, 0.5)
    low = lowest.min_distance_per_frame()
    assert low[0] > 0.2 and np.all(low >= -0.002)
    assert abs(low[-1]) <= 0.002  # resting on the ground, not above it
    np.testing.assert_allclose(out[-5:], np.tile(out[-1], (5, 1)), atol=2e-3)  # and no longer moving
    np.testing.assert_allclose(out[:, 7:], np.tile(q0[7:], (F, 1)))  # the joints kept the motion's pose


def test_a_standing_character_dropped_lands_on_its_soles(kin54):
    """With feet that lie on the ground (heel to toes), a standing drop lands upright, not tipping over."""
    scene = build_scene(kin54, self_collision=False)
    q0 = kin54.neutral()
    q0[1] = 0.3  # 30 cm above its rest height
    out, report = simulate_contact_response(scene, np.tile(q0, (46, 1)), 1 / 30, substeps=6)
    assert report.status == "settled" and report.depth_m.max() <= 0.002
    np.testing.assert_allclose(out[-1, :7], kin54.neutral()[:7], atol=2e-3)  # back on the ground, upright
