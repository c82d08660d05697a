"""Positions from accelerations over the frame grid, with held frames kept in place.

Given wanted acceleration changes ``da_i`` (one column per coordinate), the
position changes ``dx`` solve, column by column,

    min_dx  sum_i w_i || dx_{c-1} - 2 dx_c + dx_{c+1} - h^2 da_i ||^2 + mu ||dx||^2
    subject to dx_j = 0 on every held frame j,

with ``c = clamp(i, 1, F - 2)`` (the end frames share the stencil of their
neighbour, as their finite-difference accelerations do), row weights ``w_i``
and a tiny ``mu`` that picks the smallest correction where nothing else
fixes it (no held frame on one side).

With ``w = 0`` on the held frames and 1 elsewhere this is exactly the paper's
integration "segment by segment between held frames": on a segment between
two held frames, the double sum of ``da`` integrated forward from the first
one, minus the straight line that takes the drift at the second one back to
zero (the homogeneous solutions of the second difference are the straight
lines). A positive weight on a held frame also matches that frame's own
acceleration, in least squares, by moving its free neighbours, so that a
velocity jump at a held key is smoothed into the frames around it; a small
weight on a frame says its acceleration may change freely.

The normal equations are pentadiagonal, also after removing the held
frames; each solve is O(F d).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbsv

from modan_usd.errors import InputError


def solve_banded_spd(ab: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``scipy.linalg.solveh_banded(ab, b)`` (upper form, float64, finite) without its checks: one LAPACK ``pbsv``.

    Args:
        ab: (u + 1, n) upper banded matrix (left unchanged).
        b: (n,) or (n, k) right-hand side (left unchanged).

    Returns:
        The solution, shaped like ``b``.

    Raises:
        LinAlgError: The matrix is not positive definite.
    """
    if ab.shape[0] == 2 or b.size == 0:  # solveh_banded's other paths (a tridiagonal one, empty)
        from scipy.linalg import solveh_banded

        return solveh_banded(ab, b, check_finite=False)
    _, x, info = dpbsv(ab, b, lower=0, overwrite_ab=0, overwrite_b=0)
    if info > 0:
        raise LinAlgError(f"{info}th leading minor not positive definite")
    if info < 0:
        raise ValueError(f"illegal value in {-info}th argument of internal pbsv")
    return x


@njit(cache=True, nogil=True)
def stencil_rhs(h2_da: np.ndarray, w: np.ndarray, free: np.ndarray, out: np.ndarray) -> None:
    """The free rows of the normal equations' right-hand side ``D2^T (w h^2 da)`` (F >= 4), in NumPy's order.

    With ``y = w h^2 da`` and ``r_c`` the stencil rows (``r_1 = (y_0 + 0) + y_1``, ``r_{F-2} = (y_{F-2} + 0)
    + y_{F-1}``, ``r_c = y_c + 0`` else), row ``i`` is ``((0 + r_{i+1}) - 2 r_i) + r_{i-1}`` (the terms
    that exist), as :meth:`HeldIntegrator.solve`'s slice updates sum them.

    Args:
        h2_da: (F, d) wanted changes times ``h^2``.
        w: (F,) row weights.
        free: (n,) the free frames, ascending.
        out: (n, d) written.
    """
    F, d = h2_da.shape
    wr = np.empty((F, d))
    for c in range(1, F - 1):
        for j in range(d):
            wr[c, j] = w[c] * h2_da[c, j] + 0.0
    for j in range(d):
        wr[1, j] = (w[0] * h2_da[0, j] + 0.0) + w[1] * h2_da[1, j]
        wr[F - 2, j] = (w[F - 2] * h2_da[F - 2, j] + 0.0) + w[F - 1] * h2_da[F - 1, j]
    for t in range(free.size):
        i = free[t]
        for j in range(d):
            r = 0.0
            if i <= F - 3:
                r = r + wr[i + 1, j]
            if 1 <= i <= F - 2:
                r = r - 2.0 * wr[i, j]
            if i >= 2:
                r = r + wr[i - 1, j]
            out[t, j] = r


