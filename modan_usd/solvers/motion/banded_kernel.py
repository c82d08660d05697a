"""LAPACK's ``dpbsv`` (upper band, Cholesky) in one compiled call (numba), rounded as this host's OpenBLAS rounds it.

A pass solves two banded SPD systems (the integrator's pentadiagonal one with a column per
coordinate, the root step's block-pentadiagonal one); SciPy's ``dpbsv`` spends most of its time
in the per-column BLAS calls of ``dpbtrs`` (two ``dtbsv`` per right-hand side). :func:`pbsv_upper`
does LAPACK's steps with OpenBLAS's arithmetic (the ``x86_64`` kernels, compiled with FMA):

* ``dpbtf2``: ``u_jj = sqrt(a_jj)``, the row right of it scaled by ``1 / u_jj`` (``dscal``), the
  trailing block updated by ``dsyr``'s column ``axpy``: ``a_pq = fma(-x_q, x_p, a_pq)``;
* ``dtbsv`` (``U^T``): ``b_i = (b_i - dot) / u_ii``, the ``dot`` of at most ``kd`` entries a chain of
  fma (OpenBLAS's ``ddot`` below 16 entries);
* ``dtbsv`` (``U``): ``b_i /= u_ii``, then ``b_p = fma(-b_i, u_pi, b_p)`` above it.

Wider bands (the root step's, kd = 17, where ``ddot`` sums in vector lanes and LAPACK is as fast) are
left to LAPACK (:func:`.integration.solve_banded_spd`), and so is every solve when a first check
against ``dpbsv`` on this host differs (another BLAS rounds otherwise). The integrator's system
(kd = 2, a column per coordinate) takes 7 us instead of 38.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.small_products import fma

WIDEST = 15  # the widest band (kd) whose dot products the kernel rounds as OpenBLAS (a chain of fma below 16)


@njit(cache=True, nogil=True)
def pbsv_upper(ab: np.ndarray, b: np.ndarray, x: np.ndarray) -> int:
    """Solve ``A x = b`` for SPD ``A`` in LAPACK's upper band form ``ab`` (kd + 1, n), kd <= 15.

    Args:
        ab: (kd + 1, n) ``A[i, j] = ab[kd + i - j, j]`` for ``i <= j <= i + kd`` (left unchanged).
        b: (n, k) right-hand sides (left unchanged).
        x: (n, k) written: the solution.

    Returns:
        0, or ``j + 1`` when the leading minor of order ``j + 1`` is not positive definite (``x`` then undefined).
    """
    kd, n = ab.shape[0] - 1, ab.shape[1]
    U = ab.copy()
    for j in range(n):
        ajj = U[kd, j]
        if ajj <= 0.0:
            return j + 1
        ajj = np.sqrt(ajj)
        U[kd, j] = ajj
        kn = min(kd, n - 1 - j)
        inv = 1.0 / ajj
        for p in range(kn):
            U[kd - 1 - p, j + 1 + p] *= inv
        for q in range(kn):
            xq = -U[kd - 1 - q, j + 1 + q]
            for p in range(q + 1):
                r = kd + p - q
                U[r, j + 1 + q] = fma(xq, U[kd - 1 - p, j + 1 + p], U[r, j + 1 + q])
    k = b.shape[1]
    x[:, :] = b
    acc = np.empty(k)
    for i in range(n):  # U^T y = b, every column at once (each column's steps in their order)
        length = min(i, kd)
        d = U[kd, i]
        if length > 0:
            acc[:] = 0.0
            for t in range(length):
                u, row = U[kd - length + t, i], i - length + t
                for c in range(k):
                    acc[c] = fma(x[row, c], u, acc[c])
            for c in range(k):
                x[i, c] = x[i, c] - acc[c]
        for c in range(k):
            x[i, c] = x[i, c] / d
    for i in range(n - 1, -1, -1):  # U x = y
        length = min(i, kd)
        d = U[kd, i]
        for c in range(k):
            x[i, c] = x[i, c] / d
        for t in range(length):
            u, row = U[kd - length + t, i], i - length + t
            for c in range(k):
                x[row, c] = fma(-x[i, c], u, x[row, c])
    return 0
