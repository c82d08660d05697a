"""``modan render`` end to end: frames, contact sheet, JSON, and one-line errors that leave no files."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, modan
from conftest import shared_file
from pxr import Gf, UsdGeom
from test_render_support import humanoid_stage, save

from modan_usd.usd.stage_io import new_stage, save_stage_as

pytest.importorskip("moderngl")
oiio = pytest.importorskip("OpenImageIO")


def modan_in_process(capsys, *args) -> subprocess.CompletedProcess:
    """The same entry point as the command, in this process (bad input needs no subprocess start-up)."""
    from modan_usd.cli.main import main

    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=12, pins=True)
    cam = UsdGeom.Camera.Define(stage, "/Cameras/Side")
    cam.AddTranslateOp().Set(Gf.Vec3d(4.0, 1.0, 0.2))
    cam.AddRotateYOp().Set(90.0)
    return save(stage, tmp_path_factory.mktemp("stage") / "walk.usda")


def test_render_png_frames_with_overlays_and_a_contact_sheet(walk, tmp_path):
    out = tmp_path / "frames"
    out.mkdir()
    result = modan("render", walk, "-o", out / "walk.####.png", "--frames", "2:7", "--size", "320x180",
                   "--overlays", "joints,com,pins,contacts,trails", "--contact-sheet", tmp_path / "sheet.png",
                   "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["count"] == 6 and payload["frames"] == [2, 7] and payload["size"] == [320, 180]
    assert sorted(p.name for p in out.iterdir()) == [f"walk.{f:04d}.png" for f in range(2, 8)]
    frame = oiio.ImageBuf(str(out / "walk.0004.png"))
    assert (frame.spec().width, frame.spec().height, frame.spec().format) == (320, 180, oiio.UINT8)
    assert oiio.ImageBuf(str(tmp_path / "sheet.png")).spec().width > 320
    assert not list(tmp_path.glob("**/.*"))  # no temporary files left


def test_render_exr_with_motion_blur_and_a_usd_camera(walk, tmp_path):
    result = modan("render", walk, "-o", tmp_path / "f.##.exr", "--frames", "3", "--size", "160x120",
                   "--camera", "/Cameras/Side", "--motion-blur", "4", "--shutter", "0.5")
    assert result.returncode == 0, result.stderr
    assert "1 frame 3..3" in result.stdout
    buf = oiio.ImageBuf(str(tmp_path / "f.03.exr"))
    spec = buf.spec()
    assert spec.format == oiio.HALF and spec.nchannels == 3
    assert spec.getattribute("modan:camera") == "/Cameras/Side"
    assert spec.getattribute("modan:frame") == 3 and spec.getattribute("modan:motionBlurSamples") == 4
    assert np.isfinite(buf.get_pixels(oiio.FLOAT)).all()


def test_render_real_usdskel_asset(tmp_path):
    asset = shared_file("usdskel/RiggedFigure.usdz")
    result = modan("render", asset, "-o", tmp_path / "r.####.png", "--frames", "0:2", "--size", "96x64",
                   "--overlays", "joints,trails,ghosts", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["count"] == 3


@pytest.mark.parametrize("case", ["nothing", "camera", "folder", "not_a_folder", "frames", "extension",
                                  "no_hashes", "com_without_masses", "overlay", "size", "msaa", "shutter",
                                  "trail_joints_without_trails"])
def test_bad_input_is_one_line_and_writes_nothing(walk, tmp_path, capsys, case):
    out = tmp_path / "out"
    out.mkdir()
    stage, pattern, extra = walk, out / "f.####.png", []
    if case == "nothing":
        empty = new_stage()
        UsdGeom.Xform.Define(empty, "/Nothing")
        stage = save_stage_as(empty, tmp_path / "empty.usda")
        expect = ("nothing to draw",)
    elif case == "camera":
        extra, expect = ["--camera", "/Cameras/Front"], ("camera '/Cameras/Front' does not exist", "/Cameras/Side")
    elif case == "folder":
        pattern, expect = tmp_path / "missing" / "f.####.png", ("does not exist",)
    elif case == "not_a_folder":
        (tmp_path / "file").write_text("x")
        pattern, expect = tmp_path / "file" / "f.####.png", ("cannot write -o",)
    elif case == "frames":
        extra, expect = ["--frames", "5:40"], ("outside the stage's frame range 0:11",)
    elif case == "extension":
        pattern, expect = out / "f.####.bmpx", ("unknown image extension", ".exr")
    elif case == "no_hashes":
        pattern, expect = out / "f.png", ("needs '#'",)
    elif case == "com_without_masses":
        stage, extra = shared_file("usdskel/CesiumMan.usdz"), ["--overlays", "com"]
        expect = ("needs MODAN link masses",)
    elif case == "overlay":
        extra, expect = ["--overlays", "joints,bones"], ("overlay 'bones' does not exist", "trails")
    elif case == "msaa":  # moderngl raised "the number of samples is invalid" from the renderer
        extra, expect = ["--msaa", "3"], ("--msaa 3 must be one of 1, 2, 4, 8, 16",)
    elif case == "shutter":
        extra, expect = ["--motion-blur", "4", "--shutter", "7"], ("--shutter 7 must be in (0, 1] frames",)
    elif case == "trail_joints_without_trails":  # was silently ignored
        extra, expect = ["--trail-joints", "Head"], ("add --overlays trails",)
    else:
        extra, expect = ["--size", "640by480"], ("--size",)
    result = modan_in_process(capsys, "render", stage, "-o", pattern, *extra)
    assert_one_line_error(result, *expect)
    assert list(out.iterdir()) == []


def test_bad_input_through_the_real_command(walk, tmp_path):
    result = modan("render", walk, "-o", tmp_path / "f.####.exr", "--camera", "/Nope")
    assert_one_line_error(result, "camera '/Nope' does not exist; cameras are: /Cameras/Side")
    assert list(tmp_path.iterdir()) == []


def test_missing_viewer_extra_gives_an_install_hint(monkeypatch):
    import sys

    from modan_usd.cli import cmd_render
    from modan_usd.errors import InputError

    for name in [m for m in sys.modules if m.startswith("modan_usd_viewer")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "moderngl", None)  # "not installed"
    with pytest.raises(InputError, match=r"needs the viewer extra \('moderngl' is not installed\).*pip install"):
        cmd_render._viewer()
