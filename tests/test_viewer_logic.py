"""The viewer's logic without a window: picking, camera maths, time, drag-to-IK, recording into a layer."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from test_render_support import humanoid_stage, save

pytest.importorskip("moderngl")

from modan_usd_viewer import picking  # noqa: E402
from modan_usd_viewer.camera import project  # noqa: E402
from modan_usd_viewer.recording import RecordingSession, write_times  # noqa: E402
from modan_usd_viewer.state import (  # noqa: E402
    Document,
    OrbitCamera,
    PoseDrag,
    ViewerState,
    advance_time,
    default_layer_path,
    link_attribute_rows,
    pixel_ray,
    point_on_view_plane,
    step_frame,
)

FEET = ("LeftFoot", "RightFoot")


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=24)
    return save(stage, tmp_path_factory.mktemp("view") / "walk.usda")


# ----------------------------------------------------------------- picking


def test_ids_round_trip_and_background_is_none():
    assert picking.decode(0) is None
    for s, j in [(0, 0), (0, 20), (2, 4095)]:
        assert picking.decode(picking.encode(s, j)) == (s, j)


def test_pick_exact_pixel_nearest_within_radius_and_outside():
    ids = np.zeros((10, 12), dtype=np.uint32)
    ids[2, 3] = 7
    ids[8, 8] = 9
    assert picking.pick(ids, 3.5, 2.5) == 7
    assert picking.pick(ids, 5.2, 2.9) == 0  # no radius: background
    assert picking.pick(ids, 5.2, 2.9, radius=2) == 7
    assert picking.pick(ids, 7.0, 7.0, radius=2) == 9
    assert picking.pick(ids, -1, 2) == 0 and picking.pick(ids, 3, 10) == 0


def test_vertex_ids_take_the_dominant_joint():
    joints = np.array([[0, 1, 5, 5], [2, 1, 5, 5], [5, 5, 5, 5]])
    weights = np.array([[0.3, 0.7, 0, 0], [0.9, 0.1, 0, 0], [0, 0, 0, 0.0]])
    ids = picking.vertex_ids(1, joints, weights, identity=5)
    assert [picking.decode(int(i)) for i in ids] == [(1, 1), (1, 2), None]
    assert not picking.vertex_ids(-1, joints, weights, identity=5).any()


def test_offscreen_id_buffer_picks_the_link_drawn_there(walk):
    from modan_usd_viewer.renderer import RendererUnavailableError, create_context
    from modan_usd_viewer.viewport import EditableScene, Viewport

    try:
        ctx = create_context()
    except RendererUnavailableError as exc:
        pytest.skip(str(exc))
    doc = Document(walk)
    scene = EditableScene.from_render_data(doc.render_data)
    vp = Viewport(ctx, 320, 240)
    cam = OrbitCamera(up_axis=scene.up_axis)
    cam.frame(*scene.bounds(np.array([0.0])), 320 / 240)
    vp.draw(scene, cam.camera(320 / 240), 0.0)
    ids = np.frombuffer(vp.id_fbo.read(components=1, dtype="u4"), dtype=np.uint32).reshape(240, 320)
    assert ids[0, 0] == 0 and ids[-1, -1] == 0  # the background pass, not garbage
    joint = scene.tracks[0].names.index("RightHand")
    rows, cols = np.nonzero(ids == picking.encode(0, joint))
    assert rows.size > 3
    k = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
    assert vp.pick(cols[k] + 0.5, rows[k] + 0.5) == picking.encode(0, joint)
    vp.release()
    ctx.release()


# ----------------------------------------------------------------- camera


def test_orbit_keeps_the_target_and_distance_and_a_full_turn_returns():
    cam = OrbitCamera(target=np.array([0.1, 0.9, 0.0]), distance_m=3.0)
    eye0 = cam.eye.copy()
    cam.orbit(100, 30)
    assert np.linalg.norm(cam.eye - cam.target) == pytest.approx(3.0)
    assert not np.allclose(cam.eye, eye0)
    cam.orbit(-100, -30)
    np.testing.assert_allclose(cam.eye, eye0, atol=1e-9)
    cam.orbit(360 / 0.4, 0)
    np.testing.assert_allclose(cam.eye, eye0, atol=1e-9)
    cam.orbit(0, 1e4)
    assert cam.elevation_deg == 89.0  # never flips over the pole


def test_pan_moves_the_target_across_the_view_and_zoom_the_distance():
    cam = OrbitCamera(distance_m=4.0)
    back = cam.back.copy()
    cam.pan(50, -20, 600)
    assert np.linalg.norm(cam.target) > 0 and abs(cam.target @ back) < 1e-9
    cam.zoom(2)
    assert cam.distance_m == pytest.approx(4.0 / 1.15 ** 2)


def test_pixel_ray_and_view_plane_invert_the_projection():
    cam = OrbitCamera(target=np.array([0.0, 1.0, 0.0]), distance_m=3.0).camera(4 / 3)
    p = np.array([0.2, 1.3, -0.1])
    x, y, _ = project(cam, p[None], 640, 480)[0]
    origin, direction = pixel_ray(cam, 640, 480, x, y)
    assert np.linalg.norm(np.cross(p - origin, direction)) < 1e-9
    np.testing.assert_allclose(point_on_view_plane(cam, 640, 480, x, y, p), p, atol=1e-9)


def test_time_advances_loops_stops_and_steps():
    assert advance_time(10.0, 0.5, 24, 0, 23, True) == (22.0, True)
    t, playing = advance_time(22.0, 0.5, 24, 0, 23, True)
    assert playing and t == pytest.approx(11.0)
    assert advance_time(22.0, 0.5, 24, 0, 23, False) == (23.0, False)
    assert step_frame(3.4, 1, 0, 23) == 4 and step_frame(3.4, -1, 0, 23) == 3 and step_frame(23, 1, 0, 23) == 23


def test_state_toggles_pins():
    s = ViewerState()
    s.toggle_pin("LeftFoot")
    s.toggle_pin(None)
    assert s.pins == {"LeftFoot"}
    s.toggle_pin("LeftFoot")
    assert not s.pins


# ----------------------------------------------------------------- document, drag, recording


def test_document_reads_the_character_and_base_motion(walk):
    doc = Document(walk)
    assert doc.layer_path == default_layer_path(walk) and doc.layer_path.name == "walk_recording.usda"
    assert doc.kin is not None and doc.base_Q.shape == (24, doc.kin.nq) and doc.fps == 24.0
    rows = dict(link_attribute_rows(doc.link("RightHand")))
    assert rows["mass"].endswith(" kg") and rows["max torque"].endswith(" N m") and "limit x" in rows


def test_drag_step_holds_pins_and_moves_the_hand(walk):
    doc = Document(walk)
    q0 = doc.base_q(5)
    drag = PoseDrag(doc.kin, q0, "RightHand", FEET)
    for k in range(1, 11):
        q = drag.move(drag.start_m + k * np.array([0.0, 0.012, 0.01]))
    feet = [doc.link_names.index(f) for f in FEET]
    hand = doc.link_names.index("RightHand")
    p0, p = doc.link_positions(q0), doc.link_positions(q)
    assert np.abs(p[feet] - p0[feet]).max() < 1e-4
    assert np.linalg.norm(p[hand] - drag.start_m - np.array([0.0, 0.12, 0.1])) < 1e-3


def test_recording_session_merges_spans_over_the_base_and_undoes():
    base = np.arange(10.0)[:, None] * np.ones((1, 2))
    rec = RecordingSession(np.arange(10.0), base)
    rec.begin("a")
    for t in (2.2, 2.9, 3.1, 4.0):
        rec.add(t, np.full(2, 100 + t))
    assert rec.q_at(3)[0] == pytest.approx(103.1)  # the open span shows
    span = rec.end()
    assert list(span.times) == [2.0, 3.0, 4.0]
    rec.begin("b")
    rec.add(4.0, np.full(2, -1.0))
    rec.end()
    _, Q = rec.merged()
    assert Q[4, 0] == -1 and Q[3, 0] == pytest.approx(103.1) and Q[5, 0] == 5
    assert rec.undo().label == "b" and rec.q_at(4)[0] == 104
    assert rec.redo().label == "b" and rec.q_at(4)[0] == -1
    rec.begin()
    assert rec.end() is None and len(rec.spans) == 2


def test_recording_into_the_layer_keeps_the_base_layer_and_pins(walk, tmp_path):
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage

    before = sha(walk)
    layer = tmp_path / "rec.usda"
    doc = Document(walk, layer)
    drag = PoseDrag(doc.kin, doc.base_q(3), "RightHand", FEET)
    rec = doc.recording
    rec.begin("RightHand")
    for t in np.arange(3.0, 9.0, 0.5):  # a playback at 12 drawn frames per 6 time codes
        rec.add(t, drag.solve_over(doc.base_q(t), np.array([0.0, 0.15, 0.1]) * (t - 2) / 6))
    span = rec.end()
    assert list(span.times) == [3, 4, 5, 6, 7, 8]  # 8.5 is a tie: the earlier frame
    write_times(doc.edit_stage, doc.kin, rec, span.times)
    doc.save()
    assert sha(walk) == before and layer.exists()

    frames = doc.frames
    _, Q = read_motion(open_stage(layer), doc.kin, frames)
    recorded = np.isin(frames, span.times)
    np.testing.assert_allclose(Q[~recorded], doc.base_Q[~recorded], atol=1e-5)
    assert np.abs(Q[recorded] - doc.base_Q[recorded]).max() > 1e-2
    feet = [doc.link_names.index(f) for f in FEET]
    for i in np.flatnonzero(recorded):
        assert np.abs(doc.link_positions(Q[i])[feet] - doc.link_positions(doc.base_Q[i])[feet]).max() < 1e-4

    undone = rec.undo()
    write_times(doc.edit_stage, doc.kin, rec, undone.times)
    doc.save()
    _, Q = read_motion(open_stage(layer), doc.kin, frames)
    np.testing.assert_allclose(Q, doc.base_Q, atol=1e-5)
    assert sha(walk) == before
