"""Narrow phase: exact distances, closest points and contact places of one pair, through coal.

* Convex against convex: ``coal.collide`` with a security margin equal to
  the threshold (GJK, EPA when penetrating) gives the closest points, the
  normal and the signed distance (the first row); ``coal.computeContactPatch``
  then adds the other corners of the support polygon when two flat faces or
  a face and an edge meet (one place, several rows; their distance is the
  patch's, exact to within the patch tolerance of 1 mm).
* Anything against a triangle mesh (``none``): ``coal.collide`` with the same
  margin returns every triangle under the threshold, found by coal's
  top-down BVH traversal (the paper's bounding hierarchy) with exact GJK
  closest points per triangle. Triangles that share edges form one touching
  *place*; each place reports its closest triangle. With ``places="closest"``
  one ``coal.distance`` call reports the closest place only.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import scipy.sparse as sp

from modan_usd.solvers.collision.shapes import CollisionShape

Row = tuple[np.ndarray, np.ndarray, np.ndarray, float, int]  # point_a, point_b, normal, distance, place
GJK_TOLERANCE_M = 1e-10  # GJK/EPA convergence, m
PATCH_DUPLICATE_M = 1e-5  # patch corners this close to the closest pair are the same point


def transform(R: np.ndarray, p: np.ndarray) -> coal.Transform3s:
    """A coal transform from a rotation and a translation (m)."""
    return coal.Transform3s(np.ascontiguousarray(R, dtype=float), np.ascontiguousarray(p, dtype=float))


def _normal(p1: np.ndarray, p2: np.ndarray, d: float, fallback: np.ndarray) -> np.ndarray:
    """Unit normal from A to B: ``(p2 - p1) / d`` (also right when penetrating, d < 0).

    coal's triangle contacts carry the triangle's normal, which differs from
    the closest-points direction when the closest feature is an edge or a vertex.
    """
    if abs(d) > 1e-12:
        return (p2 - p1) / d
    return np.asarray(fallback, dtype=float)


def _neighbour_edges(tri: np.ndarray, adjacency: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j) of rows whose triangles are equal or share an edge."""
    k = tri.size
    order = np.argsort(tri, kind="stable")
    sorted_tri = tri[order]
    starts = adjacency.indptr[tri]
    counts = adjacency.indptr[tri + 1] - starts
    owner = np.repeat(np.arange(k), counts)
    offsets = np.cumsum(counts) - counts
    nb = adjacency.indices[np.arange(int(counts.sum())) - np.repeat(offsets - starts, counts)]
    pos = np.minimum(np.searchsorted(sorted_tri, nb), k - 1)
    hit = sorted_tri[pos] == nb
    same = np.flatnonzero(sorted_tri[1:] == sorted_tri[:-1])  # one triangle twice (mesh-mesh pairs)
    return (np.concatenate([owner[hit], order[same]]), np.concatenate([order[pos[hit]], order[same + 1]]))


