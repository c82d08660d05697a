"""Picking without GL: which link is under a pixel of the id buffer, and the per-vertex ids drawn into it.

The viewport draws every skinned vertex with the id of its dominant joint
into an integer colour attachment (0 is the background, written by a
full-screen pass because ``fbo.clear`` leaves integer attachments
undefined). An id packs the skeleton and joint index: ``1 + skeleton *
JOINTS_PER_SKELETON + joint``.
"""

from __future__ import annotations

import numpy as np

JOINTS_PER_SKELETON = 4096
"""Ids reserved per skeleton (no UsdSkel character here has more joints)."""


def encode(skeleton: int, joint: int) -> int:
    """The id of a joint of a skeleton (>= 1)."""
    return 1 + int(skeleton) * JOINTS_PER_SKELETON + int(joint)


def decode(link_id: int) -> tuple[int, int] | None:
    """``(skeleton, joint)`` of an id, or None for the background (0)."""
    if link_id <= 0:
        return None
    return divmod(int(link_id) - 1, JOINTS_PER_SKELETON)


def dominant_joints(joints: np.ndarray, weights: np.ndarray, identity: int) -> np.ndarray:
    """Per vertex, the palette index with the largest skinning weight (``identity`` means none).

    Args:
        joints: (V, k) palette indices.
        weights: (V, k) weights.
        identity: The palette index that stands for "no joint".

    Returns:
        (V,) int32 joint index, -1 for vertices bound to no joint.
    """
    w = np.where(np.asarray(joints) == identity, -np.inf, np.asarray(weights, dtype=float))
    best = np.argmax(w, axis=1)
    out = np.take_along_axis(np.asarray(joints), best[:, None], axis=1)[:, 0].astype(np.int32)
    return np.where(np.isfinite(np.take_along_axis(w, best[:, None], axis=1)[:, 0]), out, -1).astype(np.int32)


def vertex_ids(skeleton: int, joints: np.ndarray, weights: np.ndarray, identity: int) -> np.ndarray:
    """(V,) uint32 ids to draw for a batch's vertices (0 for unbound vertices and static props)."""
    if skeleton < 0:
        return np.zeros(len(joints), dtype=np.uint32)
    dom = dominant_joints(joints, weights, identity)
    return np.where(dom >= 0, 1 + skeleton * JOINTS_PER_SKELETON + dom, 0).astype(np.uint32)


def pick(ids: np.ndarray, x: float, y: float, *, radius: int = 0) -> int:
    """The id under pixel ``(x, y)`` of an id image (top row first), or the nearest within ``radius``.

    Args:
        ids: (H, W) integer id image, row 0 at the top.
        x: Pixel column (may be fractional; the pixel containing it is used).
        y: Pixel row from the top.
        radius: Also accept the nearest non-background pixel at most this many pixels away.

    Returns:
        The id, 0 for the background or outside the image.
    """
    ids = np.asarray(ids)
    h, w = ids.shape[:2]
    col, row = int(np.floor(x)), int(np.floor(y))
    if not (0 <= col < w and 0 <= row < h):
        return 0
    if ids[row, col] or radius <= 0:
        return int(ids[row, col])
    r0, r1 = max(0, row - radius), min(h, row + radius + 1)
    c0, c1 = max(0, col - radius), min(w, col + radius + 1)
    window = ids[r0:r1, c0:c1]
    rr, cc = np.nonzero(window)
    if rr.size == 0:
        return 0
    d2 = (rr + r0 - row) ** 2 + (cc + c0 - col) ** 2
    k = int(np.argmin(d2))
    return int(window[rr[k], cc[k]]) if d2[k] <= radius * radius else 0
