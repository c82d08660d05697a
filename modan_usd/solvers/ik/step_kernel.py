"""The single-level damped least-squares step of the posing solver, compiled (numba): one call per solve.

:func:`solve_single` is the step of :mod:`~modan_usd.solvers.ik.prioritized`
when one level is active: the clamped columns fixed, spherical columns in
rotation-vector increments, the Gram matrix, its Cholesky factor with the
regularised retry, the warm-started ``sigma_min`` estimate and the damping
of :mod:`~modan_usd.solvers.ik.sr_inverse`, the step, and the clamps'
multipliers; :func:`chord_single` is the chord correction from the same
factorization. The Cholesky factorization and the triangular solves are the
written-out ones of :mod:`modan_usd.solvers.dense_kernels` (the step needs
the factorization's failure as a flag and the regularised retry in the same
call). ``tests/test_ik_kernels.py`` compares them with dense NumPy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from modan_usd.solvers.dense_kernels import cho_solve, cholesky

GRAM_REGULARIZATION = 1e-12


@njit(cache=True, nogil=True)
def _to_omega(y: np.ndarray, sph_first: np.ndarray, sph_Jr: np.ndarray) -> None:
    """Rotation-vector increments of the clamped spherical joints to angular velocity: ``y[S] = Jr y[S]``."""
    for s in range(sph_first.shape[0]):
        f = sph_first[s]
        u0, u1, u2 = y[f], y[f + 1], y[f + 2]
        for a in range(3):
            y[f + a] = sph_Jr[s, a, 0] * u0 + sph_Jr[s, a, 1] * u1 + sph_Jr[s, a, 2] * u2


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _masked_gram(A2: np.ndarray, keep: np.ndarray, G: np.ndarray) -> float:
    """``G = (A2 K)(A2 K)^T`` with ``K = diag(keep)`` (0/1); returns ``max |G_ij|``.

    The one reduction of the step worth vectorizing (m^2 nv / 2 products): compiled with reassociation
    (SIMD sums) and fused multiply-adds allowed, nothing else (NaN and inf still propagate).
    """
    m, nv = A2.shape
    B = np.empty((m, nv))
    for i in range(m):
        for col in range(nv):
            B[i, col] = A2[i, col] * keep[col]
    gmax = 0.0
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for col in range(nv):
                acc += B[i, col] * B[j, col]
            G[i, j] = acc
            G[j, i] = acc
            gmax = max(gmax, abs(acc))
    return gmax


@njit(cache=True, nogil=True)
def solve_single(A: np.ndarray, e: np.ndarray, mu: float, warm: np.ndarray, threshold: float, max_damping: float,
                 keep: np.ndarray, cols: np.ndarray, y_fix: np.ndarray, sph_first: np.ndarray, sph_Jr: np.ndarray,
                 A2: np.ndarray, G: np.ndarray, L: np.ndarray, y: np.ndarray, g: np.ndarray) -> tuple:
    """The single-level DLS step with clamped columns fixed; returns ``(lambda2, sigma_min, warm_ok)``.

    ``A2`` gets ``A`` with the clamped spheres' columns in rotation-vector increments (``A[:, S] Jr``),
    ``L`` the Cholesky factor the step used (of ``A2 K A2^T + lambda^2 I``, ``K`` = ``diag(keep)``), ``y``
    the step (fixed columns at ``y_fix``, spheres back in angular velocity), ``g`` the clamps' gradients
    ``Af^T (A y - e) + lambda^2 y_fix``. ``warm`` is the unit vector of the ``sigma_min`` inverse iteration
    (updated in place).
    """
    m, nv = A.shape
    for i in range(m):
        for col in range(nv):
            A2[i, col] = A[i, col]
    for s in range(sph_first.shape[0]):
        f = sph_first[s]
        for i in range(m):
            a0, a1, a2 = A[i, f], A[i, f + 1], A[i, f + 2]
            for b in range(3):
                A2[i, f + b] = a0 * sph_Jr[s, 0, b] + a1 * sph_Jr[s, 1, b] + a2 * sph_Jr[s, 2, b]
    e2 = e.copy()
    for i in range(m):
        for k in range(cols.shape[0]):
            e2[i] -= A2[i, cols[k]] * y_fix[k]
    gmax = _masked_gram(A2, keep, G)
    if not cholesky(G, m, L):
        for i in range(m):
            G[i, i] += GRAM_REGULARIZATION * (1.0 + gmax)
        cholesky(G, m, L)
    # sigma_min: one inverse-iteration step from the last vector (an upper bound that tightens)
    x = warm.copy()
    cho_solve(L, m, x, x)
    norm = math.sqrt(np.dot(x, x))
    warm_ok = norm > 0.0 and math.isfinite(norm)
    sigma = 0.0
    if warm_ok:
        for i in range(m):
            warm[i] = x[i] / norm
        sigma = math.sqrt(1.0 / norm)
    lam2 = 0.0
    if sigma < threshold:
        ratio = sigma / threshold
        lam2 = min(max_damping * max_damping * (1.0 - ratio * ratio), np.dot(e2, e2))
    lam2 += mu
    if lam2 > 0.0:
        for i in range(m):
            G[i, i] += lam2
        cholesky(G, m, L)
    z = np.empty(m)
    cho_solve(L, m, e2, z)
    for col in range(nv):
        acc = 0.0
        for i in range(m):
            acc += A2[i, col] * z[i]
        y[col] = acc * keep[col]
    for k in range(cols.shape[0]):
        y[cols[k]] = y_fix[k]
    _to_omega(y, sph_first, sph_Jr)
    if cols.shape[0]:
        r = np.empty(m)
        for i in range(m):
            acc = -e[i]
            for col in range(nv):
                acc += A[i, col] * y[col]
            r[i] = acc
        for k in range(cols.shape[0]):
            acc = lam2 * y_fix[k]
            for i in range(m):
                acc += A2[i, cols[k]] * r[i]
            g[k] = acc
    return lam2, sigma, warm_ok


@njit(cache=True, nogil=True)
def chord_single(A2: np.ndarray, L: np.ndarray, m: int, e_new: np.ndarray, cols: np.ndarray, sph_first: np.ndarray,
                 sph_Jr: np.ndarray, out: np.ndarray) -> None:
    """``out = A2^T (L L^T)^-1 e_new`` with the fixed columns zeroed and the spheres back in angular velocity."""
    z = np.empty(m)
    cho_solve(L, m, e_new, z)
    nv = A2.shape[1]
    for col in range(nv):
        acc = 0.0
        for i in range(m):
            acc += A2[i, col] * z[i]
        out[col] = acc
    for k in range(cols.shape[0]):
        out[cols[k]] = 0.0
    _to_omega(out, sph_first, sph_Jr)
