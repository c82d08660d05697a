"""Contact points, schedules, friction pyramids and the distribution of the root's force."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from motions import humanoid, vertical_jump, walk
from scipy.optimize import nnls

from modan_usd.errors import InputError
from modan_usd.solvers.motion import (
    ContactSchedule,
    contact_positions,
    detect_contacts,
    detect_contacts_at_keys,
    foot_contact_points,
    friction_pyramid,
    schedule_from_intervals,
)
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace
from modan_usd.solvers.motion.evaluation import Evaluator
from modan_usd.solvers.motion.friction import DistributionSettings, distribute
from modan_usd.solvers.motion.layout import joint_layout
from modan_usd.solvers.motion.nnls import active_set_reference, nnls_rows
from modan_usd.solvers.motion.nnls_kernel import active_set_steps

G = 9.80665


@pytest.fixture(scope="module")
def kin():
    return humanoid()


def test_foot_points_lie_on_the_sole_at_rest(kin):
    points = foot_contact_points(kin)
    assert len(points) == 10
    P = contact_positions(kin, kin.neutral()[None], points)[0]
    np.testing.assert_allclose(P[:, 1], 0.0, atol=1e-12)
    left = [p for p, point in zip(P, points, strict=True) if point.link.startswith("Left")]
    assert all(x > 0 for x, _, _ in left)
    names = {point.name for point in points}
    assert {"LeftFoot.heel_inner", "LeftFoot.ball_outer", "LeftToeBase.tip"} <= names
    outer = P[[point.name for point in points].index("LeftFoot.ball_outer")]
    inner = P[[point.name for point in points].index("LeftFoot.ball_inner")]
    assert outer[0] > inner[0]  # outer is away from the midline


def test_detect_contacts_on_a_still_standing_pose(kin):
    Q = np.tile(kin.neutral(), (5, 1))
    schedule = detect_contacts(kin, Q, 30.0)
    assert schedule.active.all()
    Q[:, 1] += 0.05
    assert not detect_contacts(kin, Q, 30.0).active.any()


def test_detect_contacts_at_keys_of_the_jump(kin):
    motion = vertical_jump(kin)
    schedule = detect_contacts_at_keys(kin, motion)
    flight = schedule.flight
    keys = motion.key_indices
    assert flight[keys[2] + 1:keys[4]].all()  # between take-off and landing nothing touches
    assert not flight[:keys[2] + 1].any() and not flight[keys[4]:].any()
    heel = [p.name for p in schedule.points].index("LeftFoot.heel_inner")
    assert not schedule.active[keys[2], heel]  # take-off on the toes


def test_schedule_from_intervals_by_link_and_point(kin):
    points = foot_contact_points(kin)
    times = np.arange(10) / 10.0
    schedule = schedule_from_intervals(points, times, {"LeftFoot": [(0.2, 0.5)], "RightToeBase.tip": [(0.0, 0.0)]})
    left = [i for i, p in enumerate(points) if p.link == "LeftFoot"]
    assert schedule.active[2:6][:, left].all() and not schedule.active[6:, left].any()
    assert schedule.active[0, -1] and not schedule.active[1:, -1].any()
    assert schedule.intervals(left[0]) == [(2, 6)]
    with pytest.raises(InputError, match="contact point or link 'Nose' does not exist"):
        schedule_from_intervals(points, times, {"Nose": [(0.0, 1.0)]})
    with pytest.raises(InputError, match="ends"):
        schedule_from_intervals(points, times, {"LeftFoot": [(0.5, 0.2)]})


def test_schedule_shape_is_checked(kin):
    with pytest.raises(InputError, match="shape"):
        ContactSchedule(foot_contact_points(kin), np.zeros((4, 3), dtype=bool))


@pytest.mark.parametrize("edges", [4, 8])
def test_pyramid_is_inscribed_in_the_cone(edges):
    mu = 0.8
    e = friction_pyramid(mu, np.array([0.0, 1.0, 0.0]), edges)
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0)
    tangential = np.linalg.norm(e[:, [0, 2]], axis=1)
    np.testing.assert_allclose(tangential / e[:, 1], mu)
    rng = np.random.default_rng(0)
    f = rng.random((100, edges)) @ e  # any non-negative combination is inside the cone
    assert (np.linalg.norm(f[:, [0, 2]], axis=1) <= mu * f[:, 1] + 1e-12).all()


def test_nnls_rows_matches_lawson_hanson():
    rng = np.random.default_rng(1)
    B = rng.normal(size=(20, 6, 24))
    b = rng.normal(size=(20, 6)) * 5
    allowed = rng.random((20, 24)) < 0.8
    c, free, _ = nnls_rows(B, b, 1e-2, allowed)
    for k in range(20):
        cols = np.flatnonzero(allowed[k])
        ref = nnls(np.vstack([B[k][:, cols], 1e-2 * np.eye(cols.size)]), np.r_[b[k], np.zeros(cols.size)])[0]
        np.testing.assert_allclose(c[k, cols], ref, atol=1e-9)
        assert (c[k, ~allowed[k]] == 0).all()


@pytest.mark.parametrize("warm", [False, True])
def test_active_set_kernel_matches_the_numpy_steps(warm):
    """The compiled steps reach the same free sets and minimizers (to rounding) as the batched NumPy ones."""
    rng = np.random.default_rng(3)
    n, r, m = 40, 8, 16
    B = rng.normal(size=(n, r, m))
    b = rng.normal(size=(n, r)) * 5
    allowed = rng.random((n, m)) < 0.8
    allowed[:3] = False                          # problems with nothing to distribute
    start = (rng.random((n, m)) < 0.5) & allowed if warm else allowed.copy()
    for steps in (1, 2, 10):
        free_k, free_r = start.copy(), start.copy()
        c_k, settled_k = active_set_steps(B, b, 1e-4, allowed, free_k, steps)
        c_r, settled_r = active_set_reference(B, b, 1e-4, allowed, free_r, steps)
        assert np.array_equal(settled_k, settled_r) and np.array_equal(free_k, free_r)
        np.testing.assert_allclose(c_k, c_r, rtol=1e-9, atol=1e-9)
        assert (c_k[:3] == 0.0).all() and settled_k[:3].all()


def test_standing_still_is_carried_by_the_feet(kin):
    q = kin.neutral()
    schedule = detect_contacts(kin, np.tile(q, (3, 1)), 30.0)
    ev = Evaluator(kin, joint_layout(kin), schedule).evaluate(np.tile(q, (3, 1)), 30.0)
    weight = kin.character.total_mass_kg * G
    assert np.abs(ev.root_residual).max() < 1e-3 * weight
    np.testing.assert_allclose(ev.distribution.forces_N.sum(axis=1)[:, 1], weight, rtol=1e-5)
    normal = ev.distribution.forces_N[..., 1]
    assert (normal >= -1e-9).all()


def test_without_contacts_the_whole_weight_is_residual(kin):
    q = kin.neutral()
    schedule = ContactSchedule(foot_contact_points(kin), np.zeros((3, 10), dtype=bool))
    ev = Evaluator(kin, joint_layout(kin), schedule).evaluate(np.tile(q, (3, 1)), 30.0)
    np.testing.assert_allclose(ev.root_residual[:, 1], kin.character.total_mass_kg * G, rtol=1e-9)


def test_a_pull_cannot_be_supplied():
    """Ground contacts only push: a body that must be pulled down keeps that as residual."""
    kin = humanoid()
    q = kin.neutral()
    ws = DynamicsWorkspace(kin, foot_contact_points(kin))
    a = np.zeros(kin.nv)
    a[1] = -2.0 * G  # accelerating downwards faster than gravity
    sw = ws.sweep(q[None], np.zeros((1, kin.nv)), a[None])
    layout = joint_layout(kin)
    edges = np.broadcast_to(friction_pyramid(0.8, np.array([0.0, 1.0, 0.0])), (1, 10, 4, 3))
    dist = distribute(sw.g, sw.J_points, np.ones((1, 10), bool), edges, layout.root_v, DistributionSettings())
    np.testing.assert_allclose(dist.forces_N, 0.0, atol=1e-9)
    assert dist.remainder[0, 1] == pytest.approx(-kin.character.total_mass_kg * G, rel=1e-9)


def test_walk_contacts_alternate(kin):
    motion = walk(kin)
    schedule = detect_contacts_at_keys(kin, motion)
    left = np.array([p.link.startswith("Left") for p in schedule.points])
    on_left = schedule.active[:, left].any(axis=1)
    on_right = schedule.active[:, ~left].any(axis=1)
    assert (on_left | on_right).all()  # always on at least one foot
    assert (on_left & ~on_right).any() and (on_right & ~on_left).any()  # single stance on each side
    _ = pin  # Pinocchio is the reference everywhere else


def test_compiled_distribution_matches_the_numpy_steps():
    """The passes' distribution (no aim updates) compiled and in NumPy: same forces to round-off, same sets."""
    from dataclasses import replace

    from modan_usd.solvers.motion.dynamics import DynamicsWorkspace
    from modan_usd.solvers.motion.finite_differences import velocities_accelerations
    from modan_usd.solvers.motion.friction import DistributionSettings, distribute, friction_pyramid
    from modan_usd.solvers.motion.layout import joint_layout

    kin = humanoid()
    motion = walk(kin)
    schedule = detect_contacts_at_keys(kin, motion)
    V, A = velocities_accelerations(kin, motion.Q, motion.fps)
    sweep = DynamicsWorkspace(kin, schedule.points).sweep(motion.Q, V, A)
    settings = replace(DistributionSettings(), limit_updates=0)
    edges = np.broadcast_to(friction_pyramid(0.8, kin.character.up_vector), schedule.active.shape + (4, 3))
    limit = joint_layout(kin).torque_limit_nm * 0.5  # some joints over: the limit rows are exercised
    out = {}
    for compiled in (True, False):
        first = distribute(sweep.g, sweep.J_points, schedule.active, edges, 0, settings, limit, compiled=compiled)
        out[compiled] = (first, distribute(sweep.g, sweep.J_points, schedule.active, edges, 0, settings, limit,
                                           first.free_sets, compiled=compiled))
    for a, b in zip(out[True], out[False], strict=True):
        np.testing.assert_allclose(a.forces_N, b.forces_N, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.root_columns, b.root_columns, rtol=1e-12, atol=1e-12)
        assert np.array_equal(a.free_sets, b.free_sets)


def test_edge_forces_are_numpys_product_bit_for_bit():
    """The compiled four-edge forces are NumPy's per-point ``c @ edges`` (bit for bit with this host's OpenBLAS;
    compared to a few units in the last place, as another BLAS may order its fma differently)."""
    from modan_usd.solvers.motion.distribution_kernel import edge_forces
    from modan_usd.solvers.motion.friction import friction_pyramid

    rng = np.random.default_rng(11)
    F, P = 30, 10
    pyramid = friction_pyramid(0.8, np.array([0.0, 1.0, 0.0]))
    for edges in (rng.normal(size=(F, P, 4, 3)), np.broadcast_to(pyramid, (F, P, 4, 3)).copy()):
        c = np.abs(rng.normal(size=(F, 4 * P))) * 10.0 ** rng.uniform(-3, 3, size=(F, 4 * P))
        c[rng.random(c.shape) < 0.5] = 0.0  # edges outside the active set
        expected = (c.reshape(F, P, 1, 4) @ edges)[:, :, 0]
        out = np.empty((F, P, 3))
        edge_forces(c, edges, out)
        np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14 * np.abs(expected).max())
