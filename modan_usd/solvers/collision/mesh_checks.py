"""Checks and clean-up of user meshes before they become collision shapes.

Every failure is an :class:`~modan_usd.errors.InputError` whose message
starts with ``where`` (a prim path or a link name), so the user can find the
bad geometry on the stage.
"""

from __future__ import annotations

import numpy as np

from modan_usd.errors import InputError

#: A triangle is degenerate when twice its area is below this fraction of its longest edge squared.
DEGENERATE_RATIO = 1e-10


def fan_triangulate(counts: np.ndarray, indices: np.ndarray, where: str) -> np.ndarray:
    """Triangulate polygons given as USD ``faceVertexCounts`` / ``faceVertexIndices``.

    Args:
        counts: (P,) vertices per polygon.
        indices: (sum(counts),) vertex indices.
        where: Name used in error messages (prim path).

    Returns:
        (M, 3) triangle vertex indices (each polygon as a fan from its first vertex).

    Raises:
        InputError: For polygons with fewer than 3 vertices or a count/index mismatch.
    """
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    if counts.size == 0:
        raise InputError(f"mesh '{where}' has no faces")
    if (counts < 3).any():
        bad = int(np.flatnonzero(counts < 3)[0])
        raise InputError(f"mesh '{where}' has a face with {int(counts[bad])} vertices (face {bad}); faces need >= 3")
    if int(counts.sum()) != indices.size:
        raise InputError(f"mesh '{where}' lists {indices.size} face vertex indices but its face counts sum to "
                         f"{int(counts.sum())}")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tris = counts - 2
    poly = np.repeat(np.arange(counts.size), n_tris)
    k = np.arange(int(n_tris.sum())) - np.repeat(np.cumsum(n_tris) - n_tris, n_tris)
    first = indices[starts[poly]]
    return np.column_stack([first, indices[starts[poly] + k + 1], indices[starts[poly] + k + 2]])


def check_points(points: np.ndarray, where: str) -> np.ndarray:
    """Points as a finite (N, 3) float array.

    Raises:
        InputError: For a wrong shape, no points, or NaN/inf coordinates.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"mesh '{where}' points must be an (N, 3) array, got shape {points.shape}")
    if points.shape[0] == 0:
        raise InputError(f"mesh '{where}' has no points")
    if not np.isfinite(points).all():
        raise InputError(f"mesh '{where}' has non-finite (NaN or inf) point coordinates")
    return points


def check_triangles(points: np.ndarray, faces: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate a triangle mesh: finite points, faces present, indices in range, no degenerate triangles.

    Args:
        points: (N, 3) vertices.
        faces: (M, 3) vertex indices.
        where: Name used in error messages (prim path).

    Returns:
        ``(points, faces)`` as float64 and int64 arrays.

    Raises:
        InputError: Naming ``where``, the number of bad triangles and the first one.
    """
    points = check_points(points, where)
    faces = np.asarray(faces, dtype=np.int64)
    if faces.size == 0:
        raise InputError(f"mesh '{where}' has no faces")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"mesh '{where}' faces must be an (M, 3) array, got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(points):
        raise InputError(f"mesh '{where}' has face indices outside 0..{len(points) - 1}")
    tri = points[faces]
    edges = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1)
    longest_sq = (edges**2).sum(-1).max(1)
    twice_area = np.linalg.norm(np.cross(edges[:, 0], -edges[:, 2]), axis=1)
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    bad = repeated | (longest_sq == 0) | (twice_area <= DEGENERATE_RATIO * longest_sq)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(f"mesh '{where}' has {int(bad.sum())} degenerate triangles (zero area; first: triangle "
                         f"{first}, vertices {faces[first].tolist()}); fix or remove them")
    return points, faces


def solid_points(points: np.ndarray, *, where: str, thickness_fraction: float = 1e-3) -> np.ndarray:
    """Points whose convex hull has a volume: flat or collinear sets are thickened into a thin slab.

    A plane prop or a skinned patch that lies in a plane still makes a valid
    convex body: each point is copied a little to both sides of every
    direction in which the set has no extent (``thickness_fraction`` of its
    largest extent, at least 0.1 mm).

    Raises:
        InputError: For fewer than 3 points or points that all coincide.
    """
    if len(points) < 3:
        raise InputError(f"mesh '{where}' has {len(points)} points; a convex hull needs at least 3")
    centred = points - points.mean(0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    if s[0] == 0:
        raise InputError(f"mesh '{where}' has all its points at one place")
    flat = s <= 1e-9 * s[0]
    if not flat.any():
        return points
    eps = max(thickness_fraction * float(np.ptp(centred @ vt[0])), 1e-4)
    out = points
    for direction in vt[flat]:
        out = np.concatenate([out + eps * direction, out - eps * direction])
    return out
