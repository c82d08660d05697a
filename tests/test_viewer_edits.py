"""Viewer edits without a window: moving keys, pin levels and importances."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from motions import vertical_jump

from modan_usd import build_humanoid, build_model
from modan_usd.errors import InputError
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.pose_io import write_poses
from modan_usd.usd.stage_io import new_stage, open_stage, save_stage_as

pytest.importorskip("moderngl")

from modan_usd_viewer.state import Document  # noqa: E402


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def jump_keys(tmp_path_factory):
    kin = build_model(build_humanoid(54))
    keys = vertical_jump().keyframes()
    stage = new_stage()
    write_character(stage, kin.character)
    write_poses(stage, kin, keys.times_s * 30.0, keys.Q, key=True)
    return save_stage_as(stage, tmp_path_factory.mktemp("keys") / "jump_keys.usda")


def test_a_moved_key_takes_its_sample_along(jump_keys, tmp_path):
    from modan_usd.usd.motion_io import read_motion, sample_times

    before = sha(jump_keys)
    layer = tmp_path / "moved.usda"
    doc = Document(jump_keys, layer)
    keys = doc.key_times()
    k0, k1 = float(keys[1]), float(keys[1]) + 2.0
    assert k1 < keys[2]
    _, q_key = read_motion(doc.edit_stage, doc.kin, np.array([k0]))
    assert doc.move_key(k0 + 0.3, k1 - 0.2) == (k0, k1)  # snapped to whole frames
    new_keys = doc.key_times()
    assert k1 in new_keys and k0 not in new_keys and new_keys.size == keys.size
    times = sample_times(doc.edit_stage)
    assert k1 in times and k0 not in times
    _, q_moved = read_motion(doc.edit_stage, doc.kin, np.array([k1]))
    np.testing.assert_allclose(q_moved, q_key, atol=1e-5)
    np.testing.assert_allclose(doc.base_q(k1), q_key[0], atol=1e-5)  # the base motion is read again
    doc.save()
    assert list(Document(jump_keys, layer).key_times()) == list(new_keys)
    assert sample_times(open_stage(jump_keys)).size == keys.size and sha(jump_keys) == before


def test_bad_key_moves_are_refused_and_change_nothing(jump_keys, tmp_path):
    doc = Document(jump_keys, tmp_path / "refused.usda")
    keys = doc.key_times()
    before = doc.edit_stage.GetRootLayer().ExportToString()
    for from_t, to_t, words in (
        (keys[1], keys[2], "already a key"),
        (keys[1] + 1, keys[1] + 2, "no key at"),
        (keys[1], doc.end + 50, "range"),
    ):
        with pytest.raises(InputError, match=words):
            doc.move_key(from_t, to_t) if words != "range" else _raw_move(doc, from_t, to_t)
    assert doc.edit_stage.GetRootLayer().ExportToString() == before
    assert doc.move_key(keys[1], keys[1]) == (keys[1], keys[1])  # a move onto itself does nothing


def _raw_move(doc, from_t, to_t):
    from modan_usd.usd.key_edit import move_key

    return move_key(doc.edit_stage, doc.kin, from_t, to_t)  # unsnapped: outside the range


def test_app_moves_a_grabbed_key_and_reports_refusals(jump_keys, tmp_path):
    from modan_usd_viewer.app import App

    app = App(Document(jump_keys, tmp_path / "grab.usda"))
    keys = app.keys.copy()
    app.state.time = float(keys[1]) + 1
    app.grab_key()
    assert app.key_grab is None and "no key" in app.state.status
    app.state.time = float(keys[1])
    app.grab_key()
    assert app.key_grab == keys[1]
    app.state.time = float(keys[2])
    app.drop_key()
    assert "refused" in app.state.status and list(app.keys) == list(keys) and app.key_grab is None
    app.grab_key()
    app.state.time = float(keys[1]) + 1
    app.drop_key()
    assert float(keys[1]) + 1 in app.keys and app.doc.dirty


# ----------------------------------------------------------------- pins: level and importance


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    from test_render_support import humanoid_stage, save

    stage, _ = humanoid_stage(54, frames=24)
    return save(stage, tmp_path_factory.mktemp("pins") / "walk.usda")


@pytest.fixture(scope="module")
def pinned_walk(tmp_path_factory):
    from test_render_support import humanoid_stage, save

    stage, _ = humanoid_stage(54, frames=24, pins=True)  # HandPin (kind pin) on LeftHand, a foot contact
    return save(stage, tmp_path_factory.mktemp("pins") / "pinned.usda")


def test_pin_level_and_importance_change_what_gives_way_in_the_drag(walk):
    from modan_usd_viewer.drag import PinPriority, PoseDrag

    doc = Document(walk)
    q0, names = doc.base_q(5), list(doc.link_names)
    feet = [names.index(f) for f in ("LeftFoot", "RightFoot")]

    def feet_moved(prio: PinPriority) -> float:  # the hand pulled 1.7 m away: out of reach with the feet held
        drag = PoseDrag(
            doc.kin, q0, "RightHand", ("LeftFoot", "RightFoot"), priorities={"LeftFoot": prio, "RightFoot": prio}
        )
        for k in range(1, 16):
            q = drag.move(drag.start_m + k * np.array([0.0, 0.1, 0.05]))
        return float(np.abs(doc.link_positions(q)[feet] - doc.link_positions(q0)[feet]).max())

    level0, level1, heavy = (
        feet_moved(PinPriority(0, 1.0)),
        feet_moved(PinPriority(1, 1.0)),
        feet_moved(PinPriority(0, 100.0)),
    )
    assert level1 > 2 * level0  # below the drag's level the feet give way
    assert heavy < level0 / 10  # a heavier pin holds more against the drag at the same level


def test_stage_pins_load_and_their_priority_goes_into_the_layer(pinned_walk, tmp_path):
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.character_reader import find_skel_root
    from modan_usd.usd.pin_edit import check_priority
    from modan_usd_viewer.app import App

    before = sha(pinned_walk)
    layer = tmp_path / "pins.usda"
    app = App(Document(pinned_walk, layer))
    assert app.state.pins == {"LeftHand"} and app.stage_pin_names == {"LeftHand": "HandPin"}
    assert app.set_pin_priority("LeftHand", 2, 0.5) and app.doc.dirty
    for level, importance in ((-1, 1.0), (1.5, 1.0), (10, 1.0), (1, -0.1), (1, float("nan")), ("x", 1)):
        assert not app.set_pin_priority("LeftHand", level, importance)
        assert app.state.status.startswith("refused")
        with pytest.raises(InputError):
            check_priority(level, importance)
    assert not app.set_pin_priority("RightFoot", 1, 1.0) and "not pinned" in app.state.status
    app.state.toggle_pin("RightFoot")
    assert app.set_pin_priority("RightFoot", 1, 3.0)  # a viewer pin: for the drag only
    assert app.state.pin_priorities["RightFoot"].level == 1
    app.save()
    stage = open_stage(layer)
    pins = {p.name: p for p in read_pins(stage, find_skel_root(stage))}
    assert (pins["HandPin"].level, pins["HandPin"].importance) == (2, 0.5)
    assert set(pins) == {"HandPin", "FootContact"} and sha(pinned_walk) == before


def test_a_stage_pin_holds_its_point_target_and_mode_inside_its_time_range_only(walk):
    """The drag uses a stage pin as stored, like `modan pose`: the point on the link, the target, the mode and the
    time range (outside it the link is free)."""
    from modan_usd.character.annotations import StoredPin
    from modan_usd.character.pinocchio_model import link_placements
    from modan_usd_viewer.drag import PinPriority, PoseDrag

    doc = Document(walk)
    q0, names = doc.base_q(5), list(doc.link_names)
    hand, point = names.index("LeftHand"), np.array([0.05, 0.0, 0.0])

    def hand_point(q):
        T = link_placements(doc.kin, q)[hand]
        return T[:3, :3] @ point + T[:3, 3]

    target = hand_point(q0) + np.array([0.0, 0.05, 0.08])
    stored = {"LeftHand": StoredPin("HandPin", "LeftHand", mode="position", point_m=point, p_world_target_m=target,
                                    start_time=4.0, end_time=8.0)}
    pins = ("LeftFoot", "RightFoot", "LeftHand")
    prio = {"LeftHand": PinPriority(0, 1.0)}
    inside = PoseDrag(doc.kin, q0, "RightHand", pins, priorities=prio, stored=stored, time=5.0)
    assert inside.held_at(5.0) == pins and inside.held_at(9.0) == ("LeftFoot", "RightFoot")
    q = inside.move(inside.start_m + np.array([0.0, 0.05, 0.05]))
    assert inside.report.converged
    np.testing.assert_allclose(hand_point(q), target, atol=1e-4)  # the stored point reaches the stored target
    R0, R = (link_placements(doc.kin, x)[hand, :3, :3] for x in (q0, q))
    assert np.linalg.norm(R0.T @ R - np.eye(3)) > 1e-3  # position mode: the orientation is free
    outside = PoseDrag(doc.kin, q0, "RightHand", pins, priorities=prio, stored=stored, time=9.0)
    q = outside.move(outside.start_m + np.array([0.0, 0.05, 0.05]))
    assert np.linalg.norm(hand_point(q) - target) > 0.05  # outside its range the stage pin does not hold
    recorded = inside.solve_over(q0, np.array([0.0, 0.05, 0.05]), 6.0)  # recording: the frame's time decides
    np.testing.assert_allclose(hand_point(recorded), target, atol=1e-4)


def test_the_app_passes_its_stage_pins_to_the_drag(pinned_walk):
    from modan_usd_viewer.app import App

    app = App(Document(pinned_walk))
    assert set(app.stage_pins) == {"LeftHand"} and app.stage_pins["LeftHand"].name == "HandPin"
    np.testing.assert_allclose(app.stage_pins["LeftHand"].p_world_target_m, [0.4, 1.1, 0.3], atol=1e-6)
    app.gizmo.set_mode("translate")
    assert app.gizmo.begin("RightHand")  # a still-frame drag, as the mouse's
    assert app.drag.stored["LeftHand"] is app.stage_pins["LeftHand"] and app.drag.held_at(app.state.time)
    conditions = app.drag._pin_conditions(app.state.time)
    np.testing.assert_allclose(conditions[0].p_world_target_m, [0.4, 1.1, 0.3], atol=1e-6)  # the stored target


def test_a_viewer_pin_kept_in_the_layer_is_a_stage_pin_next_time(pinned_walk, tmp_path):
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.character_reader import find_skel_root
    from modan_usd_viewer.app import App

    before = sha(pinned_walk)
    layer = tmp_path / "kept.usda"
    app = App(Document(pinned_walk, layer))
    assert not app.keep_pin("RightFoot") and "not pinned" in app.state.status
    assert not app.keep_pin("LeftHand") and "already has a stage pin" in app.state.status
    app.state.toggle_pin("RightFoot")
    assert app.set_pin_priority("RightFoot", 1, 2.5)
    assert app.keep_pin("RightFoot") and app.doc.dirty
    assert app.stage_pins["RightFoot"].name == "RightFootPin" and not app.keep_pin("RightFoot")
    app.save()
    stage = open_stage(layer)
    kept = {p.name: p for p in read_pins(stage, find_skel_root(stage))}["RightFootPin"]
    assert (kept.link, kept.kind, kept.mode, kept.level, kept.importance) == ("RightFoot", "pin", "pose", 1, 2.5)
    assert kept.p_world_target_m is None and kept.active_at(-1e6) and kept.active_at(1e6)
    again = App(Document(layer))  # the next session: pinned from the stage, with its priority
    assert "RightFoot" in again.state.pins and again.stage_pin_names["RightFoot"] == "RightFootPin"
    assert again.state.pin_priorities["RightFoot"].level == 1
    assert sha(pinned_walk) == before


# ----------------------------------------------------------------- autosave offered on the next start


def _edited_and_autosaved(walk, layer):
    doc = Document(walk, layer)
    doc.set_attribute("LeftFoot", "modan:mass", 3.5)
    return doc.autosave()


def test_an_autosave_newer_than_the_layer_is_offered_and_restored(walk, tmp_path):
    from modan_usd_viewer.app import App

    before = sha(walk)
    layer = tmp_path / "crash.usda"
    auto = _edited_and_autosaved(walk, layer)
    doc = Document(walk, layer)
    assert doc.autosave_pending() and doc.link("LeftFoot").mass_kg != pytest.approx(3.5)
    asking = App(doc)
    assert asking.autosave_offer and "unsaved edits" in asking.state.status
    asking.restore_autosave()
    assert not asking.autosave_offer and asking.doc.dirty
    assert asking.doc.link("LeftFoot").mass_kg == pytest.approx(3.5)  # the character read again
    assert not layer.exists() and sha(walk) == before  # nothing written until Save
    asking.save()
    assert Document(walk, layer).link("LeftFoot").mass_kg == pytest.approx(3.5)
    assert not Document(walk, layer).autosave_pending()  # the layer is now newer than the autosave
    assert auto.exists()


def test_an_autosave_is_discarded_or_refused_when_damaged(walk, tmp_path):
    from modan_usd_viewer.app import App

    layer = tmp_path / "crash.usda"
    auto = _edited_and_autosaved(walk, layer)
    app = App(Document(walk, layer), autosave="discard")
    assert not auto.exists() and not app.autosave_offer
    assert app.doc.link("LeftFoot").mass_kg != pytest.approx(3.5)
    auto.write_text("#usda 1.0\n(\n  this is not usd\n")
    app = App(Document(walk, layer), autosave="restore")
    assert "could not restore the autosave" in app.state.status and not app.doc.dirty
    assert app.doc.link("LeftFoot").mass_kg != pytest.approx(3.5)


# ----------------------------------------------------------------- a read-only edit layer


@pytest.fixture
def read_only_walk(walk, tmp_path):
    """The walk in a folder without write permission (its default layer is read-only)."""
    import shutil

    folder = tmp_path / "ro"
    folder.mkdir()
    path = Path(shutil.copy(walk, folder / "walk.usda"))
    folder.chmod(0o555)
    yield path
    folder.chmod(0o755)


def test_write_problems_are_told_for_files_and_folders(tmp_path):
    from modan_usd_viewer.layer_access import check_save_path, write_problem

    assert write_problem(tmp_path / "new.usda") is None
    locked = tmp_path / "locked.usda"
    locked.write_text("#usda 1.0\n")
    locked.chmod(0o444)
    assert "is read-only" in write_problem(locked)
    folder = tmp_path / "shut"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        assert "not writable" in write_problem(folder / "x.usda")
        for bad, words in (
            ("", "type a path"),
            (tmp_path / "x.txt", "not a USD layer"),
            (tmp_path, "folder"),
            (folder / "x.usda", "not writable"),
            (locked, "read-only"),
            (tmp_path / "nowhere" / "x.usda", "does not exist"),
        ):
            with pytest.raises(InputError, match=words):
                check_save_path(bad, tmp_path / "walk.usda")
        stage = tmp_path / "walk.usda"
        stage.write_text("#usda 1.0\n")
        with pytest.raises(InputError, match="input stage"):
            check_save_path(stage, stage)
    finally:
        folder.chmod(0o755)


def test_a_read_only_layer_opens_says_so_and_saves_to_another_path(read_only_walk, tmp_path):
    from modan_usd.usd.motion_io import read_motion
    from modan_usd_viewer.app import App

    before = sha(read_only_walk)
    app = App(Document(read_only_walk))
    doc = app.doc
    assert doc.read_only and "not writable" in doc.read_only and "another path" in app.state.status
    doc.set_attribute("LeftFoot", "modan:mass", 3.25)
    q = doc.base_q(10)  # another frame's pose recorded at frame 4
    doc.recording.begin("x")
    doc.recording.add(4, q)
    from modan_usd_viewer import span_layers

    span_layers.commit(doc, doc.recording.end())
    app.save()  # refused: the modal opens with a writable suggestion
    assert app.save_as_open and "another path" in app.save_as_error and app.save_as_path.endswith("walk_recording.usda")
    assert sorted(p.name for p in read_only_walk.parent.iterdir()) == ["walk.usda"]
    assert not app.save_as(str(read_only_walk)) and app.save_as_open  # the input: refused, still open
    other = tmp_path / "elsewhere" / "edits.usda"
    other.parent.mkdir()
    assert app.save_as(str(other)) and not app.save_as_open and doc.layer_path == other and not doc.read_only
    saved = Document(read_only_walk, other)  # relative sublayer re-anchored to the new folder
    assert saved.link("LeftFoot").mass_kg == pytest.approx(3.25)
    np.testing.assert_allclose(read_motion(saved.edit_stage, saved.kin, np.array([4.0]))[1][0], q, atol=1e-5)
    app.save()  # the new path is the layer from now on
    assert "saved" in app.state.status and sha(read_only_walk) == before
