"""``modan view`` in a real window under Xvfb: a screenshot of the character, a scripted drag, a recording.

Skips cleanly when neither ``xvfb-run`` nor a display is available. The
scripted input (``--script``) goes through ImGui's io in the viewer's own
process, so it has no timing races.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_render_support import humanoid_stage, save

pytest.importorskip("moderngl")
pytest.importorskip("imgui_bundle")
oiio = pytest.importorskip("OpenImageIO")

FEET = ("LeftFoot", "RightFoot")
BACKGROUND_SRGB = np.array([60, 63, 68])  # the renderer's linear (0.045, 0.05, 0.06) as sRGB, about


def _launcher() -> list[str]:
    if shutil.which("xvfb-run") and shutil.which("Xvfb"):
        return ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"]
    if os.environ.get("DISPLAY"):
        return []
    pytest.skip("no Xvfb (apt-get install xvfb xauth) and no DISPLAY")


def view(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}  # egl breaks imgui-bundle's GLFW
    cmd = [*_launcher(), sys.executable, "-m", "modan_usd.cli.main", "view", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=24)
    return save(stage, tmp_path_factory.mktemp("window") / "walk.usda")


def _pixels(path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    return np.asarray(buf.get_pixels(oiio.UINT8)).reshape(spec.height, spec.width, spec.nchannels)


def test_screenshot_shows_the_character_in_the_viewport(walk, tmp_path):
    shot = tmp_path / "out.png"
    result = view(walk, "--frames", 30, "--screenshot", shot)
    assert result.returncode == 0, result.stderr
    img = _pixels(shot)
    assert img.shape[:2] == (720, 1280)
    viewport = img[20:600, 20:900, :3].astype(int)
    clay = (viewport.min(axis=2) > 120)  # the light clay body, far from the dark background and grid
    assert clay.mean() > 0.02, f"only {clay.mean():.2%} character pixels"
    side = img[20:400, 960:1260, :3].astype(int)
    assert (np.abs(side - side[0, 0]).sum(axis=2) > 60).mean() > 0.01  # the panels' text
    assert not (tmp_path / "walk_recording.usda").exists()  # nothing saved without a save


def test_scripted_drag_moves_the_hand_with_both_feet_pinned(walk, tmp_path):
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    layer = tmp_path / "edit.usda"
    script = [{"at": 3, "mouse_to_link": "LeftFoot"}, {"at": 4, "key": "p"},
              {"at": 6, "mouse_to_link": "RightFoot"}, {"at": 7, "key": "p"},
              {"at": 9, "mouse_to_link": "RightHand"}, {"at": 10, "press": 0},
              *({"at": 11 + k, "mouse_by": [6, -8]} for k in range(6)),
              {"at": 19, "release": 0}, {"at": 21, "action": "save"}]
    (tmp_path / "drag.json").write_text(json.dumps(script))
    result = view(walk, "--layer", layer, "--frames", 24, "--script", tmp_path / "drag.json")
    assert result.returncode == 0, result.stderr
    assert sha(walk) == before and layer.exists()
    doc = Document(walk)
    _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
    p0, p = doc.link_positions(doc.base_Q[0]), doc.link_positions(Q[0])
    names = list(doc.link_names)
    assert np.linalg.norm(p[names.index("RightHand")] - p0[names.index("RightHand")]) > 0.05
    for foot in FEET:
        assert np.abs(p[names.index(foot)] - p0[names.index(foot)]).max() < 1e-4
    np.testing.assert_allclose(Q[1:], doc.base_Q[1:], atol=1e-5)  # only the frame shown was edited


def test_recording_while_playing_covers_the_played_span(walk, tmp_path):
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    layer = tmp_path / "rec.usda"
    # 30 drawn frames per second at 24 time codes per second: 0.8 time codes per drawn frame
    script = [{"at": 2, "action": "record"}, {"at": 3, "mouse_to_link": "RightHand"},
              {"at": 4, "action": "play"}, {"at": 5, "press": 0},
              *({"at": 6 + k, "mouse_by": [2, -3]} for k in range(10)),
              {"at": 16, "release": 0}, {"at": 17, "action": "play"}, {"at": 19, "action": "save"}]
    (tmp_path / "rec.json").write_text(json.dumps(script))
    result = view(walk, "--layer", layer, "--frames", 22, "--script", tmp_path / "rec.json")
    assert result.returncode == 0, result.stderr
    assert sha(walk) == before
    doc = Document(walk)
    _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
    changed = np.flatnonzero(np.abs(Q - doc.base_Q).max(axis=1) > 1e-4)
    assert changed.size >= 5, changed  # one pose per played frame of the drag
    assert np.all(np.diff(changed) <= 2)  # a contiguous played span (0.8 time codes per drawn frame)


def test_unsaved_edits_are_autosaved_on_quit(walk, tmp_path):
    before = sha(walk)
    layer = tmp_path / "edit.usda"
    script = [{"at": 3, "mouse_to_link": "LeftForeArm"}, {"at": 4, "press": 0},
              *({"at": 5 + k, "mouse_by": [-5, -5]} for k in range(4)), {"at": 10, "release": 0}]
    (tmp_path / "s.json").write_text(json.dumps(script))
    result = view(walk, "--layer", layer, "--frames", 12, "--script", tmp_path / "s.json")
    assert result.returncode == 0, result.stderr
    autosave = tmp_path / ".edit.autosave.usda"
    assert not layer.exists() and autosave.exists() and str(autosave) in result.stderr
    assert sha(walk) == before


def test_a_stage_without_a_character_opens_and_says_so(tmp_path):
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    stage = new_stage()
    stage.DefinePrim("/World", "Xform")
    path = save_stage_as(stage, tmp_path / "empty.usda")
    result = view(path, "--frames", 5, "--screenshot", tmp_path / "e.png")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "e.png").exists()


def test_a_script_event_that_does_nothing_ends_the_run_with_its_message(walk, tmp_path):
    from cli_helpers import assert_one_line_error

    script = tmp_path / "events.json"
    script.write_text('[{"at": 1, "type": "click"}]')  # was replayed as nothing at all
    result = view(walk, "--frames", 5, "--script", script)
    assert_one_line_error(result, "--script: event", "does nothing: it needs one of action, key")


def test_bad_input_is_one_line(walk, tmp_path):
    from cli_helpers import assert_one_line_error

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for args in (["--screenshot", tmp_path / "x.png"], ["--frames", "0"], ["--frames", "3", "--screenshot", "x.jpg"]):
        result = subprocess.run([sys.executable, "-m", "modan_usd.cli.main", "view", str(walk), *map(str, args)],
                                capture_output=True, text=True, env=env, timeout=60)
        assert_one_line_error(result)
    result = subprocess.run([sys.executable, "-m", "modan_usd.cli.main", "view", str(walk)], capture_output=True,
                            text=True, env=env, timeout=60)
    assert_one_line_error(result)
    assert "xvfb-run" in result.stderr


def test_real_x_input_orbits_the_camera(walk, tmp_path):
    """xdotool against Xvfb: a left drag on empty space turns the view (input through GLFW, not a script)."""
    if not (shutil.which("Xvfb") and shutil.which("xdotool")):
        pytest.skip("needs Xvfb and xdotool (apt-get install xvfb xdotool)")
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    display = f":{170 + os.getpid() % 50}"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        socket = Path(f"/tmp/.X11-unix/X{display[1:]}")
        for _ in range(100):  # Xvfb is ready when its socket exists
            if socket.exists() or xvfb.poll() is not None:
                break
            time.sleep(0.05)
        if not socket.exists():
            pytest.skip(f"Xvfb did not start on {display}")
        env["DISPLAY"] = display
        shots = {}
        # not playing: the still view is the same at any frame; 1200 frames outlast the drag even on a loaded machine
        for name, orbit, frames in (("still", False, "60"), ("orbit", True, "1200")):
            shot = tmp_path / f"{name}.png"
            proc = subprocess.Popen([sys.executable, "-m", "modan_usd.cli.main", "view", str(walk), "--frames", frames,
                                     "--screenshot", str(shot)], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            if orbit:
                # --onlyvisible: hello_imgui keeps the new window unmapped for its first frames, and input sent
                # to an unmapped window is lost (a loaded machine is slow to get there)
                win = subprocess.run(["xdotool", "search", "--sync", "--onlyvisible", "--name", "modan view"], env=env,
                                     capture_output=True, text=True, timeout=60).stdout.split()[0]
                xdo = ["xdotool", "mousemove", "--window", win, "60", "60", "sleep", "0.3", "mousedown", "1"]
                for k in range(1, 13):
                    xdo += ["mousemove", "--window", win, str(60 + 20 * k), "60", "sleep", "0.05"]
                subprocess.run([*xdo, "mouseup", "1"], env=env, timeout=60, check=True)
            _, err = proc.communicate(timeout=120)
            assert proc.returncode == 0, err
            shots[name] = _pixels(shot)[20:600, 20:900, :3].astype(int)
        changed = (np.abs(shots["orbit"] - shots["still"]).sum(axis=2) > 40).mean()
        assert changed > 0.01, f"only {changed:.2%} of the viewport changed"
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)


def test_a_recorded_span_muted_in_the_panel_is_dropped_and_a_kept_one_saved(walk, tmp_path):
    """Two spans recorded while playing; the first muted with its checkbox (USD layer muting), Keep, Save."""
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    layer = tmp_path / "spans.usda"

    def drag(at: int, moves: int) -> list[dict]:
        return [{"at": at, "mouse_to_link": "RightHand"}, {"at": at + 1, "press": 0},
                *({"at": at + 2 + k, "mouse_by": [2, -3]} for k in range(moves)),
                {"at": at + 2 + moves, "release": 0}]

    def click(at: int, widget: str) -> list[dict]:
        return [{"at": at, "mouse_to_widget": widget}, {"at": at + 1, "press": 0}, {"at": at + 2, "release": 0}]

    script = [{"at": 2, "action": "record"}, {"at": 3, "action": "play"}, *drag(4, 6), *click(14, "mute:0"),
              *drag(18, 5), {"at": 27, "action": "play"}, *click(29, "keep"), {"at": 33, "action": "save"}]
    (tmp_path / "spans.json").write_text(json.dumps(script))
    result = view(walk, "--layer", layer, "--frames", 35, "--script", tmp_path / "spans.json")
    assert result.returncode == 0, result.stderr
    assert sha(walk) == before
    doc = Document(walk)
    _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
    changed = np.flatnonzero(np.abs(Q - doc.base_Q).max(axis=1) > 1e-4)
    assert changed.size >= 4, changed  # the second span's frames, kept
    assert changed.min() >= 9, changed  # the first span (frames about 1..7) was muted, so not kept
    assert "modan_span" not in layer.read_text()  # one file: no span layer left in it


@pytest.fixture(scope="module")
def jump_keys(tmp_path_factory):
    from motions import vertical_jump

    from modan_usd import build_humanoid, build_model
    from modan_usd.usd.character_writer import write_character
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    kin = build_model(build_humanoid(54))
    keys = vertical_jump().keyframes()
    stage = new_stage()
    write_character(stage, kin.character)
    write_poses(stage, kin, keys.times_s * 30.0, keys.Q, key=True)
    return save_stage_as(stage, tmp_path_factory.mktemp("window_keys") / "jump_keys.usda")


def test_a_key_grabbed_with_the_button_and_dropped_with_g_moves(jump_keys, tmp_path):
    from modan_usd.usd.motion_io import sample_times
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(jump_keys)
    keys = Document(jump_keys).key_times()
    k0, k1 = float(keys[1]), float(keys[1]) + 2
    layer = tmp_path / "moved.usda"
    script = [{"at": 2, "action": "time", "time": k0}, {"at": 4, "mouse_to_widget": "move_key"},
              {"at": 5, "press": 0}, {"at": 6, "release": 0}, {"at": 8, "action": "time", "time": k1},
              {"at": 9, "mouse_to": [400, 300]}, {"at": 10, "key": "g"}, {"at": 13, "action": "save"}]
    (tmp_path / "k.json").write_text(json.dumps(script))
    result = view(jump_keys, "--layer", layer, "--frames", 15, "--script", tmp_path / "k.json")
    assert result.returncode == 0, result.stderr
    moved = Document(jump_keys, layer)
    assert k1 in moved.key_times() and k0 not in moved.key_times()
    times = sample_times(open_stage(layer))
    assert k1 in times and k0 not in times and sha(jump_keys) == before


def test_a_stage_pin_level_and_importance_edited_in_the_pins_panel(tmp_path):
    """The Pins panel: type an importance, click the level's +; the stage pin's values go into the layer."""
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.character_reader import find_skel_root
    from modan_usd.usd.stage_io import open_stage

    stage, _ = humanoid_stage(54, frames=24, pins=True)  # HandPin on LeftHand (level 0, importance 1)
    path = save(stage, tmp_path / "pinned.usda")
    before = sha(path)
    layer = tmp_path / "pins.usda"
    script = [{"at": 3, "mouse_to_widget": "pin_importance:LeftHand"}, {"at": 4, "press": 0}, {"at": 5, "release": 0},
              {"at": 7, "text": "2.5"}, {"at": 9, "key": "enter"},
              {"at": 11, "mouse_to_widget": "pin_level:LeftHand"}, {"at": 11, "mouse_by": [30, 0]},
              {"at": 12, "press": 0}, {"at": 13, "release": 0}, {"at": 15, "action": "save"}]
    (tmp_path / "p.json").write_text(json.dumps(script))
    result = view(path, "--layer", layer, "--frames", 17, "--script", tmp_path / "p.json")
    assert result.returncode == 0, result.stderr
    saved = open_stage(layer)
    pin = {p.name: p for p in read_pins(saved, find_skel_root(saved))}["HandPin"]
    assert (pin.level, pin.importance) == (1, 2.5) and sha(path) == before


def test_optimize_after_recording_runs_over_the_recorded_span(walk, tmp_path):
    """The toggle on: a span recorded while playing is optimized in the background over the span and its margin."""
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    doc = Document(walk)
    changed = {}
    for name, toggle in (("plain", []), ("optimized", [{"at": 1, "mouse_to_widget": "optimize_after"},
                                                       {"at": 2, "press": 0}, {"at": 3, "release": 0}])):
        layer = tmp_path / f"{name}.usda"
        script = [*toggle, {"at": 4, "action": "record"}, {"at": 5, "mouse_to_link": "RightHand"},
                  {"at": 6, "action": "play"}, {"at": 7, "press": 0},
                  *({"at": 8 + k, "mouse_by": [2, -3]} for k in range(6)), {"at": 14, "release": 0},
                  {"at": 15, "action": "play"}, {"at": 16, "action": "wait"}, {"at": 18, "action": "save"}]
        (tmp_path / f"{name}.json").write_text(json.dumps(script))
        result = view(walk, "--layer", layer, "--frames", 20, "--script", tmp_path / f"{name}.json", timeout=300)
        assert result.returncode == 0, result.stderr
        _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
        changed[name] = np.flatnonzero(np.abs(Q - doc.base_Q).max(axis=1) > 1e-4)
    plain, optimized = changed["plain"], changed["optimized"]
    assert plain.size >= 3, plain
    assert optimized.max() > plain.max() and optimized.max() <= plain.max() + 4, (plain, optimized)  # the margin
    assert optimized.min() >= plain.min() - 4 and sha(walk) == before


def test_the_autosave_of_a_session_is_offered_on_the_next_start_and_restored(walk, tmp_path):
    """Run 1 quits with unsaved edits (autosave); run 2 opens the modal and clicks Restore, then Save."""
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    layer = tmp_path / "edit.usda"
    first = [{"at": 3, "mouse_to_link": "LeftForeArm"}, {"at": 4, "press": 0},
             *({"at": 5 + k, "mouse_by": [-5, -5]} for k in range(4)), {"at": 10, "release": 0}]
    (tmp_path / "1.json").write_text(json.dumps(first))
    assert view(walk, "--layer", layer, "--frames", 12, "--script", tmp_path / "1.json").returncode == 0
    assert (tmp_path / ".edit.autosave.usda").exists() and not layer.exists()
    second = [{"at": 3, "mouse_to_widget": "autosave:restore"}, {"at": 4, "press": 0}, {"at": 5, "release": 0},
              {"at": 7, "action": "save"}]
    (tmp_path / "2.json").write_text(json.dumps(second))
    result = view(walk, "--layer", layer, "--frames", 9, "--script", tmp_path / "2.json")
    assert result.returncode == 0, result.stderr
    assert "restored the autosave" in result.stderr and layer.exists()
    doc = Document(walk)
    _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
    assert np.abs(Q[0] - doc.base_Q[0]).max() > 1e-3 and sha(walk) == before  # the drag of run 1, saved
    result = view(walk, "--layer", layer, "--frames", 3)  # the layer is newer now: nothing offered
    assert result.returncode == 0 and "autosave" not in result.stderr


def test_a_read_only_layer_asks_for_another_path_on_save(walk, tmp_path):
    """Save with the layer's folder read-only opens the modal; a path typed into its field is saved."""
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    folder = tmp_path / "ro"
    folder.mkdir()
    stage = Path(shutil.copy(walk, folder / "walk.usda"))
    other = tmp_path / "edits.usda"
    folder.chmod(0o555)
    try:
        script = [{"at": 3, "mouse_to_link": "RightHand"}, {"at": 4, "press": 0},
                  *({"at": 5 + k, "mouse_by": [5, -6]} for k in range(4)), {"at": 10, "release": 0},
                  {"at": 11, "key": "ctrl+s"}, {"at": 14, "mouse_to_widget": "save_as:path"}, {"at": 15, "press": 0},
                  {"at": 16, "release": 0}, {"at": 18, "text": str(other)},
                  {"at": 20, "mouse_to_widget": "save_as:save"}, {"at": 21, "press": 0}, {"at": 22, "release": 0}]
        (tmp_path / "ro.json").write_text(json.dumps(script))
        result = view(stage, "--frames", 25, "--script", tmp_path / "ro.json")
        assert result.returncode == 0, result.stderr
        assert sorted(p.name for p in folder.iterdir()) == ["walk.usda"]  # nothing written in the read-only folder
    finally:
        folder.chmod(0o755)
    assert other.exists() and "autosave" not in result.stderr  # saved: nothing left unsaved at quit
    doc = Document(walk)
    _, Q = read_motion(open_stage(other), doc.kin, doc.frames)
    assert np.abs(Q[0] - doc.base_Q[0]).max() > 1e-3


