r"""The paper's algorithm: singularity-robust inverse with strict priorities (hand-written).

For one level with (importance-scaled, joint-weighted) Jacobian ``A`` (m x nv)
and error ``e`` the step in weighted joint coordinates ``y = W^(1/2) dq`` is
the damped least-squares solution (Nakamura & Hanafusa 1986):

.. math::

    y = A^T (A A^T + \lambda^2 I)^{-1} e
      = \arg\min_y \|A y - e\|^2 + \lambda^2 \|y\|^2 .

Damping (Maciejewski & Klein 1988; Chiaverini 1997): with ``sigma_min`` the
smallest singular value of ``A`` (``eps = singular_threshold_m``,
``lambda_max = max_damping_m``),

.. math::

    \lambda^2 = \lambda_{max}^2 (1 - (\sigma_{min}/\epsilon)^2) \text{ if } \sigma_{min} < \epsilon,
    \text{ else } 0,

plus a trust term ``mu`` that the outer loop raises after a rejected step
(Levenberg-Marquardt). Away from singularities the step is the exact
Gauss-Newton step (fast convergence, no bias); at a singularity the gain
``sigma / (sigma^2 + lambda^2)`` stays below ``1 / (2 lambda)``. ``sigma_min``
is estimated by one step of inverse iteration on the Cholesky factor of
``A A^T``, warm-started from the previous iteration's vector (an upper bound
that tightens every iteration), instead of an SVD, which is 20x slower on
these small matrices.

Priorities (Siciliano & Slotine 1991; Baerlocher & Boulic 2004): level ``k``
solves its rows projected on the null space of all higher levels,
``A_k (I - V^T V)``, where the rows of ``V`` are an orthonormal basis of
the row space of the higher levels (built from each level's Cholesky factor,
``B = L^{-1} A``, so that ``B B^T = I``). A lower level therefore never moves
a higher one at first order. Joint-limit clamps enter as extra rows at the top
of the level that caused them (see :mod:`modan_usd.solvers.ik.solver`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import lapack

# Regularisation of the Gram matrices, m^2: keeps Cholesky and the row-space basis defined on rank-deficient rows.
GRAM_REGULARIZATION = 1e-12


@functools.lru_cache(maxsize=64)
def start_vector(m: int) -> np.ndarray:
    """The (read-only, cached) unit vector ``1 / sqrt(m)`` that starts the ``sigma_min`` inverse iteration."""
    x = np.full(m, 1.0 / math.sqrt(m))
    x.setflags(write=False)
    return x


def singularity_damping(sigma_min: float, threshold: float, max_damping: float) -> float:
    """``lambda^2`` of the damping rule above, m^2.

    Args:
        sigma_min: Smallest singular value of the level's Jacobian, m.
        threshold: ``eps``, m.
        max_damping: ``lambda_max``, m.
    """
    if sigma_min >= threshold:
        return 0.0
    ratio = sigma_min / threshold
    return max_damping * max_damping * (1.0 - ratio * ratio)


def project_out(A: np.ndarray, V: np.ndarray | None) -> np.ndarray:
    """``A (I - V^T V)``: the rows of ``A`` restricted to the null space of the orthonormal rows ``V``."""
    if V is None:
        return A
    return A - A.dot(V.T).dot(V)


class DlsSolver:
    """Damped least squares of one level, with a warm-started estimate of ``sigma_min``.

    Attributes:
        threshold: ``eps`` of the damping rule, m.
        max_damping: ``lambda_max``, m.
        last_lambda2: ``lambda^2`` of the last solve (singularity plus trust), m^2.
        last_sigma_min: Estimated smallest singular value of the last solve, m.
        last_chol: Lower Cholesky factor of ``A A^T`` (+ regularisation) of the last solve.
        last_chol_damped: ... of ``A A^T + lambda^2 I`` (the one the step used).
    """

    def __init__(self, threshold: float, max_damping: float) -> None:
        self.threshold = float(threshold)
        self.max_damping = float(max_damping)
        self._warm: np.ndarray | None = None
        self.last_lambda2 = 0.0
        self.last_sigma_min = math.inf
        self.last_chol: np.ndarray | None = None
        self.last_chol_damped: np.ndarray | None = None

    def forget(self) -> None:
        """Drop the warm-started singular vector."""
        self._warm = None

    def estimate_sigma_min(self, chol: np.ndarray) -> float:
        """Smallest singular value of ``A`` from the Cholesky factor of ``A A^T``: one inverse-iteration step.

        With ``x`` of unit norm, ``1 / |G^-1 x| >= lambda_min(G)``; iterating from
        the last call's vector makes the bound tight within a few iterations.
        """
        m = chol.shape[0]
        x = self._warm
        if x is None or x.shape[0] != m:
            x = start_vector(m)
        x = lapack.dpotrs(chol, x, 1)[0]
        norm = math.sqrt(x.dot(x))
        if not norm > 0.0 or not math.isfinite(norm):
            self._warm = None
            return 0.0
        self._warm = x / norm
        return math.sqrt(1.0 / norm)

    def resolve(self, A: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The last solve's damped step for another right-hand side (same ``A``, same factorization)."""
        return A.T.dot(lapack.dpotrs(self.last_chol_damped, e, 1)[0])

    def solve(self, A: np.ndarray, e: np.ndarray, mu: float = 0.0, want_basis: bool = False,
              estimate: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Damped least-squares step of one level.

        Args:
            A: (m, nv) projected, scaled Jacobian (m >= 1).
            e: (m,) scaled error.
            mu: Extra (trust) damping, m^2.
            want_basis: Also return an orthonormal basis of the row space of ``A``.
            estimate: Estimate ``sigma_min`` and damp (``False``: rows known to be
                well conditioned, e.g. joint-limit rows of distinct joints).

        Returns:
            ``(y, basis)``: (nv,) step in weighted joint coordinates, and (m, nv)
            rows ``L^{-1} A`` (or ``None``).
        """
        m = A.shape[0]
        G = A.dot(A.T)
        if want_basis:
            G.ravel()[:: m + 1] += GRAM_REGULARIZATION
        chol, info = lapack.dpotrf(G, 1, 1)
        if info != 0:  # rank-deficient rows
            G.ravel()[:: m + 1] += GRAM_REGULARIZATION * (1.0 + float(np.abs(G).max()))
            chol, info = lapack.dpotrf(G, 1, 1)
        self.last_chol = chol
        sigma_min = self.estimate_sigma_min(chol) if estimate else math.inf
        lam2 = singularity_damping(sigma_min, self.threshold, self.max_damping)
        if lam2 > 0.0:
            lam2 = min(lam2, float(e.dot(e)))
        lam2 += mu
        self.last_sigma_min = sigma_min
        self.last_lambda2 = lam2
        if lam2 > 0.0:
            G.ravel()[:: m + 1] += lam2
            chol2 = lapack.dpotrf(G, 1, 1)[0]
        else:
            chol2 = chol
        self.last_chol_damped = chol2
        y = A.T.dot(lapack.dpotrs(chol2, e, 1)[0])
        if not want_basis:
            return y, None
        # L^-1 A through the explicit (small) inverse: a triangular solve with many right-hand sides
        # makes OpenBLAS start its threads, 100x slower at these sizes (the factor's upper part is clean)
        return y, lapack.dtrtri(chol, 1)[0].dot(A)
