"""Links against the ground plane, for all frames at once.

The ground is the half-space below ``height_m`` along the character's up
axis (coal's ``Halfspace``). The signed distance of a polytope or mesh to a
plane is the smallest signed height of its vertices, so instead of one GJK
call per link and frame this module computes every vertex height of every
candidate link over all frames with one matrix product per link, which is
exact (tests compare it with ``coal.distance`` on ``coal.Halfspace``).

Contact points of a (frame, link): every vertex within ``patch_tolerance_m``
of the lowest one, and every vertex below the ground; a flat face resting on
the ground reports its corners (coal's contact patch gives the same support
polygon). More than ``max_points`` are thinned to the deepest plus the best
spread vertices (farthest-point order precomputed on the shape).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np

from modan_usd.solvers.collision.shapes import CollisionShape


@dataclass(frozen=True)
class Ground:
    """The ground half-space.

    Attributes:
        up: (3,) unit up vector of the world.
        height_m: Height of the ground plane along ``up``, m.
    """

    up: np.ndarray
    height_m: float = 0.0

    def halfspace(self) -> coal.Halfspace:
        """The same ground as a coal ``Halfspace`` (solid below the plane)."""
        return coal.Halfspace(np.asarray(self.up, dtype=float), float(self.height_m))


def thin_support(group: np.ndarray, distance: np.ndarray, rank: np.ndarray, max_points: int) -> np.ndarray:
    """Rows to keep so that no group has more than ``max_points``: its deepest, then the best spread.

    Args:
        group: (k,) group id per row, sorted (rows of a group are contiguous).
        distance: (k,) signed distance per row.
        rank: (k,) farthest-point rank (>= 0) of each row's vertex on its shape.
        max_points: Most rows per group.

    Returns:
        Sorted indices of the kept rows.
    """
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    counts = np.diff(np.r_[starts, group.size])
    gid = np.repeat(np.arange(starts.size), counts)
    deepest = distance <= np.minimum.reduceat(distance, starts)[gid]
    key = gid * (int(rank.max(initial=0)) + 2) + np.where(deepest, 0, rank + 1)
    order = np.argsort(key, kind="stable")  # groups stay in place; inside a group: deepest, then by rank
    position = np.arange(group.size) - np.repeat(starts, counts)
    return np.sort(order[position < max_points])


def ground_contacts(shapes: Sequence[CollisionShape | None], R: np.ndarray, p: np.ndarray, ground: Ground,
                    threshold_m: float, ground_index: int, *, patch_tolerance_m: float = 1e-3,
                    max_points: int = 16) -> list[dict[str, np.ndarray]]:
    """Contact rows of every link against the ground, for all frames.

    Args:
        shapes: Link shapes (``None`` where a link has none).
        R: (F, n, 3, 3) link rotations.
        p: (F, n, 3) link positions, m.
        ground: The ground.
        threshold_m: Report points closer than this, m.
        ground_index: Body index of the ground in the contact set.
        patch_tolerance_m: Height band above the lowest vertex that still counts as support, m.
        max_points: Most points per (frame, link).

    Returns:
        Row dictionaries for :func:`modan_usd.solvers.collision.contacts.concatenate`.
    """
    up = np.asarray(ground.up, dtype=float)
    present = [i for i, shape in enumerate(shapes) if shape is not None]
    if not present:
        return []
    columns = slice(None) if len(present) == len(shapes) else present
    axis = np.flatnonzero(np.abs(up) == 1.0)
    if axis.size == 1 and np.count_nonzero(up) == 1:  # R^T up is a row of R: a view, no product
        up_local = R[:, columns, int(axis[0]), :] * up[int(axis[0])]
    else:
        up_local = np.einsum("fnji,j->fni", R[:, columns], up)  # the up direction in each link frame
    base = p[:, columns] @ up - ground.height_m
    centres = np.stack([shapes[i].obb_center for i in present])
    radii = np.array([np.linalg.norm(shapes[i].obb_half) for i in present])
    near = (up_local * centres).sum(-1) + base - radii < threshold_m
    below = np.nextafter(threshold_m, -np.inf)
    out = []
    for column in np.flatnonzero(near.any(axis=0)):
        i, shape = present[column], shapes[present[column]]
        frames = np.flatnonzero(near[:, column])
        H = up_local[frames, column] @ shape.vertices.T + base[frames, column, None]
        limit = np.minimum(np.maximum(H.min(axis=1) + patch_tolerance_m, 0.0), below)
        r, c = np.nonzero(H <= limit[:, None])
        if r.size == 0:
            continue
        h = H[r, c]
        if np.bincount(r).max() > max_points:
            keep = thin_support(r, h, shape.spread_rank[c], max_points)
            r, c, h = r[keep], c[keep], h[keep]
        f = frames[r]
        point_a = np.einsum("kij,kj->ki", R[f, i], shape.vertices[c]) + p[f, i]
        out.append({"frame": f, "body_a": np.full(f.size, i), "body_b": np.full(f.size, ground_index),
                    "point_a": point_a, "point_b": point_a - h[:, None] * up, "normal": np.tile(-up, (f.size, 1)),
                    "distance": h, "place": np.zeros(f.size, dtype=np.int64)})
    return out
