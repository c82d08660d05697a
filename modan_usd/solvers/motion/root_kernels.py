"""Compiled gathers of the root correction (numba): the rows of the saturated joints, without copies.

The root step's torque-limit rows (:func:`.root_correction.root_correction`) read a few
entries of large per-frame arrays (``M``, the contact Jacobians, the torque excess) on the frames
with a saturated joint; NumPy's ``a[frames]`` then ``take_along_axis`` copied every such frame
whole first. The kernels read the entries in place: pure copies (and the same two products of
``x * keep * scale``), so the results equal NumPy's bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def point_rows(Jc: np.ndarray, frames: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    """``out = np.take_along_axis(Jc[frames], rows[:, None, None, :], axis=3)``.

    Args:
        Jc: (F, P, 3, nv) point Jacobians.
        frames: (n,) frames.
        rows: (n, W) velocity indices of each frame's wanted columns.
        out: (n, P, 3, W) written.
    """
    for b in range(frames.size):
        f = frames[b]
        for p in range(Jc.shape[1]):
            for d in range(3):
                for j in range(rows.shape[1]):
                    out[b, p, d, j] = Jc[f, p, d, rows[b, j]]


@njit(cache=True, nogil=True)
def root_blocks(M: np.ndarray, frames: np.ndarray, rows: np.ndarray, root_v: int, M_jr: np.ndarray,
                M_rr: np.ndarray) -> None:
    """Rows ``rows`` of the root columns of ``M`` and its root block, on some frames.

    ``M_jr = np.take_along_axis(M[frames][:, :, r], rows[..., None], axis=1)`` and
    ``M_rr = M[frames][:, r, r]``, ``r`` the root's six coordinates.

    Args:
        M: (F, nv, nv) joint-space inertia.
        frames: (n,) frames.
        rows: (n, W) velocity indices.
        root_v: First velocity index of the root.
        M_jr: (n, W, 6) written.
        M_rr: (n, 6, 6) written.
    """
    for b in range(frames.size):
        f = frames[b]
        for j in range(rows.shape[1]):
            for k in range(6):
                M_jr[b, j, k] = M[f, rows[b, j], root_v + k]
        for i in range(6):
            for k in range(6):
                M_rr[b, i, k] = M[f, root_v + i, root_v + k]


@njit(cache=True, nogil=True)
def excess_rows(excess: np.ndarray, frames: np.ndarray, rows: np.ndarray, keep: np.ndarray, scale: float,
                out: np.ndarray) -> None:
    """``out = np.take_along_axis(excess[frames], rows, axis=1) * keep * scale`` (``keep`` bool).

    Args:
        excess: (F, nv) torques above the limits, N m.
        frames: (n,) frames.
        rows: (n, W) velocity indices.
        keep: (n, W) True on the real (not padding) rows.
        scale: Factor, 1/m.
        out: (n, W) written.
    """
    for b in range(frames.size):
        for j in range(rows.shape[1]):
            out[b, j] = (excess[frames[b], rows[b, j]] * (1.0 if keep[b, j] else 0.0)) * scale


@njit(cache=True, nogil=True)
def shift_matrices(rho: np.ndarray, out: np.ndarray) -> None:
    """(F, 6, 6) ``[[I, [rho]x], [0, I]]`` of (F, 3) ``rho`` (see :func:`.root_correction.com_shift`)."""
    for f in range(rho.shape[0]):
        out[f, :, :] = 0.0
        for i in range(6):
            out[f, i, i] = 1.0
        out[f, 0, 4], out[f, 0, 5] = -rho[f, 2], rho[f, 1]
        out[f, 1, 3], out[f, 1, 5] = rho[f, 2], -rho[f, 0]
        out[f, 2, 3], out[f, 2, 4] = -rho[f, 1], rho[f, 0]
