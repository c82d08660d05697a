"""A real non-convex body: the MakeHuman mesh (13,380 vertices) as environment for a moving hand."""

from __future__ import annotations

import coal
import numpy as np
import pytest
import trimesh
from conftest import shared_file
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.model import Character, Link
from modan_usd.character.pinocchio_model import build_model
from modan_usd.solvers.collision.link_geometry import link_shapes
from modan_usd.solvers.collision.narrowphase import transform
from modan_usd.solvers.collision.query import QueryOptions, query_placements
from modan_usd.solvers.collision.scene import build_scene, environment_body

THRESHOLD = 0.012


@pytest.fixture(scope="module")
def body():
    mesh = trimesh.load(shared_file("mesh/makehuman_body.obj"), force="mesh", process=False)
    assert len(mesh.vertices) == 13380
    return mesh


@pytest.fixture(scope="module")
def hand_scene(body):
    hand = link_shapes(build_humanoid(54))[8]  # the builder's LeftHand capsule, in its joint frame
    character = Character("Probe", (Link("LeftHand", "LeftHand", -1, "free", np.eye(4)),))
    env = environment_body("/World/Body", body.vertices, body.faces, "none")
    return build_scene(build_model(character), [hand], environment=[env], ground=False), hand


def _path(body: trimesh.Trimesh, hand, n: int = 16) -> np.ndarray:
    """Hand placements sliding over the belly and chest, 2 to 9 mm off the skin, turning as they go."""
    v, normals = body.vertices, body.vertex_normals
    front = np.flatnonzero((np.abs(v[:, 0]) < 0.04) & (v[:, 1] > -0.05) & (v[:, 1] < 0.45) & (normals[:, 2] > 0.8))
    front = front[np.argsort(v[front, 1])]
    picks = front[np.linspace(0, len(front) - 1, n).astype(int)]
    out = np.tile(np.eye(4), (n, 1, 1))
    for k, i in enumerate(picks):
        # the capsule's long axis (x in its joint frame) stays across the skin, turning about the skin normal
        R = Rotation.from_euler("zx", [25.0 * k, 8.0 * np.sin(k)], degrees=True).as_matrix()
        lowest = (hand.vertices @ R.T) @ normals[i]
        gap = 0.002 + 0.007 * (k % 4) / 3
        out[k, :3, :3] = R
        out[k, :3, 3] = v[i] + normals[i] * gap - (hand.vertices[np.argmin(lowest)] @ R.T)
    return out


def test_hand_sliding_over_the_body_reports_the_true_closest_points(body, hand_scene):
    scene, hand = hand_scene
    path = _path(body, hand)
    contacts = query_placements(scene, path[:, None], THRESHOLD)
    bvh = scene.environment[0].shape.geometry
    near_frames = 0
    for f, T in enumerate(path):
        sub = contacts.at_frame(f)
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        d_coal = coal.distance(hand.geometry, transform(T[:3, :3], T[:3, 3]), bvh, coal.Transform3s(), request, result)
        if d_coal >= THRESHOLD:
            assert len(sub) == 0
            continue
        k = int(np.argmin(sub.distance))
        if sub.distance[k] <= 0:  # grazing a fold of the skin: no clearance to compare
            continue
        near_frames += 1
        point_a, point_b, d = sub.point_a[k], sub.point_b[k], sub.distance[k]
        assert d == pytest.approx(d_coal, rel=1e-6)  # coal's own full-mesh distance
        # trimesh, independently: the body's closest surface point to point_a is point_b
        closest = trimesh.triangles.closest_point(body.triangles, np.repeat(point_a[None], len(body.faces), 0))
        dist = np.linalg.norm(closest - point_a, axis=1)
        assert dist.min() == pytest.approx(d, rel=1e-6)
        np.testing.assert_allclose(closest[np.argmin(dist)], point_b, atol=1e-7)
        # and no vertex of the hand is closer to the body than the reported distance
        hull = hand.vertices @ T[:3, :3].T + T[:3, 3]
        near = np.flatnonzero(np.linalg.norm(body.triangles_center - hull.mean(0), axis=1) < 0.2)
        tris = body.triangles[near]
        for vertex in hull:
            c = trimesh.triangles.closest_point(tris, np.repeat(vertex[None], len(tris), 0))
            assert np.linalg.norm(c - vertex, axis=1).min() >= d - 1e-9
        assert sub.normal[k] == pytest.approx((point_b - point_a) / d, abs=1e-6)
    assert near_frames >= 10


def test_closest_only_mode_agrees_with_every_place_mode(body, hand_scene):
    scene, hand = hand_scene
    path = _path(body, hand)
    every = query_placements(scene, path[:, None], THRESHOLD)
    closest = query_placements(scene, path[:, None], THRESHOLD, options=QueryOptions(places="closest"))
    assert set(closest.frame.tolist()) == set(every.frame.tolist())
    np.testing.assert_allclose(closest.distance, every.min_distance_per_frame()[closest.frame], rtol=1e-6)
    assert (every.count_per_frame() >= closest.count_per_frame()).all()
