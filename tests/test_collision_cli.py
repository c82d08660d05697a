"""``modan collide`` end to end: stages with a wall, UsdPhysics approximations, contact layers, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, digest, modan
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.cli.main import main
from modan_usd.usd.character_reader import read_character
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.collision_io import (
    author_approximation,
    author_filtered_pair,
    read_environment,
    read_filtered_pairs,
    read_link_geometry,
    rigid_mesh_links,
)
from modan_usd.usd.motion_io import write_motion
from modan_usd.usd.stage_io import new_stage, save_stage_as

FRAMES = 16


def _box(stage: Usd.Stage, path: str, center, size) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    c, s = np.asarray(center, dtype=float), np.asarray(size, dtype=float) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s + c
    mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in corners])
    mesh.CreateFaceVertexCountsAttr([4] * 6)
    mesh.CreateFaceVertexIndicesAttr([0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3])
    return mesh


def _make_stage(folder: Path, *, edit=None) -> Path:
    """A 54-DOF humanoid sliding 15 cm towards a wall in 16 frames, its left hand entering it."""
    character = build_humanoid(54)
    kin = build_model(character)
    stage = new_stage()
    write_character(stage, character)
    Q = np.tile(kin.neutral(), (FRAMES, 1))
    Q[:, 0] = np.linspace(0.0, 0.15, FRAMES)
    Q[:, 1] = 0.03  # feet clear of the ground
    write_motion(stage, kin, np.arange(FRAMES, dtype=float), Q, "/Humanoid/Animations/Slide")
    _box(stage, "/World/Wall", [0.95 + 0.1, 1.2, 0.0], [0.2, 2.0, 2.0])
    if edit is not None:
        edit(stage)
    return save_stage_as(stage, folder / "scene.usda")


@pytest.fixture()
def scene_file(tmp_path):
    return _make_stage(tmp_path)


def _files(folder: Path) -> dict[str, str]:
    return {p.name: digest(p) for p in folder.iterdir() if p.is_file()}


def test_collide_reports_and_writes_contact_samples(scene_file, tmp_path):
    before = digest(scene_file)
    layer = tmp_path / "contacts.usda"
    result = modan("collide", scene_file, "--env", "/World/Wall", "--layer", layer, "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["frames"] == FRAMES and payload["environment"] == ["/World/Wall"]
    assert payload["geometry"] == "21 bound meshes" and payload["threshold"] == pytest.approx(0.01)
    wall_frames = {e["time"] for e in payload["per_frame"]
                   for c in e["contacts"] if c["b"] == "/World/Wall"}
    assert wall_frames and min(wall_frames) > 0 and max(wall_frames) == FRAMES - 1
    assert "LeftHand|/World/Wall" in payload["pairs"]
    assert digest(scene_file) == before  # the input is never written
    written = Usd.Stage.Open(str(layer))
    contacts = written.GetPrimAtPath("/Humanoid/Contacts")
    count = contacts.GetAttribute("modan:contactCount")
    assert count.GetTimeSamples() == [float(t) for t in range(FRAMES)]
    per_time = {e["time"]: e["count"] for e in payload["per_frame"]}
    for t in range(FRAMES):
        assert count.Get(t) == per_time.get(float(t), 0)
        assert len(contacts.GetAttribute("modan:contactPoints").Get(t)) == count.Get(t)
    pairs = contacts.GetAttribute("modan:contactPairs").Get(FRAMES - 1)
    depths = np.array(contacts.GetAttribute("modan:contactDepths").Get(FRAMES - 1))
    # 15 cm slide into a 5 cm gap: the hand is 10 cm through the wall's front face; a triangle mesh has no
    # inside, so its depth is the shorter way out through that face (here about 4 cm, see docs/collision.md)
    assert "LeftHand|/World/Wall" in list(pairs) and depths.max() > 0.03
    layer_text = layer.read_text()
    assert "scene.usda" in layer_text and "modan:contactNormals" in layer_text


def _run(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_text_output_frames_and_switches(scene_file, capsys):
    code, out, _ = _run(capsys, "collide", scene_file, "--env", "/World/Wall", "--frames", "10:12")
    assert code == 0 and "3 frames" in out and "LeftHand|/World/Wall" in out
    code, out, _ = _run(capsys, "collide", scene_file, "--no-ground", "--no-self", "--json")
    assert json.loads(out)["contacts"] == 0
    code, out, _ = _run(capsys, "collide", scene_file, "--env", "/World", "--threshold", "0.5", "--json",
                        "--ignore", "LeftArm:Head", "--closest-only")
    payload = json.loads(out)
    assert "LeftArm|Head" in payload["ignored"] and payload["environment"] == ["/World/Wall"]


def test_approximation_and_filtered_pairs_are_read_from_the_stage(tmp_path):
    def edit(stage):
        author_approximation(stage, "/World/Wall", "convexHull")
        author_approximation(stage, "/Humanoid/Geom/Hips", "none")
        author_filtered_pair(stage, "/Humanoid/Links/LeftHand", "/Humanoid/Geom/RightHand")
        UsdPhysics.CollisionAPI.Apply(stage.GetPrimAtPath("/Humanoid/Geom/Head")).CreateCollisionEnabledAttr(False)

    stage = Usd.Stage.Open(str(_make_stage(tmp_path, edit=edit)))
    character = read_character(stage)
    geometry, used = read_link_geometry(stage, character)
    assert geometry[0].approximation == "none" and geometry[1].approximation == "convexHull"
    assert geometry[character.index("Head")] is None and "/Humanoid/Geom/Head" not in used
    assert read_environment(stage, ["/World/Wall"])[0].approximation == "convexHull"
    pairs = read_filtered_pairs(stage, character, rigid_mesh_links(stage, character, geometry))
    assert pairs == [("LeftHand", "RightHand")]
    plain = Usd.Stage.Open(str(_make_stage(tmp_path / "..", edit=None)))
    assert read_environment(plain, ["/World/Wall"])[0].approximation == "none"  # the default for props


def _break_link_mesh(stage):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Humanoid/Geom/LeftHand"))
    indices = list(mesh.GetFaceVertexIndicesAttr().Get())
    indices[1] = indices[0]
    mesh.GetFaceVertexIndicesAttr().Set(indices)


def _nan_animation(stage):
    attr = stage.GetPrimAtPath("/Humanoid/Animations/Slide").GetAttribute("translations")
    value = np.array(attr.Get(3.0))
    value[0, 0] = np.nan
    attr.Set([Gf.Vec3f(*map(float, v)) for v in value], 3.0)


def _empty_and_sliver(stage):
    empty = UsdGeom.Mesh.Define(stage, "/World/Empty")
    empty.CreatePointsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0), Gf.Vec3f(0, 1, 0)])
    sliver = UsdGeom.Mesh.Define(stage, "/World/Sliver")
    sliver.CreatePointsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0), Gf.Vec3f(2, 0, 0), Gf.Vec3f(0, 1, 0)])
    sliver.CreateFaceVertexCountsAttr([3, 3])
    sliver.CreateFaceVertexIndicesAttr([0, 1, 3, 0, 1, 2])
    moved = _box(stage, "/World/Moved", [0, 0, 0], [1, 1, 1])
    moved.AddTranslateOp().Set(Gf.Vec3d(float("nan"), 0, 0))


@pytest.mark.parametrize(("edit", "args", "fragments"), [
    (None, ["--env", "/World/Nope"], ["--env prim '/World/Nope' does not exist", "/World/Wall"]),
    (_empty_and_sliver, ["--env", "/World/Empty"], ["mesh '/World/Empty' has no faces"]),
    (_empty_and_sliver, ["--env", "/World/Sliver"], ["mesh '/World/Sliver' has 1 degenerate triangles"]),
    (_empty_and_sliver, ["--env", "/World/Moved"], ["/World/Moved has a non-finite", "transform"]),
    (_break_link_mesh, [], ["mesh '/Humanoid/Geom/LeftHand'", "degenerate"]),
    (_nan_animation, [], ["non-finite", "time 3"]),
    (None, ["--threshold", "0"], ["--threshold", "> 0"]),
    (None, ["--threshold", "-2"], ["--threshold", "> 0"]),
    (None, ["--threshold", "nan"], ["--threshold", "finite"]),
    (None, ["--frames", "9"], ["--frames '9' must be A:B"]),
    (None, ["--frames", "9:3"], ["A <= B"]),
    (None, ["--frames", "0:1e9"], ["--frames '0:1e9' is outside the stage's time codes"]),  # was 1e9 frames
    (None, ["--ignore", "Tail:Hips"], ["link 'Tail' does not exist"]),
])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(tmp_path, capsys, edit, args, fragments):
    scene_file = _make_stage(tmp_path, edit=edit)
    before = _files(tmp_path)
    layer = tmp_path / "out.usda"
    try:
        code, _, err = _run(capsys, "collide", scene_file, *args, "--layer", layer)
    except SystemExit as exit_:  # argparse refuses the value before the command runs
        code, err = exit_.code, capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert _files(tmp_path) == before and not layer.exists()


def test_missing_stage_through_the_real_command(tmp_path):
    assert_one_line_error(modan("collide", tmp_path / "nothing.usda"), "does not exist")


def test_contacts_prim_holds_no_stale_samples(scene_file, tmp_path, capsys):
    layer = tmp_path / "contacts.usda"
    code, _, _ = _run(capsys, "collide", scene_file, "--env", "/World/Wall", "--no-ground", "--no-self",
                      "--layer", layer)
    assert code == 0
    stage = Usd.Stage.Open(str(layer))
    depths = stage.GetPrimAtPath("/Humanoid/Contacts").GetAttribute("modan:contactDepths")
    assert len(depths.Get(0.0)) == 0 and len(depths.Get(FRAMES - 1.0)) > 0
    assert Sdf.Layer.FindOrOpen(str(layer)).GetPrimAtPath("/Humanoid/Contacts") is not None


def test_a_rerun_replaces_the_events_of_its_span(scene_file, tmp_path, capsys):
    layer = tmp_path / "contacts.usda"
    for frames in ("0:15", "10:12"):
        code, _, _ = _run(capsys, "collide", scene_file, "--env", "/World/Wall", "--no-ground", "--no-self",
                          "--frames", frames, "--layer", layer)
        assert code == 0
    stage = Usd.Stage.Open(str(layer))
    count = stage.GetPrimAtPath("/Humanoid/Contacts").GetAttribute("modan:contactCount")
    assert count.GetTimeSamples() == [float(t) for t in range(FRAMES)]
    assert count.Get(15.0) > 0 and count.Get(0.0) == 0
