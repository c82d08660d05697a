"""Batched solves with small symmetric positive definite matrices (numba), for the per-frame steps of a pass.

A pass solves, on every frame, systems of a few to a few dozen rows whose
matrix is symmetric positive definite: the contact rows' ``J W^-1 J^T + eps I``
(:mod:`.projection`), the hybrid correction's ``C M^-1 C^T + eps I``
(:mod:`.correction`) and the contacts' ``B B^T + lambda^2 I`` (:mod:`.root_step`).
NumPy's batched ``inv`` / ``solve`` call LAPACK's LU once per frame with its
checks and copies; here every frame is one written-out Cholesky
factorization ``A = L L^T`` (:mod:`modan_usd.solvers.dense_kernels`) and two
triangular solves, in one call for the batch. A matrix that is not positive
definite to the factorization (none is expected: each carries its own
regularization) is reported by a flag, and the caller solves that frame with
LAPACK's LU instead (:func:`spd_solve`, :func:`spd_inverse`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.dense_kernels import cho_solve, cholesky


@njit(cache=True, nogil=True)
def _solve_batch(A: np.ndarray, B: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``X[f] = A[f]^-1 B[f]`` for (n, k, k) SPD ``A``, (n, k, r) ``B``; (n,) False where ``A`` is not SPD."""
    n, k, r = B.shape
    ok = np.ones(n, dtype=np.bool_)
    L = np.empty((k, k))
    col = np.empty(k)
    for f in range(n):
        if not cholesky(A[f], k, L):
            ok[f] = False
            continue
        for j in range(r):
            for i in range(k):
                col[i] = B[f, i, j]
            cho_solve(L, k, col, col)
            for i in range(k):
                X[f, i, j] = col[i]
    return ok


@njit(cache=True, nogil=True)
def _factor_batch(A: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of (n, k, k) ``A`` into ``L``; (n,) False where ``A`` is not SPD."""
    n, k = A.shape[0], A.shape[1]
    ok = np.ones(n, dtype=np.bool_)
    for f in range(n):
        ok[f] = cholesky(A[f], k, L[f])
    return ok


@njit(cache=True, nogil=True)
def _factor_solve(L: np.ndarray, ok: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """``x[f] = (L[f] L[f]^T)^-1 b[f]`` for the frames with a factor."""
    for f in range(L.shape[0]):
        if ok[f]:
            cho_solve(L[f], L.shape[1], b[f], x[f])


@njit(cache=True, nogil=True)
def regularize_diagonal(A: np.ndarray, divisor: float) -> None:
    """``A_f += (1e-10 tr(A_f) / divisor + 1e-12) I`` in place on (n, k, k) ``A``: each system's own regularization.

    The trace summed in order, as ``np.einsum("fii->f", A)`` does (tested bit for bit).
    """
    for f in range(A.shape[0]):
        trace = 0.0
        for i in range(A.shape[1]):
            trace += A[f, i, i]
        shift = 1e-10 * (trace / divisor) + 1e-12
        for i in range(A.shape[1]):
            A[f, i, i] += shift


class SPDFactors:
    """Cholesky factors of a batch of SPD matrices, for repeated solves (LU inverses where one is not SPD)."""

    def __init__(self, A: np.ndarray) -> None:
        """Factor (n, k, k) ``A`` (lower triangles read)."""
        A = np.ascontiguousarray(A, dtype=float)
        self.L = np.empty_like(A)
        self.ok = _factor_batch(A, self.L)
        self.bad = np.flatnonzero(~self.ok)
        self.inverse_bad = np.linalg.inv(A[self.bad]) if self.bad.size else None

    def solve(self, b: np.ndarray) -> np.ndarray:
        """(n, k) ``A^-1 b`` for (n, k) ``b``."""
        b = np.ascontiguousarray(b, dtype=float)
        x = np.empty_like(b)
        _factor_solve(self.L, self.ok, b, x)
        if self.bad.size:
            x[self.bad] = (self.inverse_bad @ b[self.bad][..., None])[..., 0]
        return x


def spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^-1 B`` for a batch of symmetric positive definite matrices.

    Args:
        A: (n, k, k) symmetric positive definite (only the lower triangle is read).
        B: (n, k) or (n, k, r) right-hand sides.

    Returns:
        Shaped like ``B``.
    """
    A = np.ascontiguousarray(A, dtype=float)
    vector = B.ndim == 2
    B3 = np.ascontiguousarray(B[..., None] if vector else B, dtype=float)
    X = np.empty_like(B3)
    ok = _solve_batch(A, B3, X)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        X[bad] = np.linalg.solve(A[bad], B3[bad])
    return X[..., 0] if vector else X


def spd_inverse(A: np.ndarray) -> np.ndarray:
    """(n, k, k) inverses of a batch of symmetric positive definite matrices (lower triangles read)."""
    n, k = A.shape[0], A.shape[1]
    return spd_solve(A, np.broadcast_to(np.eye(k), (n, k, k)))
