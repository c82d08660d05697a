"""Packing the used rows of per-frame problems to the front, so that a batch has one small width.

Both steps are gathers (no arithmetic but the optional 0/1 weights, which multiply as NumPy's
``values * mask`` does), compiled with numba: NumPy's fancy indexing made two or three full copies
of the (frames, rows, columns) arrays for every packing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _order(used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, K = used.shape
    width = 0
    for b in range(n):
        count = 0
        for k in range(K):
            count += used[b, k]
        width = max(width, count)
    order = np.empty((n, width), dtype=np.int64)
    kept = np.zeros((n, width), dtype=np.bool_)
    for b in range(n):
        j = 0
        for k in range(K):  # the used entries first, then the others, each in their order
            if used[b, k] and j < width:
                order[b, j] = k
                kept[b, j] = True
                j += 1
        for k in range(K):
            if not used[b, k] and j < width:
                order[b, j] = k
                j += 1
    return order, kept


@njit(cache=True, nogil=True)
def _gather(values: np.ndarray, rows: np.ndarray, order: np.ndarray, out: np.ndarray) -> None:
    for b in range(order.shape[0]):
        for j in range(order.shape[1]):
            out[b, j] = values[rows[b], order[b, j]]


@njit(cache=True, nogil=True)
def _gather_weighted(values: np.ndarray, rows: np.ndarray, order: np.ndarray, weights: np.ndarray,
                     out: np.ndarray) -> None:
    for b in range(order.shape[0]):
        for j in range(order.shape[1]):
            w = 1.0 if weights[b, j] else 0.0
            src = values[rows[b], order[b, j]]
            for d in range(src.size):
                out[b, j, d] = src[d] * w


def packed_order(used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For an (n, K) mask, the indices that bring each row's True entries first, cut to the widest row.

    Returns:
        ``(order (n, W), kept (n, W))`` with ``W`` the largest count of True in a row and ``kept``
        telling which packed entries are real (the rest is padding).
    """
    return _order(np.ascontiguousarray(used, dtype=np.bool_))


def take(values: np.ndarray, order: np.ndarray, *, rows: np.ndarray | None = None,
         weights: np.ndarray | None = None) -> np.ndarray:
    """``values[rows[b], order[b, j], ...]`` (times ``weights[b, j]``) for every batch entry ``b``.

    Args:
        values: (N, K, ...) per-entry rows.
        order: (n, W) row indices per batch entry (from :func:`packed_order`).
        rows: (n,) which entry of ``values`` each batch entry reads (default ``arange(n)``, N = n).
        weights: (n, W) bool: multiply each taken row by 1.0 or 0.0 (floating ``values`` only).

    Returns:
        (n, W, ...).
    """
    n, width = order.shape
    tail = values.shape[2:]
    flat = np.ascontiguousarray(values).reshape(values.shape[0], values.shape[1], math.prod(tail))
    rows = np.arange(n) if rows is None else np.asarray(rows, dtype=np.int64)
    out = np.empty((n, width, flat.shape[2]), dtype=values.dtype)
    if weights is None:
        _gather(flat, rows, order, out)
    else:
        _gather_weighted(flat, rows, order, np.ascontiguousarray(weights, dtype=np.bool_), out)
    return out.reshape((n, width) + tail)
