"""Queries against independent references: coal on raw meshes, trimesh, brute force over triangle pairs."""

from __future__ import annotations

import time

import coal
import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.errors import InputError
from modan_usd.solvers.collision.ground import Ground, ground_contacts
from modan_usd.solvers.collision.kinematics import batch_link_frames
from modan_usd.solvers.collision.link_geometry import link_shapes, segment_geometry
from modan_usd.solvers.collision.narrowphase import NarrowPhase, transform
from modan_usd.solvers.collision.query import QueryOptions, query_motion, query_placements
from modan_usd.solvers.collision.scene import build_scene, environment_body
from modan_usd.solvers.collision.shapes import make_shape

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> coal.BVHModelOBBRSS:
    model = coal.BVHModelOBBRSS()
    model.beginModel(len(faces), len(vertices))
    model.addVertices(np.asarray(vertices, dtype=float))
    model.addTriangles(np.asarray(faces, dtype=np.int64))
    model.endModel()
    return model


rotations = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: Rotation.from_quat(v).as_matrix())
offsets = st.lists(st.floats(-0.35, 0.35, allow_nan=False), min_size=3, max_size=3).map(np.array)

CAPSULE_A = trimesh.creation.capsule(height=0.25, radius=0.05, count=[12, 12])
CAPSULE_B = trimesh.creation.capsule(height=0.1, radius=0.04, count=[10, 10])
BLOB = trimesh.convex.convex_hull(np.random.default_rng(7).normal(size=(40, 3)) * [0.08, 0.05, 0.03])


@pytest.mark.parametrize(("mesh_a", "mesh_b"), [(CAPSULE_A, CAPSULE_B), (BLOB, CAPSULE_A)])
@SETTINGS
@given(R_a=rotations, R_b=rotations, p_b=offsets)
def test_convex_distance_and_points_match_raw_meshes(mesh_a, mesh_b, R_a, R_b, p_b):
    a = make_shape(mesh_a.vertices, None, "convexHull", "A")
    b = make_shape(mesh_b.vertices, None, "convexHull", "B")
    T_a, T_b = transform(R_a, np.zeros(3)), transform(R_b, p_b)
    rows = NarrowPhase(10.0).pair(a, T_a, b, T_b)
    reference = coal.DistanceResult()
    d_ref = coal.distance(_bvh(mesh_a.vertices, mesh_a.faces), T_a, _bvh(mesh_b.vertices, mesh_b.faces), T_b,
                          coal.DistanceRequest(), reference)
    if d_ref < 1e-3:  # touching surfaces: a triangle soup has no depth to compare
        return
    tris_a = (mesh_a.triangles @ R_a.T)
    tris_b = (mesh_b.triangles @ R_b.T) + p_b
    point_a, point_b, normal, d, _ = rows[0]
    if d < 0:  # the solids overlap although the surfaces do not: one holds the other
        hull_a = trimesh.Trimesh(mesh_a.vertices @ R_a.T, mesh_a.faces)
        hull_b = trimesh.Trimesh(mesh_b.vertices @ R_b.T + p_b, mesh_b.faces)
        assert _inside(hull_b.vertices, hull_a) or _inside(hull_a.vertices, hull_b)
        return
    assert d == pytest.approx(d_ref, rel=1e-6)
    assert np.linalg.norm(point_b - point_a) == pytest.approx(d, rel=1e-6)
    np.testing.assert_allclose(normal, (point_b - point_a) / d, atol=1e-6)
    # trimesh, independently: each point lies on its own surface, and its partner's surface is d away from it;
    # so (point_a, point_b) is a closest pair (positions along nearly parallel faces are ill-conditioned, so
    # the pair is checked by these distances rather than by coordinates)
    for tris_own, tris_other, point in ((tris_a, tris_b, point_a), (tris_b, tris_a, point_b)):
        on_own = trimesh.triangles.closest_point(tris_own, np.repeat(point[None], len(tris_own), 0))
        assert np.linalg.norm(on_own - point, axis=1).min() <= 1e-9 * max(d, 0.05)
        closest = trimesh.triangles.closest_point(tris_other, np.repeat(point[None], len(tris_other), 0))
        assert np.linalg.norm(closest - point, axis=1).min() == pytest.approx(d, rel=1e-6)
    for _, _, _, d_support, _ in rows[1:]:  # other corners of a flat contact: within the patch tolerance
        assert d - 1e-9 <= d_support <= d + 1e-3


