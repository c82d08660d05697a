"""Manifold finite differences against motions whose velocities and accelerations are known in closed form."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from motions import humanoid
from scipy.spatial.transform import Rotation

from modan_usd.errors import InputError
from modan_usd.solvers.motion.finite_differences import (
    differences_from_steps,
    motion_derivatives,
    point_derivatives,
    velocities_accelerations,
)
from modan_usd.solvers.motion.layout import joint_layout

FPS = 60.0


@pytest.fixture(scope="module")
def kin():
    return humanoid()


def _frames(n=40):
    return np.arange(n) / FPS


def test_constant_joint_rates_are_exact(kin):
    """Joints turning at constant rates (spherical ones about fixed axes) and a root at rest: v exactly, a = 0."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=kin.nv) * 0.5
    v[:6] = 0.0
    q0 = pin.neutral(kin.model)
    Q = np.array([pin.integrate(kin.model, q0, v * t) for t in _frames()])
    V, A = velocities_accelerations(kin, Q, FPS)
    np.testing.assert_allclose(V, np.tile(v, (len(Q), 1)), atol=1e-9)
    np.testing.assert_allclose(A, 0.0, atol=1e-6)


def test_moving_joints_in_flight_keep_the_centre_of_mass_on_its_differences(kin):
    """Joints swinging while the body flies: RNEA's CoM velocity and acceleration equal the central
    differences of the CoM positions on every inner frame."""
    t = np.arange(15) / 30.0
    rng = np.random.default_rng(3)
    v = rng.normal(size=kin.nv) * 2.0
    v[:6] = [0.3, 2.0, 0.1, -6.0, 0.5, 0.2]
    Q = np.array([pin.integrate(kin.model, pin.neutral(kin.model), v * ti) for ti in t])
    layout = joint_layout(kin)
    V, A = motion_derivatives(kin, Q, 30.0, layout.root_q, layout.root_v)
    data = kin.create_data()
    C = np.array([pin.centerOfMass(kin.model, data, q) for q in Q])
    for i in range(1, t.size - 1):
        pin.centerOfMass(kin.model, data, Q[i], V[i], A[i])
        np.testing.assert_allclose(data.vcom[0], (C[i + 1] - C[i - 1]) * 15.0, atol=1e-9)
        np.testing.assert_allclose(data.acom[0], (C[i + 1] - 2 * C[i] + C[i - 1]) * 900.0, atol=1e-7)


def test_spinning_rigid_body_in_free_fall_has_the_centre_of_mass_falling_with_g(kin):
    """A rigid body turning at 12 rad/s about a fixed axis with its CoM on a parabola (a tucked somersault):
    the root's rows at the CoM (the optimizer's flight frames) make the implied CoM acceleration exactly g
    and its velocity the parabola's, whatever the spin (the SE(3) screw differences of
    ``velocities_accelerations`` would report tens of newtons of ghost force here)."""
    t = np.arange(20) / 30.0
    q0 = pin.neutral(kin.model)
    data = kin.create_data()
    Q = np.tile(q0, (t.size, 1))
    c_target = np.stack([0.1 * t, 1.2 + 2.9 * t - 0.5 * 9.81 * t ** 2, 0.3 * t], axis=1)
    for i, ti in enumerate(t):
        Q[i, 3:7] = Rotation.from_rotvec([-12.0 * ti, 0.0, 0.0]).as_quat()
        Q[i, :3] = 0.0
        Q[i, :3] = c_target[i] - pin.centerOfMass(kin.model, data, Q[i])
    layout = joint_layout(kin)
    V, A = motion_derivatives(kin, Q, 30.0, layout.root_q, layout.root_v)
    for i in range(1, t.size - 1):
        pin.centerOfMass(kin.model, data, Q[i], V[i], A[i])
        np.testing.assert_allclose(data.acom[0], [0.0, -9.81, 0.0], atol=1e-8)
        np.testing.assert_allclose(data.vcom[0], [0.1, 2.9 - 9.81 * t[i], 0.3], atol=1e-8)
    np.testing.assert_allclose(A[1:-1, 3], 0.0, atol=1e-8)
    np.testing.assert_allclose(V[:, 3], -12.0, atol=1e-8)