@pytest.mark.parametrize("snap_m", [None, 0.02])
def test_the_translate_gizmo_drags_the_selected_link_along_its_axis(walk, tmp_path, snap_m):
    """ImGuizmo in the viewport: grab the x handle on the selected hand and pull; the IK follows the axis (with
    snapping: in whole steps)."""
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.state import Document

    before = sha(walk)
    layer = tmp_path / "gizmo.usda"
    snap = [] if snap_m is None else [{"at": 2, "action": "gizmo_snap", "on": True, "step_m": snap_m}]
    script = [*snap, {"at": 2, "action": "select", "link": "RightHand"}, {"at": 3, "mouse_to": [600, 500]},
              {"at": 3, "key": "t"}, {"at": 6, "mouse_to_gizmo": "x"}, {"at": 8, "press": 0},
              *({"at": 9 + k, "mouse_along_gizmo": ["x", 8]} for k in range(6)), {"at": 16, "release": 0},
              {"at": 18, "action": "save"}]
    (tmp_path / "g.json").write_text(json.dumps(script))
    shot = tmp_path / "gizmo.png"
    result = view(walk, "--layer", layer, "--frames", 20, "--script", tmp_path / "g.json", "--screenshot", shot)
    assert result.returncode == 0, result.stderr
    doc = Document(walk)
    _, Q = read_motion(open_stage(layer), doc.kin, doc.frames)
    hand = list(doc.link_names).index("RightHand")
    moved = doc.link_positions(Q[0])[hand] - doc.link_positions(doc.base_Q[0])[hand]
    assert moved[0] > 0.015, moved  # along the world x axis
    assert np.abs(moved[1:]).max() < 0.2 * moved[0], moved
    if snap_m is not None:  # whole steps, to the IK's tolerance
        steps = moved[0] / snap_m
        assert abs(steps - round(steps)) * snap_m < 1e-4, moved
    assert sha(walk) == before


def test_a_key_diamond_dragged_on_the_timeline_moves_the_key(jump_keys, tmp_path):
    """The mouse on a key's diamond, pressed, moved right a little and released: the key is at a later frame."""
    from modan_usd_viewer.state import Document

    keys = Document(jump_keys).key_times()
    k0, k1 = float(keys[2]), float(keys[3])
    layer = tmp_path / "dragged.usda"
    script = [{"at": 3, "mouse_to_widget": f"key:{k0:g}"}, {"at": 4, "press": 0},
              *({"at": 5 + k, "mouse_by": [6, 0]} for k in range(4)), {"at": 10, "release": 0},
              {"at": 12, "action": "save"}]
    (tmp_path / "kd.json").write_text(json.dumps(script))
    result = view(jump_keys, "--layer", layer, "--frames", 14, "--script", tmp_path / "kd.json")
    assert result.returncode == 0, result.stderr
    moved = Document(jump_keys, layer).key_times()
    assert k0 not in moved and moved.size == keys.size
    new = [k for k in moved if k not in keys]
    assert len(new) == 1 and k0 < new[0] < k1, (keys, moved)
