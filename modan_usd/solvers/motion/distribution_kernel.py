r"""Compiled contact distribution of a pass (numba): the root solve and the single weighted limit solve per frame.

Per frame with an active point (see :mod:`.friction` for the problem):

1. the root rows of every pyramid edge's generalized force,
   ``B_r[i, p E + e] = sum_d J_p[d, r_i] e_pe[d]`` (unweighted, kept for the
   root step), and ``B~ = W B_r``, ``b = W g_r``;
2. ``min_{c >= 0} ||B~ c - b||^2 + lambda^2 ||c||^2`` by the active-set steps of
   :mod:`.nnls_kernel` (:mod:`.active_set`'s interleaved copy; warm-started from the previous pass's set);
3. the joint torques this leaves, ``tau = g - sum_p J_p^T f_p`` with
   ``f_p = sum_e c_pe e_pe``; for every joint with ``|tau_j| > tau_max_j`` a row
   ``k (J^T e)_j c = k (g_j - s_j tau_max_j)`` (``k`` the limit weight, ``s_j``
   the sign of ``tau_j``), and the problem solved again with those rows below
   the root rows, warm-started from step 2's set.

This is :func:`.friction.distribute` with ``limit_updates = 0`` (the passes'
setting): one call for every frame instead of some forty NumPy calls on the
batch. A frame whose active set has not settled after ``max_steps`` is
flagged; the caller solves it again with the NumPy path (Lawson-Hanson
fallback).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.active_set import solve_one
from modan_usd.solvers.motion.small_products import fma


@njit(cache=True, nogil=True)
def _torques(g: np.ndarray, J: np.ndarray, edges: np.ndarray, c: np.ndarray, f: np.ndarray, tau: np.ndarray) -> None:
    """``f_p = sum_e c_pe e_pe`` (P, 3) and ``tau = g - sum_p J_p^T f_p`` (nv,) of one frame.

    Each ``tau_j``'s sum adds its products in the order ``p``, then ``d``; the sums of all ``j`` advance
    side by side (``tau`` holds them until the subtraction).
    """
    P, E = edges.shape[0], edges.shape[1]
    nv = g.shape[0]
    for p in range(P):
        for d in range(3):
            s = 0.0
            for e in range(E):
                s += c[p * E + e] * edges[p, e, d]
            f[p, d] = s
    for j in range(nv):
        tau[j] = 0.0
    for p in range(P):
        for d in range(3):
            fpd = f[p, d]
            for j in range(nv):
                tau[j] += fpd * J[p, d, j]
    for j in range(nv):
        tau[j] = g[j] - tau[j]


@njit(cache=True, nogil=True)
def distribute_frames(g: np.ndarray, J: np.ndarray, active: np.ndarray, edges: np.ndarray, root_v: int,
                      weights: np.ndarray, lam2: float, limit: np.ndarray, limit_weight: float, free: np.ndarray,
                      max_steps: int, root_columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The passes' distribution of every frame (module docstring).

    Args:
        g: (F, nv) inverse-dynamics generalized forces.
        J: (F, P, 3, nv) contact-point Jacobians.
        active: (F, P) points that may push.
        edges: (F, P, E, 3) pyramid edges.
        root_v: First velocity index of the free root.
        weights: (6,) ``W``.
        lam2: ``lambda^2``.
        limit: (nv,) torque limits (inf where none).
        limit_weight: ``k``.
        free: (F, P E) warm-start free sets (within the allowed), updated in place.
        max_steps: Active-set steps per solve.
        root_columns: (F, 6, P E) written: ``B_r`` (zero on frames without an active point).

    Returns:
        ``(c (F, P E), unsettled (F,))``: edge coefficients (clipped at 0) and the frames to redo.
    """
    F, P, E = edges.shape[0], edges.shape[1], edges.shape[2]
    nv = g.shape[1]
    m = P * E
    c = np.zeros((F, m))
    unsettled = np.zeros(F, dtype=np.bool_)
    B = np.zeros((6 + nv, m))
    b = np.zeros(6 + nv)
    allowed = np.zeros(m, dtype=np.bool_)
    A = np.empty((6 + nv, 6 + nv))
    y = np.empty(6 + nv)
    resid = np.empty(6 + nv)
    mu = np.empty(m)
    f = np.empty((P, 3))
    tau = np.empty(nv)
    for k in range(F):
        root_columns[k] = 0.0
        any_active = False
        for p in range(P):
            any_active = any_active or active[k, p]
            for e in range(E):
                allowed[p * E + e] = active[k, p]
        if not any_active:
            continue
        for p in range(P):
            for e in range(E):
                for i in range(6):
                    s = 0.0
                    for d in range(3):
                        s += J[k, p, d, root_v + i] * edges[k, p, e, d]
                    root_columns[k, i, p * E + e] = s
        for i in range(6):
            for j in range(m):
                B[i, j] = root_columns[k, i, j] * weights[i]
            b[i] = g[k, root_v + i] * weights[i]
        ck = c[k]
        if not solve_one(B[:6], b[:6], lam2, allowed, free[k], max_steps, ck, A[:6, :6], y[:6], resid[:6], mu):
            unsettled[k] = True
            continue
        for j in range(m):
            ck[j] = max(ck[j], 0.0)
        _torques(g[k], J[k], edges[k], ck, f, tau)
        r = 6
        for j in range(nv):
            if not abs(tau[j]) > limit[j]:
                continue
            for p in range(P):
                for e in range(E):
                    s = 0.0
                    for d in range(3):
                        s += J[k, p, d, j] * edges[k, p, e, d]
                    B[r, p * E + e] = s * limit_weight
            b[r] = (g[k, j] - np.sign(tau[j]) * limit[j]) * limit_weight
            r += 1
        if r == 6:
            continue
        if not solve_one(B[:r], b[:r], lam2, allowed, free[k], max_steps, ck, A[:r, :r], y[:r], resid[:r], mu):
            unsettled[k] = True
            continue
        for j in range(m):
            ck[j] = max(ck[j], 0.0)
    return c, unsettled


@njit(cache=True, nogil=True)
def edge_forces(c: np.ndarray, edges: np.ndarray, out: np.ndarray) -> None:
    """``f_p = sum_e c_pe e_pe`` for four-edge pyramids, as NumPy's ``(c (1, 4)) @ (edges (4, 3))`` rounds it.

    NumPy calls BLAS ``dgemv`` per point; OpenBLAS's kernel sums the four products of each
    component in pairs, ``(0 + fma(c_0, e_0, c_1 e_1)) + fma(c_2, e_2, c_3 e_3)`` (tested bit for bit).

    Args:
        c: (F, P * 4) edge coefficients.
        edges: (F, P, 4, 3) pyramid edges.
        out: (F, P, 3) written, N.
    """
    F, P = edges.shape[0], edges.shape[1]
    for f in range(F):
        for p in range(P):
            b = 4 * p
            for d in range(3):
                left = fma(c[f, b], edges[f, p, 0, d], c[f, b + 1] * edges[f, p, 1, d])
                right = fma(c[f, b + 2], edges[f, p, 2, d], c[f, b + 3] * edges[f, p, 3, d])
                out[f, p, d] = (0.0 + left) + right
