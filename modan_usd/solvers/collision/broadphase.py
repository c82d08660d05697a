"""Broad phase: which (frame, pair) candidates can be under the threshold, decided for all frames at once.

Each shape carries an oriented bounding box in its body frame; per frame it
becomes a world axis-aligned box (centre ``R c + p``, half extents
``|R A| h``). A pair is a candidate when its two boxes, grown by the
threshold, overlap. This runs in numpy over every frame and pair in one go.

Why not coal's ``DynamicAABBTreeCollisionManager``: driving it from Python
costs one ``setTransform`` per object per frame (measured 93 us per frame for
21 links, 71 us of it in ``setTransform``), its ``CollisionCallBackCollect``
pairs cannot be read back from Python, and its callbacks cannot be written in
Python; the numpy test over all frames costs about 1 us per frame. Inside a
triangle mesh, coal's own BVH traversal does the hierarchical culling.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from modan_usd.solvers.collision.shapes import CollisionShape


def box_arrays(shapes: Sequence[CollisionShape | None]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stack the bounding boxes of shapes (zeros where a shape is missing).

    Returns:
        ``(centers (n, 3), axes (n, 3, 3), half (n, 3), present (n,) bool)`` in body frames.
    """
    n = len(shapes)
    centers, axes, half = np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3))
    present = np.zeros(n, dtype=bool)
    for i, shape in enumerate(shapes):
        if shape is not None:
            centers[i], axes[i], half[i], present[i] = shape.obb_center, shape.obb_axes, shape.obb_half, True
    return centers, axes, half, present


def world_boxes(centers: np.ndarray, axes: np.ndarray, half: np.ndarray, R: np.ndarray,
                p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World axis-aligned boxes of oriented body boxes, for all frames.

    Args:
        centers: (n, 3) box centres in body frames.
        axes: (n, 3, 3) box axes (columns) in body frames.
        half: (n, 3) half extents.
        R: (F, n, 3, 3) body rotations in the world.
        p: (F, n, 3) body positions, m.

    Returns:
        ``(center (F, n, 3), half (F, n, 3), axes (F, n, 3, 3))``: the world
        axis-aligned boxes and the oriented boxes' world axes.
    """
    center = np.einsum("fnij,nj->fni", R, centers) + p
    world_axes = R @ axes
    extent = np.einsum("fnij,nj->fni", np.abs(world_axes), half)
    return center, extent, world_axes


def pair_candidates(center: np.ndarray, half: np.ndarray, pairs: np.ndarray, margin_m: float,
                    obb: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Frames and pairs whose grown boxes overlap.

    Args:
        center: (F, n, 3) world box centres.
        half: (F, n, 3) world axis-aligned half extents.
        pairs: (P, 2) body index pairs.
        margin_m: Distance threshold added to the sum of half extents, m.
        obb: Optional ``(centres (F, n, 3), axes (F, n, 3, 3), half (n, 3))`` of
            the oriented boxes: survivors of the axis-aligned test are then
            also tested with :func:`obb_separated` (much tighter for long links).

    Returns:
        (K, 2) array of ``(frame, pair index)``.
    """
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    a, b = pairs[:, 0], pairs[:, 1]
    gap = np.abs(center[:, a] - center[:, b]) - (half[:, a] + half[:, b])
    hits = np.argwhere((gap <= margin_m).all(axis=-1))
    if obb is None or len(hits) == 0:
        return hits
    c, axes, h = obb
    f, i, j = hits[:, 0], a[hits[:, 1]], b[hits[:, 1]]
    separated = obb_separated(c[f, i], axes[f, i], h[i], c[f, j], axes[f, j], h[j], margin_m)
    return hits[~separated]


def obb_separated(c_a: np.ndarray, A: np.ndarray, a: np.ndarray, c_b: np.ndarray, B: np.ndarray,
                  b: np.ndarray, margin_m: float) -> np.ndarray:
    """Separating-axis test of oriented boxes grown by half the margin each (Gottschalk's 15 axes).

    A box grown by ``r`` along its axes holds every point within ``r`` of it,
    so True means the two shapes are farther apart than ``margin_m``.

    Args:
        c_a: (K, 3) centres of the first boxes.
        A: (K, 3, 3) their axes (columns).
        a: (K, 3) their half extents.
        c_b: (K, 3) centres of the second boxes.
        B: (K, 3, 3) their axes.
        b: (K, 3) their half extents.
        margin_m: Distance threshold, m.

    Returns:
        (K,) True where a separating axis exists.
    """
    a = a + 0.5 * margin_m
    b = b + 0.5 * margin_m
    Rm = np.einsum("kji,kjl->kil", A, B)  # Rm[i, j] = A_i . B_j
    absR = np.abs(Rm) + 1e-12
    t = np.einsum("kji,kj->ki", A, c_b - c_a)  # centre offset in A's axes
    sep = (np.abs(t) > a + np.einsum("kij,kj->ki", absR, b)).any(1)
    sep |= (np.abs(np.einsum("ki,kij->kj", t, Rm)) > np.einsum("ki,kij->kj", a, absR) + b).any(1)
    i1, i2 = [1, 2, 0], [2, 0, 1]
    for i in range(3):
        for j in range(3):
            lhs = np.abs(t[:, i2[i]] * Rm[:, i1[i], j] - t[:, i1[i]] * Rm[:, i2[i], j])
            rhs = (a[:, i1[i]] * absR[:, i2[i], j] + a[:, i2[i]] * absR[:, i1[i], j]
                   + b[:, i1[j]] * absR[:, i, i2[j]] + b[:, i2[j]] * absR[:, i, i1[j]])
            sep |= lhs > rhs
    return sep


def static_candidates(center: np.ndarray, half: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      margin_m: float) -> np.ndarray:
    """Frames and bodies whose grown boxes overlap static world boxes.

    Args:
        center: (F, n, 3) world box centres of moving bodies.
        half: (F, n, 3) their half extents.
        lo: (E, 3) lower corners of static boxes.
        hi: (E, 3) upper corners.
        margin_m: Distance threshold, m.

    Returns:
        (K, 3) array of ``(frame, body, static index)``.
    """
    if len(lo) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    c_s, h_s = 0.5 * (lo + hi), 0.5 * (hi - lo)
    gap = np.abs(center[:, :, None] - c_s) - (half[:, :, None] + h_s)
    return np.argwhere((gap <= margin_m).all(axis=-1))
