"""The interleaved active-set steps and torque sums against the one-sum-at-a-time kernels, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from modan_usd.solvers.dense_kernels import cho_solve, cholesky
from modan_usd.solvers.motion.active_set import solve_one
from modan_usd.solvers.motion.distribution_kernel import _torques


# the active-set steps with one sum after the other (the kernel before the sums were interleaved)
@njit(cache=False)
def _free_solve_one_at_a_time(B: np.ndarray, b: np.ndarray, free: np.ndarray, lam2: float, A: np.ndarray, y: np.ndarray,
                c: np.ndarray) -> None:
    """``c = B_S^T (B_S B_S^T + lambda^2 I)^-1 b`` for one problem, into ``c`` (workspaces ``A``, ``y``)."""
    r, m = B.shape
    for p in range(r):
        for q in range(p + 1):
            s = 0.0
            for j in range(m):
                if free[j]:
                    s += B[p, j] * B[q, j]
            A[p, q] = s
        A[p, p] += lam2
    # Cholesky A = L L^T in place, then A y = b (NaN where A is not positive definite, as sqrt would give)
    if not cholesky(A, r, A):
        c[:] = np.nan
        return
    cho_solve(A, r, b, y)
    for j in range(m):
        s = 0.0
        if free[j]:
            for p in range(r):
                s += y[p] * B[p, j]
        c[j] = s


@njit(cache=False)
def _solve_one_at_a_time(B: np.ndarray, b: np.ndarray, lam2: float, allowed: np.ndarray, free: np.ndarray,
                         max_steps: int, c: np.ndarray, A: np.ndarray, y: np.ndarray, resid: np.ndarray) -> bool:
    """The active-set steps of one problem (``B`` r x m): ``c`` and ``free`` updated in place; True once settled.

    ``A`` (r x r), ``y`` and ``resid`` (r,) are workspaces.
    """
    r, m = B.shape
    for _ in range(max_steps):
        _free_solve_one_at_a_time(B, b, free, lam2, A, y, c)
        for p in range(r):
            s = -b[p]
            for j in range(m):
                s += B[p, j] * c[j]
            resid[p] = s
        same = True
        for j in range(m):
            mu = lam2 * c[j]
            for p in range(r):
                mu += resid[p] * B[p, j]
            new = allowed[j] and c[j] - mu > 0.0
            same = same and new == free[j]
            free[j] = new
        if same:
            return True
    return False


@pytest.mark.parametrize(("r", "m"), [(1, 1), (6, 40), (9, 40), (6, 7), (12, 33)])
def test_solve_one_is_the_one_sum_at_a_time_steps(r, m):
    rng = np.random.default_rng(r * 100 + m)
    for _ in range(30):
        B = rng.normal(size=(r, m)) * 10.0 ** rng.uniform(-2, 2, size=(r, m))
        b = rng.normal(size=r) * 100.0
        allowed = rng.random(m) < 0.8
        free0 = allowed & (rng.random(m) < 0.5)
        lam2 = 10.0 ** rng.uniform(-6, 0)
        steps = int(rng.integers(1, 11))
        outs = []
        for kernel, extra in ((_solve_one_at_a_time, ()), (solve_one, (np.empty(m),))):
            free, c = free0.copy(), np.full(m, 3.0)
            settled = kernel(B, b, lam2, allowed, free, steps, c, np.empty((r, r)), np.empty(r), np.empty(r), *extra)
            outs.append((settled, free, c))
        assert outs[0][0] == outs[1][0]
        assert np.array_equal(outs[0][1], outs[1][1])
        assert np.array_equal(outs[0][2], outs[1][2], equal_nan=True)


@njit(cache=False)
def _torques_one_at_a_time(g, J, edges, c, f, tau):
    P, E = edges.shape[0], edges.shape[1]
    for p in range(P):
        for d in range(3):
            s = 0.0
            for e in range(E):
                s += c[p * E + e] * edges[p, e, d]
            f[p, d] = s
    for j in range(g.shape[0]):
        s = 0.0
        for p in range(P):
            for d in range(3):
                s += f[p, d] * J[p, d, j]
        tau[j] = g[j] - s


def test_torques_are_the_sums_one_at_a_time():
    rng = np.random.default_rng(3)
    P, E, nv = 10, 4, 54
    for _ in range(20):
        g, J = rng.normal(size=nv) * 100.0, rng.normal(size=(P, 3, nv))
        edges, c = rng.normal(size=(P, E, 3)), np.abs(rng.normal(size=P * E)) * 100.0
        got = [np.empty((P, 3)), np.empty(nv)]
        want = [np.empty((P, 3)), np.empty(nv)]
        _torques(g, J, edges, c, *got)
        _torques_one_at_a_time(g, J, edges, c, *want)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
