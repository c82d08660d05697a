"""The per-frame normal equations of the root step in one compiled pass (numba), see :mod:`.root_step`.

For frame ``i`` with root rotation ``R``, CoM offset ``rho`` (from the root
origin, world axes; zero off a flight), root inertia block ``M_rr``, root row
weights ``W = diag(w)`` and the weighted root rows ``B~ = W B_r`` of the edges
in the active set, the root step's rows in world axes are

    G   = Ad X A,      X = lambda^2 (B~ B~^T + lambda^2 I)^-1 W M_rr      (the residual),
    K   = sqrt(beta_i) Ad Y A,   Y = W M_rr                              (stance damping),
    N   = sqrt(gamma) / h^2 Ad Y A                                       (proximity),
    r   = Ad W delta_r,

with ``Ad = diag(R, R)`` and ``A = Ad^T S``, ``S = [[I, [rho]x], [0, I]]``
(:func:`.root_correction.com_shift`). ``Ad`` is orthogonal, so the blocks
:func:`.root_step.root_step_normal` needs are, without forming the rows,

    H = A^T (X^T X + beta_i Y^T Y) A / h^4,    g = A^T X^T W delta_r / h^2,
    N^T N = gamma / h^4 A^T Y^T Y A,

and the torque-excess rows of the saturated joints (few frames) are added to
``H, g`` by the caller. ``(B~ B~^T + lambda^2 I)^-1`` is returned too (the
torque sensitivities reuse it); it is a written-out 6 x 6 Cholesky solve
(:mod:`modan_usd.solvers.dense_kernels`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.dense_kernels import cho_solve, cholesky


@njit(cache=True, nogil=True)
def _frame_transform(R: np.ndarray, rho: np.ndarray, A: np.ndarray) -> None:
    """``A = Ad^T S = [[R^T, R^T [rho]x], [0, R^T]]``."""
    A[:] = 0.0
    for i in range(3):
        for j in range(3):
            A[i, j] = R[j, i]
            A[3 + i, 3 + j] = R[j, i]
    cross = np.array([[0.0, -rho[2], rho[1]], [rho[2], 0.0, -rho[0]], [-rho[1], rho[0], 0.0]])
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += R[k, i] * cross[k, j]
            A[i, 3 + j] = s


@njit(cache=True, nogil=True)
def _congruence(K: np.ndarray, A: np.ndarray, scale: float, work: np.ndarray, out: np.ndarray) -> None:
    """``out = scale A^T K A`` for symmetric ``K`` (symmetrized)."""
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += K[i, k] * A[k, j]
            work[i, j] = s
    for i in range(6):
        for j in range(i, 6):
            s = 0.0
            for k in range(6):
                s += A[k, i] * work[k, j]
            out[i, j] = s * scale
    for i in range(6):
        for j in range(i):
            out[i, j] = out[j, i]


@njit(cache=True, nogil=True)
def root_normal(R: np.ndarray, rho: np.ndarray, M_rr: np.ndarray, root_columns: np.ndarray, free_sets: np.ndarray,
                w: np.ndarray, regularization: float, delta_r: np.ndarray, damping: np.ndarray, gamma: float,
                h: float, H: np.ndarray, g: np.ndarray, P: np.ndarray, inner: np.ndarray, A: np.ndarray) -> None:
    """The root step's blocks of every frame (see the module docstring).

    Args:
        R: (F, 3, 3) root rotations.
        rho: (F, 3) CoM offsets from the root origin (world axes), m.
        M_rr: (F, 6, 6) root block of the joint-space inertia.
        root_columns: (F, 6, m) root rows of the edges' generalized forces (unweighted).
        free_sets: (F, m) active sets.
        w: (6,) root row weights.
        regularization: ``lambda``.
        delta_r: (F, 6) the root rows of the unexplained force (root frame).
        damping: (F,) ``beta_i`` (``beta`` on frames with contacts, else 0).
        gamma: Proximity weight.
        h: Time step, s.
        H: (F, 6, 6) written: ``A^T (X^T X + beta_i Y^T Y) A / h^4``.
        g: (F, 6) written: ``A^T X^T W delta_r / h^2``.
        P: (F, 6, 6) written: ``N^T N``.
        inner: (F, 6, 6) written: ``(B~ B~^T + lambda^2 I)^-1``.
        A: (F, 6, 6) written: ``Ad^T S``.
    """
    F, m = root_columns.shape[0], root_columns.shape[2]
    lam2 = regularization * regularization
    h2, h4 = h * h, h * h * h * h
    Bt = np.empty((6, m))
    Abs, L = np.empty((6, 6)), np.empty((6, 6))
    col = np.empty(6)
    Y, X = np.empty((6, 6)), np.empty((6, 6))
    K, KY = np.empty((6, 6)), np.empty((6, 6))
    YA = np.empty((6, 6))
    for f in range(F):
        for i in range(6):
            for e in range(m):
                Bt[i, e] = w[i] * root_columns[f, i, e] if free_sets[f, e] else 0.0
        # a row's six sums over the edges advance side by side (each in the order of the edges)
        for i in range(6):
            s0 = s1 = s2 = s3 = s4 = s5 = 0.0
            for e in range(m):
                bi = Bt[i, e]
                s0 += bi * Bt[0, e]
                s1 += bi * Bt[1, e]
                s2 += bi * Bt[2, e]
                s3 += bi * Bt[3, e]
                s4 += bi * Bt[4, e]
                s5 += bi * Bt[5, e]
            Abs[i, 0], Abs[i, 1], Abs[i, 2], Abs[i, 3], Abs[i, 4], Abs[i, 5] = s0, s1, s2, s3, s4, s5
        for i in range(6):
            for j in range(6):
                Abs[i, j] = Abs[i, j] + (lam2 if i == j else 0.0)
        cholesky(Abs, 6, L)  # SPD: lambda^2 > 0
        for j in range(6):
            for i in range(6):
                col[i] = 1.0 if i == j else 0.0
            cho_solve(L, 6, col, col)
            for i in range(6):
                inner[f, i, j] = col[i]
        for i in range(6):
            for j in range(6):
                Y[i, j] = w[i] * M_rr[f, i, j]
        for i in range(6):
            for j in range(6):
                s = 0.0
                for k in range(6):
                    s += inner[f, i, k] * Y[k, j]
                X[i, j] = lam2 * s
        _frame_transform(R[f], rho[f], A[f])
        for i in range(6):  # K = X^T X + beta Y^T Y, KY = Y^T Y
            for j in range(6):
                s, t = 0.0, 0.0
                for k in range(6):
                    s += X[k, i] * X[k, j]
                    t += Y[k, i] * Y[k, j]
                K[i, j] = s + damping[f] * t
                KY[i, j] = t
        for i in range(6):  # g = A^T X^T W delta_r / h^2
            s = 0.0
            for k in range(6):
                s += X[k, i] * w[k] * delta_r[f, k]
            col[i] = s
        for i in range(6):
            s = 0.0
            for k in range(6):
                s += A[f, k, i] * col[k]
            g[f, i] = s / h2
        _congruence(K, A[f], 1.0 / h4, YA, H[f])
        _congruence(KY, A[f], gamma / h4, YA, P[f])
