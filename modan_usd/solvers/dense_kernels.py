"""Small dense Cholesky kernels (numba) shared by the compiled solver steps.

Used inside other compiled loops (the posing solver's DLS step, the contact
distribution's active-set steps) on matrices of a few to a few dozen rows,
where a LAPACK call from NumPy would cost more than the arithmetic. Written
out because the callers need the factorization's failure as a flag, not an
exception, and run it in place.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def cholesky(G: np.ndarray, m: int, L: np.ndarray) -> bool:
    """Lower factor ``L L^T = G[:m, :m]`` into ``L`` (may be ``G``); ``False`` if ``G`` is not positive definite."""
    for j in range(m):
        s = G[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, m):
            t = G[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@njit(cache=True, nogil=True)
def cho_solve(L: np.ndarray, m: int, b: np.ndarray, x: np.ndarray) -> None:
    """``x = (L L^T)^-1 b`` with the factor of :func:`cholesky` (``x`` may be ``b``)."""
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, m):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
