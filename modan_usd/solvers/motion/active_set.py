"""The active-set steps of one distribution problem (numba), :func:`.nnls_kernel.solve_one` with its sums interleaved.

Each of the step's sums (the entries of ``B_S B_S^T``, the coefficients ``B_S^T y``, the residual
``B c - b`` and the multipliers ``B^T (B c - b) + lambda^2 c``) is the same sequence of products and
additions as in :mod:`.nnls_kernel`, in the same order; only independent sums are advanced side by side
(one pass over the columns updates all of them) instead of one after the other, so that the processor
overlaps their additions instead of waiting on each. The results are bit for bit the same (tested).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.dense_kernels import cho_solve, cholesky


@njit(cache=True, nogil=True)
def _free_solve(B: np.ndarray, b: np.ndarray, free: np.ndarray, lam2: float, A: np.ndarray, y: np.ndarray,
                c: np.ndarray) -> None:
    """``c = B_S^T (B_S B_S^T + lambda^2 I)^-1 b`` for one problem, into ``c`` (workspaces ``A``, ``y``)."""
    r, m = B.shape
    for p in range(r):
        for q in range(p + 1):
            A[p, q] = 0.0
    for j in range(m):
        if free[j]:
            for p in range(r):
                bp = B[p, j]
                for q in range(p + 1):
                    A[p, q] += bp * B[q, j]
    for p in range(r):
        A[p, p] += lam2
    # Cholesky A = L L^T in place, then A y = b (NaN where A is not positive definite, as sqrt would give)
    if not cholesky(A, r, A):
        c[:] = np.nan
        return
    cho_solve(A, r, b, y)
    for j in range(m):
        c[j] = 0.0
    for p in range(r):
        yp = y[p]
        for j in range(m):
            c[j] = c[j] + yp * B[p, j] if free[j] else c[j]


@njit(cache=True, nogil=True)
def solve_one(B: np.ndarray, b: np.ndarray, lam2: float, allowed: np.ndarray, free: np.ndarray, max_steps: int,
              c: np.ndarray, A: np.ndarray, y: np.ndarray, resid: np.ndarray, mu: np.ndarray) -> bool:
    """The active-set steps of one problem (``B`` r x m): ``c`` and ``free`` updated in place; True once settled.

    ``A`` (r x r), ``y`` and ``resid`` (r,) and ``mu`` (m,) are workspaces.
    """
    r, m = B.shape
    for _ in range(max_steps):
        _free_solve(B, b, free, lam2, A, y, c)
        for p in range(r):
            resid[p] = -b[p]
        for j in range(m):
            cj = c[j]
            for p in range(r):
                resid[p] += B[p, j] * cj
        for j in range(m):
            mu[j] = lam2 * c[j]
        for p in range(r):
            rp = resid[p]
            for j in range(m):
                mu[j] += rp * B[p, j]
        same = True
        for j in range(m):
            new = allowed[j] and c[j] - mu[j] > 0.0
            same = same and new == free[j]
            free[j] = new
        if same:
            return True
    return False
