"""Camera and pose maths of the viewer, without GL: checked against Gf.Frustum and known answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pxr import Gf, UsdGeom
from scipy.spatial.transform import Rotation

from modan_usd.usd.render_io import read_camera, usd_camera_matrices
from modan_usd.usd.stage_io import new_stage

camera = pytest.importorskip("modan_usd_viewer.camera")
from modan_usd_viewer import pose  # noqa: E402
from modan_usd_viewer.camera import (  # noqa: E402
    Camera,
    conform_window,
    frame_bounds,
    look_at,
    project,
    projection_matrix,
    usd_camera_at,
    view_matrix,
)


def test_look_at_is_a_rigid_frame_looking_down_minus_z():
    T = look_at([1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0])
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    forward = -R[:, 2]
    assert np.allclose(forward, -np.array([1.0, 1.0, 3.0]) / np.sqrt(11.0))
    assert np.allclose(view_matrix(Camera(T, np.array([-1, 1, -1, 1.0]))) @ T, np.eye(4))


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("aspect", [16 / 9, 1.0, 0.5])
def test_projection_equals_gf_frustum_conformed(projection, aspect):
    stage = new_stage()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0.3, 1.2, 4.0))
    cam.AddRotateXYZOp().Set(Gf.Vec3f(-10.0, 20.0, 5.0))
    cam.CreateProjectionAttr(projection)
    cam.CreateFocalLengthAttr(28.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateHorizontalApertureOffsetAttr(1.5)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 50.0))
    data = read_camera(stage, "/Cam", np.array([0.0]))
    ours = usd_camera_at(data, 0.0).conformed(aspect)
    view, proj = usd_camera_matrices(stage, "/Cam", 0.0, aspect)
    assert np.allclose(view_matrix(ours), view, atol=1e-9)
    assert np.allclose(projection_matrix(ours), proj, atol=1e-9)


def test_conform_keeps_the_window_inside_and_takes_the_aspect():
    w = np.array([-1.0, 2.0, -0.5, 0.5])
    for aspect in (0.3, 1.0, 3.0, 10.0):
        c = conform_window(w, aspect)
        assert np.isclose((c[1] - c[0]) / (c[3] - c[2]), aspect)
        assert c[0] <= w[0] and c[1] >= w[1] and c[2] <= w[2] and c[3] >= w[3]
        assert np.isclose(c[0] + c[1], w[0] + w[1]) and np.isclose(c[2] + c[3], w[2] + w[3])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=3, max_size=3), st.lists(st.floats(0.05, 4), min_size=3, max_size=3),
       st.floats(-180, 180), st.floats(-60, 60), st.sampled_from(["Y", "Z"]), st.floats(0.5, 2.5))
def test_default_framing_fits_every_corner_tightly(centre, extent, azimuth, elevation, up, aspect):
    lo, hi = np.array(centre) - np.array(extent), np.array(centre) + np.array(extent)
    cam = frame_bounds(lo, hi, up_axis=up, aspect=aspect, azimuth_deg=azimuth, elevation_deg=elevation)
    W, H = 400, int(round(400 / aspect))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    px = project(cam.conformed(W / H), corners, W, H)
    assert (px[:, 0] >= -1e-6).all() and (px[:, 0] <= W + 1e-6).all()
    assert (px[:, 1] >= -1e-6).all() and (px[:, 1] <= H + 1e-6).all()
    assert (np.abs(px[:, 2]) < 1).all()  # between the clipping planes
    margin = min(px[:, 0].min(), W - px[:, 0].max(), px[:, 1].min(), H - px[:, 1].max())
    assert margin < 0.1 * max(W, H)  # tight: the box touches the margin somewhere
    up_vec = np.eye(3)[1 if up == "Y" else 2]
    assert cam.T_world_cam[:3, 1] @ up_vec > 0  # the image's up is the stage's up


def test_project_puts_the_target_in_the_centre():
    cam = frame_bounds(np.zeros(3), np.ones(3), aspect=2.0)
    x, y, _ = project(cam, np.array([0.5, 0.5, 0.5]), 200, 100)
    assert np.isclose(x, 100) and np.isclose(y, 50)


def test_trs_round_trip_and_slerp():
    rng = np.random.default_rng(1)
    q = Rotation.random(20, random_state=2).as_quat()
    t, s = rng.normal(size=(20, 3)), rng.uniform(0.2, 3, size=(20, 3))
    t2, q2, s2 = pose.decompose_trs(pose.compose_trs(t, q, s))
    assert np.allclose(t2, t) and np.allclose(s2, s)
    assert np.allclose(np.abs(np.sum(q2 * q, axis=1)), 1.0)
    mid = pose.slerp(q[:1], -q[1:2], 0.5)  # shortest path whatever the sign
    angle = (Rotation.from_quat(q[0]).inv() * Rotation.from_quat(q[1])).magnitude()
    assert np.isclose((Rotation.from_quat(q[0]).inv() * Rotation.from_quat(mid[0])).magnitude(), angle / 2)
    assert pose.bracket(np.array([0.0, 1.0, 3.0]), 2.0) == (1, 2, 0.5)
    assert pose.bracket(np.array([0.0, 1.0]), -5.0) == (0, 0, 0.0)


def test_linear_blend_skinning_with_known_answers():
    palette = np.stack([np.eye(4), np.eye(4)])
    palette[1, :3, 3] = [2.0, 0.0, 0.0]
    points = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    idx = np.array([[0, 1], [1, -1]])
    w = np.array([[0.5, 0.5], [0.25, 0.75]])
    out = pose.skin_points(points, idx, w, palette)
    assert np.allclose(out, [[1.0, 0.0, 0.0], [1.5, 1.0, 1.0]])  # -1 is the identity


def test_forward_kinematics_composes_parents_first():
    local = np.stack([np.eye(4)] * 3)
    local[0, :3, 3], local[1, :3, 3], local[2, :3, 3] = [1, 0, 0], [0, 1, 0], [0, 0, 1]
    local[1, :3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    world = pose.forward_kinematics(np.array([-1, 0, 1]), local)
    assert np.allclose(world[2, :3, 3], [1.0, 1.0, 1.0])
    assert camera.FRONT_VECTORS["Y"] @ camera.UP_VECTORS["Y"] == 0
