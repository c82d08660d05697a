"""The posing solver's compiled kernels against independent references (Pinocchio, NumPy's dense algebra)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.solvers.ik import kernels
from modan_usd.solvers.ik.sr_inverse import singularity_damping
from modan_usd.solvers.se3_table import joint_table

unit = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: 1e-3 < np.linalg.norm(v))


@pytest.fixture(scope="module")
def kin54():
    return build_model(build_humanoid(54, 1.75, 70.0))


@settings(max_examples=400, deadline=None)
@given(axis=unit, angle=st.one_of(st.floats(0.0, np.pi), st.floats(np.pi - 1e-3, np.pi), st.floats(0.0, 1e-6)))
def test_log3_equals_pinocchio_near_zero_and_near_pi(axis, angle):
    w = np.array(axis) / np.linalg.norm(axis) * angle
    R = pin.exp3(w)
    out = np.empty(3)
    theta = kernels._log3(R, out)
    ref = pin.log3(R)
    assert theta == pytest.approx(np.linalg.norm(ref), abs=1e-9)
    if angle < np.pi - 1e-7:
        np.testing.assert_allclose(out, ref, atol=1e-9)
    else:  # at pi both +w and -w are logarithms
        assert min(np.linalg.norm(out - ref), np.linalg.norm(out + ref)) < 1e-7
    np.testing.assert_allclose(pin.exp3(out), R, atol=1e-9)


def test_placement_table_is_a_live_view_of_the_workspace(kin54):
    model = kin54.model
    data = kin54.create_data()
    table = joint_table(model, data)
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        q[:3] = rng.normal(size=3)
        pin.forwardKinematics(model, data, q)
        for j in range(model.njoints):
            np.testing.assert_array_equal(table[j, :9].reshape(3, 3, order="F"), data.oMi[j].rotation)
            np.testing.assert_array_equal(table[j, 9:], data.oMi[j].translation)


def _reference_step(A, e, mu, lam2_singular, keep, cols, y_fix, sph_first, sph_Jr):
    """Dense NumPy reference of the fixed-column DLS step (same damping, closed form)."""
    A2 = A.copy()
    for f, Jr in zip(sph_first, sph_Jr, strict=True):
        A2[:, f:f + 3] = A[:, f:f + 3] @ Jr
    e2 = e - A2[:, cols] @ y_fix
    Ak = A2 * keep
    lam2 = lam2_singular + mu
    y = Ak.T @ np.linalg.solve(Ak @ Ak.T + lam2 * np.eye(len(e)), e2)
    y[cols] = y_fix
    for f, Jr in zip(sph_first, sph_Jr, strict=True):
        y[f:f + 3] = Jr @ y[f:f + 3]
    g = A2[:, cols].T @ (A @ y - e) + lam2 * y_fix
    return y, g, A2, Ak, lam2


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 18), n_cols=st.integers(0, 6), with_sphere=st.booleans(),
       mu=st.sampled_from([0.0, 1e-4, 0.3]), singular=st.booleans())
def test_single_level_step_equals_dense_reference(seed, m, n_cols, with_sphere, mu, singular):
    rng = np.random.default_rng(seed)
    nv = 30
    A = rng.normal(size=(m, nv))
    if singular and m > 1:  # two nearly equal rows: sigma_min near 0, damping on
        A[-1] = A[0] + 1e-9 * rng.normal(size=nv)
    e = rng.normal(size=m)
    cols = np.sort(rng.choice(np.arange(9, nv), size=n_cols, replace=False)).astype(np.intp)
    sph_first = np.array([3], dtype=np.intp) if with_sphere else np.zeros(0, dtype=np.intp)
    if with_sphere:
        cols = np.concatenate([[4], cols]).astype(np.intp)
    sph_Jr = np.array([pin.Jexp3(rng.normal(size=3))]) if with_sphere else np.zeros((0, 3, 3))
    keep = np.ones(nv)
    keep[cols] = 0.0
    y_fix = rng.normal(size=len(cols)) * 0.1
    warm = np.full(m, 1.0 / np.sqrt(m))
    A2, G, L = np.zeros((m, nv)), np.zeros((m, m)), np.zeros((m, m))
    y, g = np.empty(nv), np.empty(len(cols))
    threshold, max_damping = 0.05, 0.1
    lam2, sigma, ok = kernels.solve_single(A, e, mu, warm, threshold, max_damping, keep, cols, y_fix, sph_first,
                                           sph_Jr, A2, G, L, y, g)
    assert ok and np.isfinite(y).all()
    # sigma_min: an upper bound of the true one (one inverse-iteration step), and the damping of that estimate
    _, _, A2_ref, Ak_ref, _ = _reference_step(A, e, 0.0, 1.0, keep, cols, y_fix, sph_first, sph_Jr)  # A only
    true_sigma = np.sqrt(max(np.linalg.eigvalsh(Ak_ref @ Ak_ref.T).min(), 0.0))
    assert sigma >= true_sigma * (1.0 - 1e-9) - 1e-9
    lam2_singular = lam2 - mu
    assert lam2_singular <= singularity_damping(sigma, threshold, max_damping) + 1e-15
    np.testing.assert_allclose(A2, A2_ref, atol=1e-12)
    well_posed = lam2 > 1e-10 or np.linalg.cond(Ak_ref @ Ak_ref.T) < 1e8
    e_new = rng.normal(size=m)
    delta = np.empty(nv)
    kernels.chord_single(A2, L, m, e_new, cols, sph_first, sph_Jr, delta)
    if not well_posed:  # the estimate had not found the singularity yet: only finiteness is promised
        assert np.isfinite(delta).all()
        return
    y_ref, g_ref, _, _, _ = _reference_step(A, e, mu, lam2_singular, keep, cols, y_fix, sph_first, sph_Jr)
    np.testing.assert_allclose(y, y_ref, atol=1e-7 * (1.0 + np.abs(y_ref).max()))
    np.testing.assert_allclose(g, g_ref, atol=1e-6 * (1.0 + np.abs(g_ref).max(initial=0.0)))
    # the chord from the same factorization: the same damped operator on another right-hand side
    Ak = A2 * keep
    ref = Ak.T @ np.linalg.solve(Ak @ Ak.T + lam2 * np.eye(m), e_new)
    ref[cols] = 0.0
    for f, Jr in zip(sph_first, sph_Jr, strict=True):
        ref[f:f + 3] = Jr @ ref[f:f + 3]
    np.testing.assert_allclose(delta, ref, atol=1e-7 * (1.0 + np.abs(ref).max()))


def test_sigma_min_estimate_tightens_with_warm_starts():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(12, 40))
    true_sigma = np.linalg.svd(A, compute_uv=False).min()
    warm = np.full(12, 1.0 / np.sqrt(12))
    buffers = np.zeros((12, 40)), np.zeros((12, 12)), np.zeros((12, 12))
    estimates = []
    for _ in range(30):
        y, g = np.empty(40), np.empty(0)
        _, sigma, _ = kernels.solve_single(A, rng.normal(size=12), 0.0, warm, 1e-3, 0.1, np.ones(40),
                                           np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0, dtype=np.intp),
                                           np.zeros((0, 3, 3)), *buffers, y, g)
        estimates.append(sigma)
    assert all(s >= true_sigma * (1 - 1e-12) for s in estimates)
    assert estimates[-1] == pytest.approx(true_sigma, rel=1e-3)  # inverse iteration: the eigen-gap sets the rate
    assert all(b <= a * (1 + 1e-12) for a, b in zip(estimates, estimates[1:], strict=False))
    assert estimates[0] > estimates[-1]


@given(st.lists(st.floats(-4.0, 4.0), min_size=1, max_size=40))
def test_count_outside_counts_the_box_violations(values):
    c = np.array(values)
    low, high = np.full(len(c), -1.0), np.full(len(c), 2.0)
    assert kernels.count_outside(c, low, high) == int(np.sum((c < low) | (c > high)))


@given(st.lists(st.tuples(st.sampled_from([-1.0, 1.0]), st.floats(-1e-6, 1e-6)), max_size=12))
def test_count_pulling_counts_the_wrong_signed_multipliers(clamps):
    sides = np.array([s for s, _ in clamps])
    g = np.array([v for _, v in clamps])
    assert kernels.count_pulling(sides, g, 1e-12) == int(np.sum(sides * g > 1e-12))


def test_joint_step_and_bounds_helpers():
    winv = np.array([1.0, 0.5, 2.0])
    dq = np.empty(3)
    assert kernels.joint_step(winv, np.array([0.1, -1.0, 0.2]), dq) == pytest.approx(0.5)
    np.testing.assert_allclose(dq, [0.1, -0.5, 0.4])
    assert np.isnan(kernels.joint_step(winv, np.array([0.1, np.nan, 0.2]), dq))  # a NaN step is never hidden
    index = np.zeros(4, dtype=np.intp)
    n = kernels.at_bounds(np.array([-1.0, 0.0, 2.0, 3.0]), np.full(4, -1.0), np.full(4, 2.0), index)
    assert index[:n].tolist() == [0, -1 - 2, -1 - 3]