@SETTINGS
@given(R=rotations, height=st.floats(-0.05, 0.3, allow_nan=False))
def test_ground_distance_matches_coal_halfspace(R, height):
    shape = make_shape(CAPSULE_A.vertices, None, "convexHull", "capsule")
    ground = Ground(np.array([0.0, 0.0, 1.0]), 0.02)
    p = np.array([0.1, -0.2, height])
    rows = ground_contacts([shape], R[None, None], p[None, None], ground, 1.0, 1)
    result = coal.DistanceResult()
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    d_ref = coal.distance(shape.geometry, transform(R, p), ground.halfspace(), coal.Transform3s(), request, result)
    assert rows and rows[0]["distance"].min() == pytest.approx(d_ref, rel=1e-9, abs=1e-12)
    best = int(np.argmin(rows[0]["distance"]))
    assert rows[0]["point_a"][best] @ ground.up - ground.height_m == pytest.approx(d_ref, abs=1e-12)
    np.testing.assert_allclose(rows[0]["normal"], np.tile([0.0, 0.0, -1.0], (len(rows[0]["normal"]), 1)))


def _one_link_scene(shape, environment=(), ground=True):
    from modan_usd.character.model import Character, Link

    character = Character("Probe", (Link("Body", "Body", -1, "free", np.eye(4)),), up_axis="Z")
    return build_scene(build_model(character), [shape], environment=environment, ground=ground)


def test_flat_face_on_the_ground_reports_its_corners():
    box = trimesh.creation.box(extents=[0.2, 0.1, 0.06])
    scene = _one_link_scene(make_shape(box.vertices, None, "convexHull", "box"))
    T = np.eye(4)
    T[2, 3] = 0.03 + 0.004
    contacts = query_placements(scene, T[None], 0.01)
    assert len(contacts) == 4 and np.allclose(contacts.distance, 0.004)
    np.testing.assert_allclose(np.sort(np.abs(contacts.point_a[:, :2]), axis=0), [[0.1, 0.05]] * 4)
    T[:3, :3] = Rotation.from_euler("x", 20, degrees=True).as_matrix()  # now only an edge is lowest
    assert len(query_placements(scene, T[None], 0.2)) == 2


def test_flat_faces_of_two_convex_bodies_report_the_patch():
    box = trimesh.creation.box(extents=[0.2, 0.2, 0.1])
    a = make_shape(box.vertices, None, "convexHull", "a")
    b = make_shape(box.vertices * [0.5, 0.5, 1.0], None, "convexHull", "b")
    rows = NarrowPhase(0.01).pair(a, transform(np.eye(3), np.zeros(3)), b, transform(np.eye(3), [0, 0, 0.103]))
    assert len(rows) == 5  # the closest pair, then the four corners of the smaller face
    np.testing.assert_allclose(np.sort(np.abs([r[0][:2] for r in rows[1:]]), axis=0), [[0.05, 0.05]] * 4, atol=1e-9)
    for point_a, point_b, normal, d, place in rows:
        assert d == pytest.approx(0.003) and place == 0
        np.testing.assert_allclose(normal, [0, 0, 1], atol=1e-9)
        assert point_a[2] == pytest.approx(0.05) and point_b[2] == pytest.approx(0.053)


def test_a_mesh_touched_in_two_places_reports_both():
    left = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    left.apply_translation([-0.15, 0, 0])
    right = left.copy()
    right.apply_translation([0.3, 0, 0])
    both = trimesh.util.concatenate([left, right])
    props = environment_body("/World/Steps", both.vertices, both.faces, "none")
    bar = trimesh.creation.capsule(height=0.5, radius=0.02, count=[10, 10])
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    scene = _one_link_scene(make_shape(bar.vertices, None, "convexHull", "bar"), [props], ground=False)
    T = np.eye(4)
    T[2, 3] = 0.05 + 0.02 + 0.005
    contacts = query_placements(scene, T[None], 0.01)
    assert sorted(contacts.place.tolist()) == [0, 1]
    np.testing.assert_allclose(contacts.distance, [0.005, 0.005], atol=1e-9)
    assert {np.sign(x) for x in contacts.point_b[:, 0]} == {-1.0, 1.0}
    closest = query_placements(scene, T[None], 0.01, options=QueryOptions(places="closest"))
    assert len(closest) == 1 and closest.distance[0] == pytest.approx(0.005)