class HeldIntegrator:
    """Least-squares double integration for one frame count and one set of held frames."""

    def __init__(self, held: np.ndarray, *, smallest: float = 1e-6) -> None:
        """Prepare the index maps.

        Args:
            held: (F,) True on frames whose positions stay fixed.
            smallest: ``mu``, the weight of the smallest-correction term.
        """
        held = np.asarray(held, dtype=bool)
        if held.size < 3:
            raise InputError(f"integration needs at least 3 frames; got {held.size}")
        self.n_frames = held.size
        self.held = held
        self.free = np.flatnonzero(~held)
        self.smallest = smallest
        self.center = np.clip(np.arange(held.size), 1, held.size - 2)
        self._last_band: tuple[bytes, np.ndarray] | None = None  # (weights, band): a run solves with one weighting

    def _band(self, w: np.ndarray) -> np.ndarray:
        """Upper banded form (3, n_free) of the reduced normal matrix for row weights ``w``."""
        F = self.n_frames
        wc = np.bincount(self.center, weights=w, minlength=F)
        c = np.arange(1, F - 1)
        d0 = np.zeros(F)
        d1 = np.zeros(F - 1)
        d2 = np.zeros(F - 2)
        d0[c - 1] += wc[c]
        d0[c] += 4.0 * wc[c]
        d0[c + 1] += wc[c]
        d1[c - 1] -= 2.0 * wc[c]
        d1[c] -= 2.0 * wc[c]
        d2[c - 1] += wc[c]
        idx = self.free
        n = idx.size
        band = np.zeros((3, n))
        band[2] = d0[idx] + self.smallest
        if n > 1:
            a, gap = idx[:-1], np.diff(idx)
            band[1, 1:] = np.where(gap == 1, d1[np.minimum(a, F - 2)],
                                   np.where(gap == 2, d2[np.minimum(a, F - 3)], 0.0))
        if n > 2:
            a, gap = idx[:-2], idx[2:] - idx[:-2]
            band[0, 2:] = np.where(gap == 2, d2[np.minimum(a, F - 3)], 0.0)
        return band

    def solve(self, h2_da: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Position changes for wanted acceleration changes.

        Args:
            h2_da: (F, d) wanted changes times ``h^2`` (position units).
            weights: (F,) row weights ``w_i`` (>= 0).

        Returns:
            (F, d) position changes, exactly zero on held frames.
        """
        F = self.n_frames
        dx = np.zeros_like(h2_da)
        if self.free.size == 0:
            return dx
        w = np.asarray(weights, dtype=float)
        key = w.tobytes()
        if self._last_band is None or self._last_band[0] != key:
            self._last_band = (key, self._band(w))
        if F >= 4 and h2_da.dtype == np.float64:  # the right-hand side below in one compiled pass
            rhs = np.empty((self.free.size, h2_da.shape[1]))
            stencil_rhs(np.ascontiguousarray(h2_da), np.ascontiguousarray(w), self.free, rhs)
            dx[self.free] = solve_banded_spd(self._last_band[1], rhs)
            return dx
        y = w[:, None] * h2_da
        if F >= 4:
            # np.add.at(wr, center, y) in its order: the end rows land on frames 1 and F - 2 after their own
            wr = np.zeros((F, h2_da.shape[1]))
            wr[1:-1] = y[1:-1] + 0.0
            wr[1] = (y[0] + 0.0) + y[1]
            wr[-2] = (y[-2] + 0.0) + y[-1]
        else:
            wr = np.zeros((F, h2_da.shape[1]))
            np.add.at(wr, self.center, y)
        rhs = np.zeros_like(wr)
        rhs[:-2] += wr[1:-1]
        rhs[1:-1] -= 2.0 * wr[1:-1]
        rhs[2:] += wr[1:-1]
        dx[self.free] = solve_banded_spd(self._last_band[1], rhs[self.free])
        return dx