def test_quadratic_angles_and_free_fall_root(kin):
    """Revolute angles theta(t) = a t^2 / 2 and a non-rotating root falling under g: exact accelerations."""
    layout = joint_layout(kin)
    t = _frames()
    Q = np.tile(pin.neutral(kin.model), (t.size, 1))
    accel = np.linspace(0.5, 2.0, layout.rev_q.size)
    Q[:, layout.rev_q] = 0.5 * accel * t[:, None] ** 2
    Q[:, 1] = 2.0 + 1.0 * t - 0.5 * 9.81 * t ** 2
    V, A = velocities_accelerations(kin, Q, FPS)
    np.testing.assert_allclose(A[:, layout.rev_v], np.tile(accel, (t.size, 1)), atol=1e-8)
    np.testing.assert_allclose(A[:, 1], -9.81, atol=1e-8)
    inner = slice(1, -1)
    np.testing.assert_allclose(V[inner, 1], 1.0 - 9.81 * t[inner], atol=1e-9)


def test_spherical_joint_spinning_about_a_fixed_axis(kin):
    layout = joint_layout(kin)
    slot, vslot = layout.sph_q[0], layout.sph_v[0]
    axis = np.array([0.3, -0.4, 0.866])
    axis /= np.linalg.norm(axis)
    t = _frames()
    angle = 0.7 * t + 0.5 * 1.3 * t ** 2
    Q = np.tile(pin.neutral(kin.model), (t.size, 1))
    Q[:, slot:slot + 4] = Rotation.from_rotvec(angle[:, None] * axis).as_quat()
    V, A = velocities_accelerations(kin, Q, FPS)
    inner = slice(1, -1)
    np.testing.assert_allclose(V[inner, vslot:vslot + 3], (0.7 + 1.3 * t[inner])[:, None] * axis, atol=1e-9)
    np.testing.assert_allclose(A[inner, vslot:vslot + 3], np.tile(1.3 * axis, (t.size - 2, 1)), atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_second_order_accuracy_on_smooth_random_motion(seed):
    """Halving the step divides the acceleration error by about 4 (central differences)."""
    kin = humanoid()
    rng = np.random.default_rng(seed)
    v0, a0 = rng.normal(size=kin.nv) * 0.3, rng.normal(size=kin.nv) * 0.3

    def error(fps):
        t = np.arange(-2, 3) / fps
        Q = np.array([pin.integrate(kin.model, pin.neutral(kin.model), v0 * s + 0.5 * a0 * s * s) for s in t])
        _, A = velocities_accelerations(kin, Q, fps)
        # reference: the same curve sampled much finer
        tf = np.arange(-2, 3) / (fps * 64)
        Qf = np.array([pin.integrate(kin.model, pin.neutral(kin.model), v0 * s + 0.5 * a0 * s * s) for s in tf])
        _, Af = velocities_accelerations(kin, Qf, fps * 64)
        return np.abs(A[2] - Af[2]).max()

    coarse, fine = error(10.0), error(20.0)
    assert fine <= coarse / 3.0 + 1e-9


def test_point_derivatives_of_a_parabola():
    t = np.arange(10) / 30.0
    P = np.stack([t, 1.0 - 4.9 * t ** 2, 0 * t], axis=1)
    V, A = point_derivatives(P, 30.0)
    np.testing.assert_allclose(A[:, 1], -9.8, atol=1e-9)
    np.testing.assert_allclose(V[1:-1, 0], 1.0, atol=1e-12)


def test_too_few_frames_and_bad_fps(kin):
    with pytest.raises(InputError, match="at least 2 frames"):
        velocities_accelerations(kin, kin.neutral()[None], 30.0)
    with pytest.raises(InputError, match="fps"):
        velocities_accelerations(kin, np.tile(kin.neutral(), (3, 1)), 0.0)


@pytest.mark.parametrize("frames", [3, 4, 30])
def test_compiled_differences_are_the_numpy_expressions_bit_for_bit(frames):
    rng = np.random.default_rng(frames)
    D = rng.normal(size=(frames - 1, 7)) * 10.0 ** rng.uniform(-6, 1, size=(frames - 1, 7))
    for fps in (30.0, np.float64(24.0), 29.97):
        V, A = differences_from_steps(D, fps)
        V_ref = np.empty_like(V)
        V_ref[0], V_ref[-1] = D[0] * fps, D[-1] * fps
        V_ref[1:-1] = 0.5 * fps * (D[:-1] + D[1:])
        A_ref = np.zeros_like(A)
        A_ref[1:-1] = (D[1:] - D[:-1]) * fps * fps
        A_ref[0], A_ref[-1] = A_ref[1], A_ref[-2]
        assert np.array_equal(V, V_ref) and np.array_equal(A, A_ref)