# --- brute force over all triangle pairs ---------------------------------------------------------


def _segment_distance(p1, q1, p2, q2):
    """Vectorized distance between segments p1q1 and p2q2 (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = (d1 * d1).sum(-1), (d2 * d2).sum(-1), (d2 * r).sum(-1)
    c, b = (d1 * r).sum(-1), (d1 * d2).sum(-1)
    denom = a * e - b * b
    s = np.where(denom > 1e-18, np.clip((b * f - c * e) / np.where(denom > 1e-18, denom, 1), 0, 1), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    return np.linalg.norm(p1 + d1 * s[..., None] - (p2 + d2 * t[..., None]), axis=-1)


def _segment_hits_triangle(p, q, tri):
    """Vectorized Moller-Trumbore test of segments pq against triangles."""
    d = q - p
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    det = (e1 * h).sum(-1)
    ok = np.abs(det) > 1e-15
    inv = 1.0 / np.where(ok, det, 1.0)
    s = p - tri[:, 0]
    u = inv * (s * h).sum(-1)
    qv = np.cross(s, e1)
    v = inv * (d * qv).sum(-1)
    t = inv * (e2 * qv).sum(-1)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def _triangle_mesh_distance(A: np.ndarray, B: np.ndarray) -> float:
    """Smallest distance between two triangle sets (0 if any pair intersects), over all pairs."""
    i, j = np.meshgrid(np.arange(len(A)), np.arange(len(B)), indexing="ij")
    ta, tb = A[i.ravel()], B[j.ravel()]
    best = np.inf
    for k in range(3):
        for tri, other in ((tb, ta[:, k]), (ta, tb[:, k])):
            closest = trimesh.triangles.closest_point(tri, other)
            best = min(best, float(np.linalg.norm(closest - other, axis=1).min()))
    for k in range(3):
        for m in range(3):
            best = min(best, float(_segment_distance(ta[:, k], ta[:, (k + 1) % 3], tb[:, m], tb[:, (m + 1) % 3]).min()))
    for k in range(3):
        if _segment_hits_triangle(ta[:, k], ta[:, (k + 1) % 3], tb).any():
            return 0.0
        if _segment_hits_triangle(tb[:, k], tb[:, (k + 1) % 3], ta).any():
            return 0.0
    return best


def _inside(points: np.ndarray, hull: trimesh.Trimesh) -> bool:
    return bool((points @ hull.face_normals.T - (hull.face_normals * hull.triangles[:, 0]).sum(-1) <= 0).all(1).any())


@pytest.mark.parametrize("seed", [1, 9])
def test_full_body_pairs_equal_brute_force_over_triangle_pairs(seed):
    character = build_humanoid(54)
    kin = build_model(character)
    geometry = segment_geometry(character, sections=6)  # coarse capsules: 72 triangles each
    scene = build_scene(kin, link_shapes(character, geometry), ground=False, ignore_rest_contacts=False)
    rng = np.random.default_rng(seed)
    q = kin.neutral()
    for i, link in enumerate(character.links):  # a random pose: joints turned up to 115 degrees
        if link.joint_type == "spherical":
            iq = kin.idx_q[i]
            q[iq:iq + 4] = Rotation.from_rotvec(rng.uniform(-1, 1, 3) * 2.0 / np.sqrt(3)).as_quat()
        elif link.joint_type == "revolute":
            q[kin.idx_q[i]] = rng.uniform(link.limit_low_rad[0], link.limit_high_rad[0])
    threshold = 0.02
    contacts, _ = query_motion(scene, q, threshold)
    found = contacts.pairs_at(0)
    R, p = batch_link_frames(kin, q)
    world = [trimesh.Trimesh(g.points @ R[0, i].T + p[0, i], g.faces, process=False) for i, g in enumerate(geometry)]
    expected, distances = set(), {}
    for i, j in scene.self_pairs.tolist():
        A, B = world[i], world[j]
        reach = np.linalg.norm(A.vertices - A.vertices.mean(0), axis=1).max() + \
            np.linalg.norm(B.vertices - B.vertices.mean(0), axis=1).max()
        if np.linalg.norm(A.vertices.mean(0) - B.vertices.mean(0)) - reach > threshold:
            continue
        d = 0.0 if _inside(A.vertices, B) or _inside(B.vertices, A) else _triangle_mesh_distance(A.triangles,
                                                                                                B.triangles)
        assert abs(d - threshold) > 1e-6, "a pair sits on the threshold; pick another pose"
        if d < threshold:
            expected.add((character.links[i].name, character.links[j].name))
            distances[(i, j)] = d
    assert len(expected) >= 5
    assert found == expected
    for (i, j), d in distances.items():
        if d > 1e-4:
            rows = (contacts.body_a == i) & (contacts.body_b == j)
            assert contacts.distance[rows].min() == pytest.approx(d, rel=1e-6)


# --- whole motions --------------------------------------------------------------------------------


def test_work_grows_linearly_with_frames():
    kin = build_model(build_humanoid(54))
    scene = build_scene(kin)
    rng = np.random.default_rng(1)
    base = np.tile(kin.neutral(), (100, 1))
    base[:, 1] = 0.02 + 0.01 * np.sin(np.arange(100) / 7.0)
    for i, link in enumerate(kin.character.links):
        if link.joint_type == "spherical":
            iq = kin.idx_q[i]
            base[:, iq:iq + 4] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(100, 3))).as_quat()
    short, report_short = query_motion(scene, base, 0.01)
    start = time.perf_counter()
    long, report_long = query_motion(scene, np.tile(base, (10, 1)), 0.01)
    t_long = time.perf_counter() - start
    start = time.perf_counter()
    query_motion(scene, base, 0.01)
    t_short = time.perf_counter() - start
    assert len(long) == 10 * len(short) and report_long.narrow_calls == 10 * report_short.narrow_calls
    np.testing.assert_array_equal(long.count_per_frame(), np.tile(short.count_per_frame(), 10))
    assert t_long < 25 * t_short  # linear (10x) with generous room for a noisy machine


def test_bad_query_input():
    kin = build_model(build_humanoid(40))
    scene = build_scene(kin)
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(InputError, match="threshold"):
            query_motion(scene, kin.neutral(), bad)
    Q = np.tile(kin.neutral(), (3, 1))
    Q[1, 0] = np.nan
    with pytest.raises(InputError, match="frame 1 has non-finite"):
        query_motion(scene, Q, 0.01)
    with pytest.raises(InputError, match="places"):
        query_motion(scene, kin.neutral(), 0.01, options=QueryOptions(places="some"))
    # a zero chunk was a bare "range() arg 3 must not be zero"; the others were taken as given
    for bad, message in ((QueryOptions(chunk_frames=0), "chunk_frames 0 must be >= 1"),
                         (QueryOptions(max_points_per_pair=0), "max_points_per_pair 0 must be >= 1"),
                         (QueryOptions(patch_tolerance_m=np.nan), "patch_tolerance_m nan must be a finite")):
        with pytest.raises(InputError, match=message):
            query_motion(scene, kin.neutral(), 0.01, options=bad)
        with pytest.raises(InputError, match=message):
            query_placements(scene, np.tile(np.eye(4), (len(kin.character.links), 1, 1)), 0.01, options=bad)
    T = np.tile(np.eye(4), (len(kin.character.links), 1, 1))
    T[0, 0, 3] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        query_placements(scene, T, 0.01)
    with pytest.raises(InputError, match="link 'Tail' does not exist"):
        build_scene(kin, ignore=[("Tail", "Hips")])


def test_ignore_list_and_rest_contacts():
    character = build_humanoid(54)
    kin = build_model(character)
    every = build_scene(kin, ignore_rest_contacts=False)
    fewer = build_scene(kin, ignore=[("LeftHand", "RightHand")])
    n = len(character.links)
    assert len(every.self_pairs) == n * (n - 1) // 2 - (n - 1)  # all pairs but the joined ones
    assert ("LeftHand", "RightHand") in fewer.ignored
    assert [i for i, j in fewer.self_pairs.tolist() if {i, j} == {8, 12}] == []