def connected_labels(k: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Connected components of a small graph on ``k`` nodes with edges (i, j): min-label propagation.

    Returns:
        (k,) labels 0..n_components-1.
    """
    labels = np.arange(k)
    if i.size:
        while True:
            m = np.minimum(labels[i], labels[j])
            new = labels.copy()
            np.minimum.at(new, i, m)
            np.minimum.at(new, j, m)
            new = new[new]  # pointer jumping: follow labels to their roots
            if np.array_equal(new, labels):
                break
            labels = new
    return np.unique(labels, return_inverse=True)[1].astype(np.int64)


def group_places(tri_a: np.ndarray, tri_b: np.ndarray, adjacency_a: sp.csr_matrix | None,
                 adjacency_b: sp.csr_matrix | None) -> np.ndarray:
    """Label triangle contacts by touching place (connected through shared edges on either body).

    Args:
        tri_a: (k,) triangle of A per contact (-1 for a convex A).
        tri_b: (k,) triangle of B per contact.
        adjacency_a: Edge adjacency of A's triangles, or None for a convex A.
        adjacency_b: Same for B.

    Returns:
        (k,) place label per contact, 0..n_places-1.
    """
    k = tri_a.size
    if k <= 1:
        return np.zeros(k, dtype=np.int64)
    rows, cols = [], []
    for tri, adjacency in ((tri_a, adjacency_a), (tri_b, adjacency_b)):
        if adjacency is not None and (tri >= 0).all():
            i, j = _neighbour_edges(tri, adjacency)
            rows.append(i)
            cols.append(j)
    if not rows:
        return np.zeros(k, dtype=np.int64)
    return connected_labels(k, np.concatenate(rows), np.concatenate(cols))


@dataclass
class NarrowPhase:
    """Reusable coal requests for one threshold (solver workspace, not a description).

    Attributes:
        threshold_m: Report pairs closer than this, m.
        places: ``"all"`` (every touching place) or ``"closest"``.
        max_triangle_contacts: Cap on triangle contacts per mesh pair.
        truncated: Number of mesh pairs that hit the cap (raise it if non-zero).
        calls: Number of pairs queried.
    """

    threshold_m: float
    places: str = "all"
    max_triangle_contacts: int = 4096
    truncated: int = 0
    calls: int = 0

    def __post_init__(self) -> None:
        self._convex = coal.CollisionRequest()
        self._convex.enable_contact = True
        self._convex.num_max_contacts = 1
        self._convex.security_margin = self.threshold_m
        self._convex.gjk_tolerance = GJK_TOLERANCE_M  # coal's default (1e-6 m) is coarser than 1e-6 relative
        self._convex.epa_tolerance = GJK_TOLERANCE_M
        self._mesh = coal.CollisionRequest()
        self._mesh.enable_contact = True
        self._mesh.num_max_contacts = self.max_triangle_contacts
        self._mesh.security_margin = self.threshold_m
        self._distance = coal.DistanceRequest()
        self._distance.enable_signed_distance = True
        self._distance.gjk_tolerance = GJK_TOLERANCE_M
        self._mesh.gjk_tolerance = GJK_TOLERANCE_M
        self._patch = coal.ContactPatchRequest()
        self._result = coal.CollisionResult()

    def pair(self, a: CollisionShape, T_a: coal.Transform3s, b: CollisionShape, T_b: coal.Transform3s) -> list[Row]:
        """Every contact row of one pair under the threshold (empty when farther)."""
        self.calls += 1
        if a.is_convex and b.is_convex:
            return self._convex_pair(a, T_a, b, T_b)
        if self.places == "closest":
            return self._closest(a, T_a, b, T_b)
        return self._all_places(a, T_a, b, T_b)

    def _convex_pair(self, a: CollisionShape, T_a: coal.Transform3s, b: CollisionShape,
                     T_b: coal.Transform3s) -> list[Row]:
        res = self._result
        res.clear()
        coal.collide(a.geometry, T_a, b.geometry, T_b, self._convex, res)
        if res.numContacts() == 0:
            return []
        c = res.getContact(0)
        d = float(c.penetration_depth)
        if d >= self.threshold_m:
            return []
        n = np.asarray(c.normal, dtype=float)
        p1, p2 = np.asarray(c.getNearestPoint1(), dtype=float), np.asarray(c.getNearestPoint2(), dtype=float)
        rows: list[Row] = [(p1, p2, n, d, 0)]  # the exact closest pair comes first
        patches = coal.ContactPatchResult(self._patch)
        coal.computeContactPatch(a.geometry, T_a, b.geometry, T_b, res, self._patch, patches)
        if patches.numContactPatches() and patches.getContactPatch(0).size() >= 2:
            patch = patches.getContactPatch(0)
            dp = float(patch.penetration_depth)
            normal = np.asarray(patch.getNormal(), dtype=float)
            middle = 0.5 * (p1 + p2)
            for k in range(patch.size()):
                pt = np.asarray(patch.getPoint(k), dtype=float)
                if np.linalg.norm(pt - middle) > PATCH_DUPLICATE_M:  # other corners of a flat contact
                    rows.append((pt - 0.5 * dp * normal, pt + 0.5 * dp * normal, normal, dp, 0))
        return rows

    def _closest(self, a: CollisionShape, T_a: coal.Transform3s, b: CollisionShape,
                 T_b: coal.Transform3s) -> list[Row]:
        result = coal.DistanceResult()
        d = coal.distance(a.geometry, T_a, b.geometry, T_b, self._distance, result)
        if d >= self.threshold_m:
            return []
        if d <= 0:  # intersecting a triangle mesh: take the deepest triangle contact instead
            return self._all_places(a, T_a, b, T_b)[:1]
        p1, p2 = np.asarray(result.getNearestPoint1(), dtype=float), np.asarray(result.getNearestPoint2(), dtype=float)
        return [(p1, p2, _normal(p1, p2, float(d), result.normal), float(d), 0)]

    def _all_places(self, a: CollisionShape, T_a: coal.Transform3s, b: CollisionShape,
                    T_b: coal.Transform3s) -> list[Row]:
        res = self._result
        res.clear()
        coal.collide(a.geometry, T_a, b.geometry, T_b, self._mesh, res)
        k = res.numContacts()
        if k == 0:
            return []
        if k >= self.max_triangle_contacts:
            self.truncated += 1
        contacts = res.getContacts()
        dist = np.fromiter((c.penetration_depth for c in contacts), dtype=float, count=k)
        if k == 1:
            firsts = np.zeros(1, dtype=np.int64)
        else:
            tri_a = np.fromiter((c.b1 for c in contacts), dtype=np.int64, count=k)
            tri_b = np.fromiter((c.b2 for c in contacts), dtype=np.int64, count=k)
            labels = group_places(tri_a, tri_b, None if a.is_convex else a.face_adjacency,
                                  None if b.is_convex else b.face_adjacency)
            best = np.full(int(labels.max()) + 1, np.inf)
            np.minimum.at(best, labels, dist)
            firsts = np.flatnonzero(dist <= best[labels])  # the closest contact of each place
            firsts = firsts[np.unique(labels[firsts], return_index=True)[1]]
        rows: list[Row] = []
        for place, idx in enumerate(firsts[np.argsort(dist[firsts], kind="stable")]):
            if dist[idx] >= self.threshold_m:
                continue
            c = contacts[int(idx)]
            p1, p2 = np.asarray(c.getNearestPoint1(), dtype=float), np.asarray(c.getNearestPoint2(), dtype=float)
            rows.append((p1, p2, _normal(p1, p2, float(dist[idx]), c.normal), float(dist[idx]), place))
        return rows
