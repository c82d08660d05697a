"""Packing the used rows of per-frame problems to the front, so that a batch has one small width."""

from __future__ import annotations

import numpy as np


def packed_order(used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For an (n, K) mask, the indices that bring each row's True entries first, cut to the widest row.

    Returns:
        ``(order (n, W), kept (n, W))`` with ``W`` the largest count of True in a row and ``kept``
        telling which packed entries are real (the rest is padding).
    """
    width = int(used.sum(axis=1).max(initial=0))
    order = np.argsort(~used, axis=1, kind="stable")[:, :width]
    return order, take(used, order)


def take(values: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``values[b, order[b, j], ...]`` for every batch entry ``b``: (n, K, ...) to (n, W, ...)."""
    return values[np.arange(order.shape[0])[:, None], order]
