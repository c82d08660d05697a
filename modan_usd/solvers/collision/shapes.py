"""Collision shapes, prepared once and cached: convex hulls for GJK, BVH models for non-convex meshes.

Two approximations, named as UsdPhysics ``MeshCollisionAPI`` names them:

* ``convexHull``: the convex hull (trimesh, Qhull) of the points, as a
  ``coal.Convex`` with vertex neighbours, queried with GJK/EPA.
* ``none``: the triangles themselves in a ``coal.BVHModelOBBRSS`` (a
  hierarchy of oriented boxes and rectangle swept spheres, coal's version of
  the paper's sphere hierarchy), queried triangle by triangle under coal's
  top-down traversal.

Shapes are immutable and cached by content (name, approximation and the bytes
of the arrays), so preparing the same character twice costs one dictionary
look-up per link.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field

import coal
import numpy as np
import scipy.sparse as sp
import trimesh

from modan_usd.errors import InputError
from modan_usd.solvers.collision.mesh_checks import check_points, check_triangles, solid_points

APPROXIMATIONS: tuple[str, ...] = ("convexHull", "none")
_CACHE: OrderedDict[tuple[str, str, str], CollisionShape] = OrderedDict()
_CACHE_SIZE = 1024


@dataclass(frozen=True, eq=False)
class CollisionShape:
    """A collision shape in its body frame (a link's joint frame or the world), metres.

    Attributes:
        name: Name used in reports and errors (link name or prim path).
        approximation: ``convexHull`` or ``none``.
        vertices: (V, 3) hull vertices (convex) or mesh vertices (none), m.
        faces: (M, 3) hull or mesh triangles.
        geometry: The coal geometry (``coal.Convex`` or ``coal.BVHModelOBBRSS``).
        obb_center: (3,) centre of an oriented bounding box, m.
        obb_axes: (3, 3) box axes as columns.
        obb_half: (3,) half extents along those axes, m.
        face_adjacency: (M, M) sparse matrix of triangles sharing an edge
            (``none`` shapes; used to group contacts into places).
        spread_rank: (V,) order in which farthest-point sampling picks the
            vertices (used to thin many support points to a well spread few).
    """

    name: str
    approximation: str
    vertices: np.ndarray
    faces: np.ndarray
    geometry: object
    obb_center: np.ndarray
    obb_axes: np.ndarray
    obb_half: np.ndarray
    face_adjacency: sp.csr_matrix | None = None
    spread_rank: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _owner: object = field(default=None, repr=False)

    @property
    def is_convex(self) -> bool:
        """True for a convex hull (GJK), False for a triangle BVH."""
        return self.approximation == "convexHull"


def _bvh(points: np.ndarray, faces: np.ndarray) -> coal.BVHModelOBBRSS:
    model = coal.BVHModelOBBRSS()
    model.beginModel(len(faces), len(points))
    model.addVertices(np.ascontiguousarray(points, dtype=float))
    model.addTriangles(np.ascontiguousarray(faces, dtype=np.int64))
    model.endModel()
    return model


def _obb(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Oriented bounding box (centre, axes, half extents) of points."""
    try:
        to_origin, extents = trimesh.bounds.oriented_bounds(points)
        T = np.linalg.inv(to_origin)
        return T[:3, 3].copy(), T[:3, :3].copy(), 0.5 * np.asarray(extents, dtype=float)
    except Exception:  # flat or tiny inputs: an axis-aligned box is always valid
        lo, hi = points.min(0), points.max(0)
        return 0.5 * (lo + hi), np.eye(3), 0.5 * (hi - lo)


def edge_adjacency(points: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Triangles that share an edge, after welding coincident vertices.

    Args:
        points: (N, 3) vertices.
        faces: (M, 3) triangles.

    Returns:
        Symmetric (M, M) boolean CSR matrix.
    """
    scale = float(np.ptp(points, axis=0).max()) or 1.0
    _, weld = np.unique(np.round(points / (1e-9 * scale)).astype(np.int64), axis=0, return_inverse=True)
    f = weld.reshape(-1)[faces]
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(faces)), 3)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    incidence = sp.csr_matrix((np.ones(owner.size, dtype=bool), (owner, edge_id.reshape(-1))))
    adjacency = (incidence @ incidence.T).tocsr()
    adjacency.setdiag(False)
    adjacency.eliminate_zeros()
    return adjacency


def spread_order(points: np.ndarray, picks: int = 256) -> np.ndarray:
    """Rank of each point in a farthest-point sampling that starts at the first point.

    The first ``picks`` points get ranks 0..picks-1; the rest follow in index order.
    """
    n = len(points)
    rank = np.full(n, n, dtype=np.int64)
    d = np.full(n, np.inf)
    nxt = 0
    for r in range(min(picks, n)):
        rank[nxt] = r
        d = np.minimum(d, np.linalg.norm(points - points[nxt], axis=1))
        d[rank < n] = -1.0
        nxt = int(np.argmax(d))
        if d[nxt] < 0:
            break
    rest = np.flatnonzero(rank == n)
    rank[rest] = np.arange(rest.size) + (n - rest.size)
    return rank


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha1()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(str(a.shape).encode())
    return h.hexdigest()


def make_shape(points: np.ndarray, faces: np.ndarray | None, approximation: str, name: str) -> CollisionShape:
    """Prepare (or fetch from the cache) a collision shape.

    Args:
        points: (N, 3) points in the body frame, m.
        faces: (M, 3) triangles; required for ``none``, ignored by ``convexHull``.
        approximation: ``convexHull`` or ``none``.
        name: Name for reports and error messages (prim path or link name).

    Returns:
        The shape.

    Raises:
        InputError: Unknown approximation, no faces, degenerate triangles,
            non-finite points, or a flat point set for a hull.
    """
    if approximation not in APPROXIMATIONS:
        raise InputError(f"approximation '{approximation}' of '{name}' is not supported; "
                         f"valid: {', '.join(APPROXIMATIONS)}")
    points = check_points(points, name)
    faces = np.zeros((0, 3), dtype=np.int64) if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    key = (name, approximation, _digest(points, faces if approximation == "none" else np.zeros(0)))
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    if approximation == "convexHull":
        hull = trimesh.convex.convex_hull(solid_points(points, where=name))
        owner = _bvh(hull.vertices, hull.faces)
        owner.buildConvexRepresentation(False)
        vertices, tris, geometry = np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces), owner.convex
        adjacency = None
    else:
        vertices, tris = check_triangles(points, faces, name)
        owner = geometry = _bvh(vertices, tris)
        adjacency = edge_adjacency(vertices, tris)
    center, axes, half = _obb(vertices)
    rank = spread_order(vertices)
    shape = CollisionShape(name, approximation, vertices, tris, geometry, center, axes, half, adjacency, rank, owner)
    for array in (vertices, tris, center, axes, half, rank):
        array.setflags(write=False)
    _CACHE[key] = shape
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return shape


def cache_size() -> int:
    """Number of prepared shapes held in the cache."""
    return len(_CACHE)


def clear_cache() -> None:
    """Drop every cached shape."""
    _CACHE.clear()
