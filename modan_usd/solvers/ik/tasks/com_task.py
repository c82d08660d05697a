"""Centre-of-mass task: the ground projection of the whole-body CoM over a point or inside a support polygon."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2-D points (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.round(points, 12)})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def support_polygon(points_2d: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """Convex hull of ground points, shrunk inwards by a margin.

    Args:
        points_2d: (n, 2) ground-plane points, m.
        margin_m: Inward offset of every edge, m.

    Returns:
        (k, 2) counter-clockwise vertices; a single point (k = 1) or a segment
        (k = 2) when the hull is degenerate or the margin eats it.
    """
    hull = _convex_hull(np.asarray(points_2d, dtype=float))
    if margin_m <= 0.0 or len(hull) < 3:
        return hull
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
    offsets = np.einsum("ij,ij->i", normals, hull) - margin_m
    k = len(hull)
    shrunk = []
    for i in range(k):
        j = (i + 1) % k
        A = np.stack([normals[i], normals[j]])
        shrunk.append(np.linalg.solve(A, [offsets[i], offsets[j]]))
    shrunk = np.array(shrunk)
    inside = np.all(shrunk @ normals.T <= offsets + 1e-9)
    area = 0.5 * np.sum(shrunk[:, 0] * np.roll(shrunk[:, 1], -1) - np.roll(shrunk[:, 0], -1) * shrunk[:, 1])
    if not inside or area <= 0.0:
        return hull.mean(axis=0, keepdims=True)
    return shrunk


def closest_point(polygon: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """Closest point of a convex polygon (or point, or segment) to ``x``, and whether ``x`` is inside.

    Args:
        polygon: (k, 2) counter-clockwise vertices.
        x: (2,) point.
    """
    k = len(polygon)
    if k == 1:
        return polygon[0], bool((x == polygon[0]).all())
    a = polygon
    b = np.roll(polygon, -1, axis=0) if k > 2 else polygon[::-1]
    ab = b - a
    if k > 2:
        cross = ab[:, 0] * (x[1] - a[:, 1]) - ab[:, 1] * (x[0] - a[:, 0])
        if (cross >= 0.0).all():
            return x, True
    t = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    candidates = a + t[:, None] * ab
    dist = np.einsum("ij,ij->i", candidates - x, candidates - x)
    best = int(np.argmin(dist))
    return candidates[best], bool(dist[best] == 0.0)


class ComTask:
    """Rows ``sqrt(importance) * (target_h - com_h)`` over the two horizontal axes.

    ``com_h`` is the horizontal part of the whole-body centre of mass (m) and
    its Jacobian the horizontal rows of ``pin.jacobianCenterOfMass``. With a
    support polygon the target is the polygon's closest point: inside it the
    task writes no rows (an inequality held by activation).

    Attributes:
        label: ``"center of mass"``.
        level, importance: Priority and weight.
        target_h: (2,) target in the ground plane, m (point mode).
        polygon: (k, 2) support polygon, m (polygon mode), or ``None``.
        err_pos_m: Horizontal distance to the target or polygon after the last ``update``, m.
    """

    hard = True

    def __init__(self, *, horizontal_axes: tuple[int, int], importance: float, level: int,
                 target_h: np.ndarray | None = None, polygon: np.ndarray | None = None) -> None:
        self.label = "center of mass"
        self.link_index = -1
        self.level = int(level)
        self.importance = float(importance)
        self.axes = np.array(horizontal_axes, dtype=int)
        self.target_h = None if target_h is None else np.array(target_h, dtype=float)
        self.polygon = None if polygon is None else np.array(polygon, dtype=float)
        self.max_rows = 2
        self._s = math.sqrt(self.importance)
        self._J = np.zeros((3, 0))
        self.err_pos_m = 0.0
        self.err_rot_rad = 0.0

    def com_and_jacobian(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World CoM (3,), m, and its (3, nv) Jacobian."""
        J = pin.jacobianCenterOfMass(model, data, q, False)
        return data.com[0], J

    def update(self, model: pin.Model, data: pin.Data, q: np.ndarray, e_out: np.ndarray) -> int:
        """Write the scaled error rows (none when inside the polygon); return the number of rows."""
        com, self._J = self.com_and_jacobian(model, data, q)
        x = com[self.axes]
        if self.polygon is None:
            target = self.target_h
        else:
            target, inside = closest_point(self.polygon, x)
            if inside:
                self.err_pos_m = 0.0
                return 0
        d = target - x
        self.err_pos_m = math.hypot(d[0], d[1])
        np.multiply(d, self._s, out=e_out[:2])
        return 2

    def jacobian(self, model: pin.Model, data: pin.Data, q: np.ndarray, J_out: np.ndarray) -> None:
        """Write the scaled Jacobian rows (after :meth:`update` wrote rows)."""
        np.multiply(self._J[self.axes], self._s, out=J_out[:2])
