"""The held double integration and the root step against dense least squares."""

from __future__ import annotations

import numpy as np
import pytest

from modan_usd.solvers.motion.integration import HeldIntegrator, solve_banded_spd, stencil_rhs
from modan_usd.solvers.motion.root_step import STENCIL, root_step


def _stencils(F):
    c = np.clip(np.arange(F), 1, F - 2)
    D = np.zeros((F, F))
    for i in range(F):
        D[i, c[i] - 1:c[i] + 2] = STENCIL
    return D


@pytest.mark.parametrize("F", [3, 5, 11, 30])
def test_integrator_is_the_weighted_least_squares(F):
    rng = np.random.default_rng(F)
    for _ in range(5):
        held = rng.random(F) < 0.3
        w = rng.random(F) + 0.1
        r = rng.normal(size=(F, 3))
        dx = HeldIntegrator(held, smallest=1e-6).solve(r, w)
        D = _stencils(F)
        free = ~held
        A = (np.sqrt(w)[:, None] * D)[:, free]
        ref = np.zeros((F, 3))
        if free.any():
            ref[free] = np.linalg.solve(A.T @ A + 1e-6 * np.eye(free.sum()), A.T @ (np.sqrt(w)[:, None] * r))
        np.testing.assert_allclose(dx, ref, atol=1e-8)
        assert (dx[held] == 0).all()


def test_zero_weight_on_held_frames_is_integrate_and_spread_the_drift():
    """The paper's reading: integrate forward from a held frame, take the end drift back along a line."""
    F = 13
    held = np.zeros(F, dtype=bool)
    held[[0, 12]] = True
    rng = np.random.default_rng(4)
    h2a = rng.normal(size=(F, 1))
    w = np.where(held, 0.0, 1.0)
    dx = HeldIntegrator(held, smallest=1e-12).solve(h2a, w)
    # forward integration x_{i+1} = 2 x_i - x_{i-1} + h^2 a_i from x_0 = x_1 = 0, then subtract the line
    x = np.zeros(F)
    for i in range(1, F - 1):
        x[i + 1] = 2 * x[i] - x[i - 1] + h2a[i, 0]
    x -= np.arange(F) / (F - 1) * x[-1]
    np.testing.assert_allclose(dx[:, 0], x, atol=1e-6)


@pytest.mark.parametrize("F", [3, 6, 15])
def test_root_step_is_the_block_least_squares(F):
    rng = np.random.default_rng(F + 100)
    G = rng.normal(size=(F, 9, 6))
    r = rng.normal(size=(F, 9))
    held = rng.random(F) < 0.3
    N = rng.normal(size=(F, 6, 6)) * 0.1
    h, mu = 0.05, 1e-9
    u = root_step(G, r, held, h, proximity=N, smallest=mu)
    c = np.clip(np.arange(F), 1, F - 2)
    A = np.zeros((6 * F, 6 * F))
    b = np.zeros(6 * F)
    for i in range(F):
        row = np.zeros((9, 6 * F))
        for a in range(3):
            row[:, 6 * (c[i] - 1 + a):6 * (c[i] + a)] += STENCIL[a] * G[i] / h ** 2
        A += row.T @ row
        b -= row.T @ r[i]
        A[6 * i:6 * i + 6, 6 * i:6 * i + 6] += N[i].T @ N[i]
    free = np.repeat(~held, 6)
    ref = np.zeros(6 * F)
    if free.any():
        Af = A[np.ix_(free, free)]
        ref[free] = np.linalg.solve(Af + mu * np.trace(Af) / Af.shape[0] * np.eye(Af.shape[0]), b[free])
    np.testing.assert_allclose(u.ravel(), ref, atol=1e-7 * max(1.0, np.abs(ref).max()))



def _reference_rhs(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The stencil sums ``D2^T (w x)`` as NumPy's ``np.add.at`` and slice updates compute them."""
    F = x.shape[0]
    wr = np.zeros_like(x)
    np.add.at(wr, np.clip(np.arange(F), 1, F - 2), weights[:, None] * x)
    rhs = np.zeros_like(wr)
    rhs[:-2] += wr[1:-1]
    rhs[1:-1] -= 2.0 * wr[1:-1]
    rhs[2:] += wr[1:-1]
    return rhs

def test_repeated_solves_equal_a_fresh_integrators_bit_for_bit():
    """The band kept for the last weights and the stencil sums (np.add.at's order) change no bit."""
    rng = np.random.default_rng(7)
    for F in (3, 4, 30):
        held = rng.random(F) < 0.3
        weights = np.where(held, 0.5, 1.0)
        reused = HeldIntegrator(held)
        for _ in range(3):
            x = rng.normal(size=(F, 5))
            x[rng.random(x.shape) < 0.2] = -0.0
            fresh = HeldIntegrator(held).solve(x, weights)
            assert np.array_equal(reused.solve(x, weights), fresh)
            # the reference stencil sums
            rhs = _reference_rhs(x, weights)
            expected = np.zeros_like(x)
            expected[reused.free] = solve_banded_spd(reused._band(weights), rhs[reused.free])
            assert np.array_equal(fresh, expected)
        other = rng.random(F) + 0.1  # other weights, another band
        assert np.array_equal(reused.solve(x, other), HeldIntegrator(held).solve(x, other))


def test_stencil_rhs_is_the_slice_updates_bit_for_bit():
    """The compiled right-hand side equals NumPy's slice sums on the free rows, signed zeros included."""
    rng = np.random.default_rng(8)
    for F in (4, 5, 6, 31):
        held = rng.random(F) < 0.3
        free = np.flatnonzero(~held)
        weights = np.where(held, rng.random(F), 1.0)
        x = rng.normal(size=(F, 7))
        x[rng.random(x.shape) < 0.3] = -0.0
        rhs = _reference_rhs(x, weights)
        out = np.empty((free.size, 7))
        stencil_rhs(x, weights, free, out)
        assert np.array_equal(out, rhs[free]) and np.array_equal(np.signbit(out), np.signbit(rhs[free]))
