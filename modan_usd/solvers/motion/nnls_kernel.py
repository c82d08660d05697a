r"""Compiled kernel of the batched NNLS active-set steps (numba), see :mod:`.nnls` for the method.

Per problem ``k`` (rows ``r``, a few; columns ``m``, a few dozen) and free
set ``S``, one step is

    A = B_S B_S^T + lambda^2 I_r,   A y = b,   c = B_S^T y,
    mu = B^T (B c - b) + lambda^2 c,   S' = {i allowed : c_i - mu_i > 0},

repeated until ``S' = S`` or ``max_steps``. In NumPy each step is a dozen
calls on the whole batch (their fixed cost was most of the distribution's
time at 30 frames); here it is one call for every problem and step. ``A`` is
symmetric positive definite (``lambda > 0``), so ``A y = b`` is solved by
the written-out Cholesky of :mod:`modan_usd.solvers.dense_kernels`; one problem's steps are
:func:`.active_set.solve_one`. The NumPy steps stay as the reference
(:func:`.nnls.active_set_reference`); a test compares both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.active_set import solve_one


@njit(cache=True, nogil=True)
def active_set_steps(B: np.ndarray, b: np.ndarray, lam2: float, allowed: np.ndarray, free: np.ndarray,
                     max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Primal-dual active-set steps on every problem of a batch.

    Args:
        B: (n, r, m) row matrices.
        b: (n, r) right-hand sides.
        lam2: ``lambda^2`` (> 0).
        allowed: (n, m) False where a variable is forced to zero.
        free: (n, m) starting free sets (within ``allowed``), updated in place to the last step's.
        max_steps: Steps per problem at most.

    Returns:
        ``(c (n, m), settled (n,))``: the last step's minimizers (not clipped) and which problems
        reached a repeated set (problems with no allowed variable count as settled, ``c = 0``).
    """
    n, r, m = B.shape
    c = np.zeros((n, m))
    settled = np.ones(n, dtype=np.bool_)
    A = np.empty((r, r))
    y = np.empty(r)
    resid = np.empty(r)
    mu = np.empty(m)
    for k in range(n):
        any_allowed = False
        for j in range(m):
            any_allowed = any_allowed or allowed[k, j]
        if not any_allowed:
            continue
        settled[k] = solve_one(B[k], b[k], lam2, allowed[k], free[k], max_steps, c[k], A, y, resid, mu)
    return c, settled
