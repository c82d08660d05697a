"""The gizmo's logic without a window: ImGuizmo matrices, exact targets and gizmo drags through the drag IK."""

from __future__ import annotations

import numpy as np
import pytest
from test_render_support import humanoid_stage, save

pytest.importorskip("moderngl")
pytest.importorskip("imgui_bundle")

from modan_usd_viewer.gizmo import (  # noqa: E402
    column_major,
    euler_xyz_deg,
    from_column_major,
    placement,
    rotation_of_euler_deg,
    target_of,
)
from modan_usd_viewer.state import Document  # noqa: E402

FEET = ("LeftFoot", "RightFoot")


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=24)
    return save(stage, tmp_path_factory.mktemp("gizmo") / "walk.usda")


def test_matrices_round_trip_in_imguizmo_order_and_targets_are_rigid():
    from imgui_bundle import imguizmo

    R = rotation_of_euler_deg([10.0, -20.0, 35.0])
    T = placement(np.array([0.1, 1.2, -0.3]), R)
    values = column_major(T)
    assert values[12:15] == pytest.approx([0.1, 1.2, -0.3])  # translation in the last column, OpenGL order
    np.testing.assert_allclose(from_column_major(imguizmo.im_guizmo.Matrix16(values).values), T, atol=1e-6)
    np.testing.assert_allclose(euler_xyz_deg(R), [10.0, -20.0, 35.0], atol=1e-9)
    scaled = T.copy()
    scaled[:3, :3] *= 1.3
    p, R2 = target_of(scaled)
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(p, T[:3, 3])


def _app(walk, tmp_path):
    from modan_usd_viewer.app import App

    app = App(Document(walk, tmp_path / "g.usda"))
    app.state.pins.update(FEET)
    return app


def _placement(app, link, q=None):
    from modan_usd.character.pinocchio_model import link_placements

    q = app.doc.current_q(app.state.time) if q is None else q
    return link_placements(app.doc.kin, q)[app.doc.link_names.index(link)]


def test_an_exact_target_moves_the_link_there_with_the_pins_held(walk, tmp_path):
    app = _app(walk, tmp_path)
    app.state.time = 4.0
    start = _placement(app, "RightHand")
    feet0 = [_placement(app, f)[:3, 3] for f in FEET]
    target = start[:3, 3] + np.array([0.05, 0.12, 0.04])
    assert app.gizmo.move_link_to("RightHand", target)
    now = _placement(app, "RightHand")
    assert np.linalg.norm(now[:3, 3] - target) < 1e-4 and "mm away" in app.state.status
    for foot, p0 in zip(FEET, feet0, strict=True):
        assert np.abs(_placement(app, foot)[:3, 3] - p0).max() < 1e-4
    assert app.doc.dirty and len(app.doc.recording.spans) == 1  # one undoable span, like a mouse drag
    app.undo()
    np.testing.assert_allclose(_placement(app, "RightHand"), start, atol=1e-6)


def test_an_exact_orientation_and_a_rotate_gizmo_drag(walk, tmp_path):
    app = _app(walk, tmp_path)
    start = _placement(app, "RightHand")
    angles = euler_xyz_deg(start[:3, :3]) + np.array([0.0, 25.0, 0.0])
    assert app.gizmo.move_link_to("RightHand", start[:3, 3], angles)
    now = _placement(app, "RightHand")
    R_target = rotation_of_euler_deg(angles)
    assert np.degrees(np.arccos(np.clip((np.trace(R_target.T @ now[:3, :3]) - 1) / 2, -1, 1))) < 0.5
    assert np.linalg.norm(now[:3, 3] - start[:3, 3]) < 1e-3

    gz = app.gizmo  # a held rotate gizmo: begin, a few moves, release
    gz.set_mode("rotate")
    assert gz.begin("LeftHand") and app.drag_source == "gizmo" and app.drag.orient
    M = gz.matrix.copy()
    for k in range(1, 6):
        step = M.copy()
        step[:3, :3] = rotation_of_euler_deg([0.0, 0.0, 6.0 * k]) @ M[:3, :3]
        gz.move(step)
    gz.end()
    assert app.drag is None and gz.matrix is None and len(app.doc.recording.spans) == 2
    R = _placement(app, "LeftHand")[:3, :3]
    turned = np.degrees(np.arccos(np.clip((np.trace(M[:3, :3].T @ R) - 1) / 2, -1, 1)))
    assert 25.0 < turned < 35.0


def test_bad_targets_and_modes_are_refused(walk, tmp_path):
    app = _app(walk, tmp_path)
    for link, target, rot in (
        ("RightHand", [0.0, np.nan, 0.0], None),
        ("RightHand", [1.0, 2.0], None),
        ("Tail", [0.0, 1.0, 0.0], None),
        ("RightHand", [0.0, 1.0, 0.0], ["a", 1, 2]),
    ):
        assert not app.gizmo.move_link_to(link, target, rot)
        assert app.state.status.startswith("refused")
    assert not app.doc.dirty and not app.doc.recording.spans
    with pytest.raises(ValueError, match="valid: off, translate, rotate"):
        app.gizmo.set_mode("scale")
    app.gizmo.cycle()
    assert app.gizmo.mode == "translate"


def test_gizmo_snap_steps_follow_the_mode_and_bad_steps_are_refused(walk, tmp_path):
    app = _app(walk, tmp_path)
    gz = app.gizmo
    assert gz.snap_step() is None  # off by default
    assert gz.set_snap(True, 0.05, 10.0)
    assert gz.snap_step() is None  # no gizmo shown
    gz.set_mode("translate")
    assert gz.snap_step() == [0.05, 0.05, 0.05]
    gz.set_mode("rotate")
    assert gz.snap_step() == [10.0, 10.0, 10.0]
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        assert not gz.set_snap(True, bad) and app.state.status.startswith("refused")
        assert not gz.set_snap(True, None, bad)
    assert (gz.snap_m, gz.snap_deg) == (0.05, 10.0)
    assert gz.set_snap(False) and gz.snap_step() is None

