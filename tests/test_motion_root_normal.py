"""The root step's compiled normal blocks against the rows they stand for (NumPy), and the step from them."""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation

from modan_usd.solvers.dense_kernels import cho_solve, cholesky
from modan_usd.solvers.motion.root_correction import com_shift
from modan_usd.solvers.motion.root_normal import root_normal
from modan_usd.solvers.motion.root_step import absorbed_inverse, root_sensitivity, root_step, root_step_normal


def _problem(F: int = 7, m: int = 16, seed: int = 3):
    rng = np.random.default_rng(seed)
    R = Rotation.random(F, random_state=seed).as_matrix()
    rho = rng.normal(scale=0.2, size=(F, 3))
    X = rng.normal(size=(F, 6, 6))
    M_rr = X @ X.transpose(0, 2, 1) + 6 * np.eye(6)
    columns = rng.normal(size=(F, 6, m))
    free = rng.random((F, m)) < 0.5
    free[0] = False  # a flight frame: nothing absorbs
    w = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    delta = rng.normal(size=(F, 6))
    damping = np.where(free.any(axis=1), 0.3, 0.0)
    return R, rho, M_rr, columns, free, w, 0.05, delta, damping


def test_root_normal_blocks_are_those_of_the_rows():
    R, rho, M_rr, columns, free, w, reg, delta, damping = _problem()
    F, h, gamma = R.shape[0], 1 / 30, 1e-4
    H, P, inner, A = (np.empty((F, 6, 6)) for _ in range(4))
    g = np.empty((F, 6))
    root_normal(R, rho, M_rr, columns, free, w, reg, delta, damping, gamma, h, H, g, P, inner, A)
    Ad = np.zeros((F, 6, 6))
    Ad[:, :3, :3] = Ad[:, 3:, 3:] = R
    AdT = Ad.transpose(0, 2, 1) @ com_shift(rho)
    WM = Ad @ (w[:, None] * M_rr) @ AdT
    G = Ad @ root_sensitivity(M_rr, columns, free, w, reg) @ AdT
    rows = np.concatenate([G, np.sqrt(damping)[:, None, None] * WM], axis=1)
    r = np.concatenate([(Ad @ (delta * w)[..., None])[..., 0], np.zeros((F, 6))], axis=1)
    N = np.sqrt(gamma) / h ** 2 * WM
    np.testing.assert_allclose(A, AdT, atol=1e-15)
    np.testing.assert_allclose(inner, absorbed_inverse(columns, free, w, reg), rtol=1e-10, atol=1e-12)
    scale = np.abs(H).max()
    np.testing.assert_allclose(H, rows.transpose(0, 2, 1) @ rows / h ** 4, rtol=1e-10, atol=1e-12 * scale)
    np.testing.assert_allclose(g, (rows.transpose(0, 2, 1) @ r[..., None])[..., 0] / h ** 2, rtol=1e-10,
                               atol=1e-12 * np.abs(g).max())
    np.testing.assert_allclose(P, N.transpose(0, 2, 1) @ N, rtol=1e-10, atol=1e-12 * np.abs(P).max())
    held = np.zeros(F, dtype=bool)
    held[[0, -1]] = True
    np.testing.assert_allclose(root_step_normal(H, g, held, proximity=P), root_step(rows, r, held, h, proximity=N),
                               rtol=1e-8, atol=1e-14)


@njit(cache=False)
def _inner_one_sum_at_a_time(root_columns, free_sets, w, lam2, out):
    """``(B~ B~^T + lambda^2 I)^-1`` with each entry's sum over the edges taken on its own (the kernel's order)."""
    F, m = root_columns.shape[0], root_columns.shape[2]
    Bt, Abs, L, col = np.empty((6, m)), np.empty((6, 6)), np.empty((6, 6)), np.empty(6)
    for f in range(F):
        for i in range(6):
            for e in range(m):
                Bt[i, e] = w[i] * root_columns[f, i, e] if free_sets[f, e] else 0.0
        for i in range(6):
            for j in range(6):
                s = 0.0
                for e in range(m):
                    s += Bt[i, e] * Bt[j, e]
                Abs[i, j] = s + (lam2 if i == j else 0.0)
        cholesky(Abs, 6, L)
        for j in range(6):
            for i in range(6):
                col[i] = 1.0 if i == j else 0.0
            cho_solve(L, 6, col, col)
            for i in range(6):
                out[f, i, j] = col[i]


def test_root_normal_sums_over_the_edges_in_their_order():
    rng = np.random.default_rng(12)
    for F, m in ((30, 40), (5, 13)):
        columns = rng.normal(size=(F, 6, m)) * 10.0 ** rng.uniform(-2, 2, size=(F, 6, m))
        free, w = rng.random((F, m)) < 0.5, rng.random(6)
        blocks = [np.empty((F, 6, 6)), np.empty((F, 6)), np.empty((F, 6, 6)), np.empty((F, 6, 6)), np.empty((F, 6, 6))]
        root_normal(rng.normal(size=(F, 3, 3)), rng.normal(size=(F, 3)), rng.normal(size=(F, 6, 6)), columns, free, w,
                    1e-2, rng.normal(size=(F, 6)), rng.random(F), 1e-4, 1 / 30, *blocks)
        inner = np.empty((F, 6, 6))
        _inner_one_sum_at_a_time(columns, free, w, 1e-4, inner)
        assert np.array_equal(blocks[3], inner)
