"""Many small regularized non-negative least-squares problems at once.

Each problem is

    min_c  1/2 ||B c - b||^2 + 1/2 lambda^2 ||c||^2   subject to   c >= 0,

with few rows (``B`` is r x m, r = 6 or a few more) and more columns, some
forced to zero. On a set ``S`` of free columns the minimizer is, by the
push-through identity, ``c_S = B_S^T (B_S B_S^T + lambda^2 I_r)^-1 b``: one
r x r solve however many columns there are.

The batch is solved by the primal-dual active-set method (Hintermueller, Ito
and Kunisch 2002): with the multipliers ``mu = B^T (B c - b) + lambda^2 c``
the next free set is ``{i : c_i - mu_i > 0}``; the iteration stops at the
exact KKT point, when the sets repeat. Warm starts from the previous pass's
sets usually finish in one or two steps. A problem that has not settled
after ``max_steps`` (the method can cycle) is finished by Lawson-Hanson
(:func:`scipy.optimize.nnls`) on the stacked system ``[B; lambda I]``.

The steps run in a compiled kernel (:mod:`.nnls_kernel`, one call per
batch); :func:`active_set_reference` is the same in batched NumPy.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls as scipy_nnls

from modan_usd.solvers.motion.nnls_kernel import active_set_steps


def _free_solution(B: np.ndarray, b: np.ndarray, free: np.ndarray, lam2: float) -> np.ndarray:
    Bm = B * free[:, None, :]
    A = Bm @ Bm.transpose(0, 2, 1)
    A[:, np.arange(A.shape[1]), np.arange(A.shape[1])] += lam2
    y = np.linalg.solve(A, b[..., None])[..., 0]
    return (y[:, None, :] @ Bm)[:, 0]


def active_set_reference(B: np.ndarray, b: np.ndarray, lam2: float, allowed: np.ndarray, free: np.ndarray,
                         max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The active-set steps in batched NumPy: the reference of :func:`.nnls_kernel.active_set_steps`.

    Same arguments and results (``free`` updated in place).
    """
    n, m = allowed.shape
    c = np.zeros((n, m))
    settled = ~allowed.any(axis=1)
    todo = np.flatnonzero(~settled)
    for _ in range(max_steps):
        if todo.size == 0:
            break
        Bt, bt, ft = B[todo], b[todo], free[todo]
        ct = _free_solution(Bt, bt, ft, lam2)
        resid = (Bt @ ct[..., None])[..., 0] - bt
        mu = (resid[:, None, :] @ Bt)[:, 0] + lam2 * ct
        new = allowed[todo] & (ct - mu > 0.0)
        same = np.all(new == ft, axis=1)
        c[todo] = ct
        free[todo] = new
        settled[todo[same]] = True
        todo = todo[~same]
    return c, settled


def nnls_rows(B: np.ndarray, b: np.ndarray, lam: float, allowed: np.ndarray, free0: np.ndarray | None = None, *,
              max_steps: int = 10) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve a batch of regularized NNLS problems with few rows.

    Args:
        B: (n, r, m) row matrices.
        b: (n, r) right-hand sides.
        lam: ``lambda`` (> 0).
        allowed: (n, m) False where a variable is forced to zero.
        free0: (n, m) warm-start free sets (default: every allowed variable).
        max_steps: Active-set steps before falling back to Lawson-Hanson.

    Returns:
        ``(c (n, m), free (n, m), fallbacks)``: minimizers, their free sets (to
        warm-start the next call) and how many problems needed the fallback.
    """
    allowed = np.ascontiguousarray(allowed, dtype=bool)
    free = allowed.copy() if free0 is None else (np.asarray(free0, dtype=bool) & allowed)
    c, settled = active_set_steps(np.ascontiguousarray(B, dtype=float), np.ascontiguousarray(b, dtype=float),
                                  float(lam * lam), allowed, free, max_steps)
    todo = np.flatnonzero(~settled)
    for k in todo:
        cols = np.flatnonzero(allowed[k])
        stacked = np.vstack([B[k][:, cols], lam * np.eye(cols.size)])
        c[k] = 0.0
        c[k, cols] = scipy_nnls(stacked, np.concatenate([b[k], np.zeros(cols.size)]))[0]
        free[k] = c[k] > 0.0
    return np.maximum(c, 0.0), free, int(todo.size)
