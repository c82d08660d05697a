"""The interleaved active-set steps and torque sums against the one-sum-at-a-time kernels, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from modan_usd.solvers.motion import nnls_kernel
from modan_usd.solvers.motion.active_set import solve_one
from modan_usd.solvers.motion.distribution_kernel import _torques


@pytest.mark.parametrize(("r", "m"), [(1, 1), (6, 40), (9, 40), (6, 7), (12, 33)])
def test_solve_one_is_the_nnls_kernels(r, m):
    rng = np.random.default_rng(r * 100 + m)
    for _ in range(30):
        B = rng.normal(size=(r, m)) * 10.0 ** rng.uniform(-2, 2, size=(r, m))
        b = rng.normal(size=r) * 100.0
        allowed = rng.random(m) < 0.8
        free0 = allowed & (rng.random(m) < 0.5)
        lam2 = 10.0 ** rng.uniform(-6, 0)
        steps = int(rng.integers(1, 11))
        outs = []
        for kernel, extra in ((nnls_kernel.solve_one, ()), (solve_one, (np.empty(m),))):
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
