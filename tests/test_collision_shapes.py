"""Collision shapes: mesh checks, hulls, BVHs, the cache, skinned splits and batched link placements."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.errors import InputError
from modan_usd.solvers.collision.kinematics import batch_link_placements, check_configurations
from modan_usd.solvers.collision.link_geometry import (
    dominant_joints,
    link_shapes,
    segment_geometry,
    split_by_dominant_joint,
)
from modan_usd.solvers.collision.mesh_checks import check_triangles, fan_triangulate, solid_points
from modan_usd.solvers.collision.shapes import cache_size, edge_adjacency, make_shape


def test_fan_triangulation_of_quads_and_pentagons():
    tris = fan_triangulate(np.array([4, 5]), np.arange(9), "/M")
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]]


@pytest.mark.parametrize(("counts", "indices", "fragment"), [
    ([], [], "has no faces"),
    ([2], [0, 1], "face with 2 vertices"),
    ([3], [0, 1], "sum to 3"),
])
def test_bad_polygons_name_the_prim(counts, indices, fragment):
    with pytest.raises(InputError, match=fragment) as info:
        fan_triangulate(np.array(counts), np.array(indices), "/World/Prop")
    assert "/World/Prop" in str(info.value)


def test_degenerate_triangles_are_refused_with_the_prim_path():
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], dtype=float)
    with pytest.raises(InputError, match="'/World/Bad' has 1 degenerate triangles"):
        check_triangles(points, np.array([[0, 1, 2], [0, 1, 3]]), "/World/Bad")
    with pytest.raises(InputError, match="degenerate"):
        check_triangles(points, np.array([[0, 1, 2], [2, 2, 1]]), "/World/Bad")
    with pytest.raises(InputError, match="non-finite"):
        check_triangles(points * np.nan, np.array([[0, 1, 2]]), "/World/Bad")
    with pytest.raises(InputError, match="outside"):
        check_triangles(points, np.array([[0, 1, 7]]), "/World/Bad")


def test_convex_hull_and_bvh_shapes():
    box = trimesh.creation.box(extents=[0.2, 0.4, 0.6])
    hull = make_shape(box.vertices, None, "convexHull", "box hull")
    mesh = make_shape(box.vertices, box.faces, "none", "box mesh")
    assert hull.is_convex and not mesh.is_convex
    assert hull.geometry.num_points == 8 and mesh.geometry.num_tris == 12
    np.testing.assert_allclose(np.sort(2 * hull.obb_half), [0.2, 0.4, 0.6], atol=1e-9)
    assert mesh.face_adjacency.shape == (12, 12) and (mesh.face_adjacency.sum(axis=1) == 3).all()
    with pytest.raises(InputError, match="valid: convexHull, none"):
        make_shape(box.vertices, box.faces, "convexDecomposition", "x")


def test_shapes_are_cached_by_content():
    box = trimesh.creation.box(extents=[0.1, 0.2, 0.3])
    a = make_shape(box.vertices, box.faces, "none", "cached box")
    n = cache_size()
    assert make_shape(box.vertices.copy(), box.faces.copy(), "none", "cached box") is a
    assert cache_size() == n
    assert make_shape(box.vertices * 2, box.faces, "none", "cached box") is not a


def test_flat_points_become_a_thin_slab():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    slab = solid_points(square, where="/Floor")
    assert np.ptp(slab[:, 2]) == pytest.approx(2e-3)
    shape = make_shape(square, None, "convexHull", "/Floor")
    assert shape.is_convex and shape.geometry.num_points == 8
    with pytest.raises(InputError, match="one place"):
        solid_points(np.zeros((5, 3)), where="/P")


def test_edge_adjacency_welds_split_vertices():
    box = trimesh.creation.box()
    split = box.vertices[box.faces].reshape(-1, 3)  # every triangle with its own three vertices
    faces = np.arange(len(split)).reshape(-1, 3)
    assert (edge_adjacency(split, faces) != edge_adjacency(box.vertices, box.faces)).nnz == 0


def test_split_by_dominant_joint_moves_points_into_link_frames():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, 3] = [0.0, 1.0, 0.0]
    T[1, :3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    points = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 1.1, 0], [0.1, 1.0, 0], [0, 1, 0.1]], dtype=float)
    weights = np.array([[0.9, 0.1]] * 3 + [[0.2, 0.8]] * 3)
    indices = np.tile([0, 1], (6, 1))
    dominant = dominant_joints(indices, weights)
    assert dominant.tolist() == [0, 0, 0, 1, 1, 1]
    parts = split_by_dominant_joint(points, np.array([[0, 1, 2], [3, 4, 5], [2, 3, 4]]), dominant, T, "/Skin")
    np.testing.assert_allclose(parts[1].points[0], [0.1, 0.0, 0.0], atol=1e-12)  # (0, 1.1, 0) seen from link 1
    assert parts[0].faces.tolist() == [[0, 1, 2]] and parts[1].faces.tolist() == [[0, 1, 2]]
    assert parts[1].sources == ("/Skin",)


def test_link_shapes_follow_overrides():
    character = build_humanoid(40)
    shapes = link_shapes(character, approximations={"Hips": "none"})
    assert not shapes[0].is_convex and all(s.is_convex for s in shapes[1:])
    with pytest.raises(InputError, match="link 'Nope' does not exist"):
        link_shapes(character, approximations={"Nope": "none"})
    geometry = segment_geometry(character)
    geometry[3] = None
    assert link_shapes(character, geometry)[3] is None


@pytest.mark.parametrize("dof", [40, 48, 54])
@pytest.mark.parametrize("rotated_rest", [False, True])
def test_batched_placements_match_pinocchio(dof, rotated_rest):
    character = build_humanoid(dof)
    if rotated_rest:
        links = []
        for i, link in enumerate(character.links):
            T = link.T_parent_joint.copy()
            T[:3, :3] = Rotation.random(random_state=i).as_matrix()
            links.append(link.with_(T_parent_joint=T))
        character = character.with_links(links)
    kin = build_model(character)
    rng = np.random.default_rng(dof)
    Q = np.array([pin.randomConfiguration(kin.model, -np.ones(kin.nq), np.ones(kin.nq)) for _ in range(12)])
    Q[:, 3:7] = Rotation.random(12, random_state=int(rng.integers(1000))).as_quat()
    reference = np.stack([link_placements(kin, q) for q in Q])
    np.testing.assert_allclose(batch_link_placements(kin, Q), reference, atol=1e-12)


def test_non_finite_configurations_name_the_time():
    kin = build_model(build_humanoid(40))
    Q = np.tile(kin.neutral(), (4, 1))
    Q[2, 5] = np.nan
    with pytest.raises(InputError, match="time 12"):
        check_configurations(kin, Q, np.array([10.0, 11.0, 12.0, 13.0]))
    with pytest.raises(InputError, match="columns"):
        check_configurations(kin, Q[:, :5])
