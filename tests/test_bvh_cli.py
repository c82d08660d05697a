"""``modan import-bvh`` / ``modan export-bvh`` end to end: round trips within 1e-4 of the height, bad input."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from modan_usd import build_humanoid, build_model
from modan_usd.cli.main import main
from modan_usd.reuse.bvh import format_bvh, read_bvh, write_bvh
from modan_usd.reuse.bvh_export import export_bvh
from modan_usd.reuse.kinematics import link_poses
from modan_usd.reuse.walk import synthetic_walk
from modan_usd.usd.bvh_stage import read_stage_motion
from modan_usd.usd.stage_io import open_stage
from tests.cli_helpers import assert_one_line_error, digest, modan
from tests.conftest import shared_file


@lru_cache(maxsize=1)
def walk_bvh_text() -> str:
    """A 40-frame walk of the 48-DOF preset, written as BVH in metres with HumanIK names."""
    kin = build_model(build_humanoid(48, 1.75, 70.0))
    return format_bvh(export_bvh(kin.character, synthetic_walk(kin, 40), 30.0))


def run(capsys, *args: str) -> tuple[int, dict | None, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if "--json" in args and out.strip() else None), err


def joint_positions(path: Path) -> tuple[np.ndarray, float]:
    from modan_usd.character.summary import height_m

    character, kin, _, Q, _ = read_stage_motion(open_stage(path))
    return link_poses(kin, Q)[..., :3, 3], height_m(character)


def round_trip(capsys, tmp_path: Path, bvh_path: Path, *extra: str) -> tuple[dict, float]:
    code, first, _ = run(capsys, "import-bvh", bvh_path, "-o", tmp_path / "a.usdc", *extra, "--json")
    assert code == 0, first
    code, exported, _ = run(capsys, "export-bvh", tmp_path / "a.usdc", "-o", tmp_path / "b.bvh", "--json")
    assert code == 0 and exported["from_bvh_layout"]
    code, _, _ = run(capsys, "import-bvh", tmp_path / "b.bvh", "-o", tmp_path / "c.usdc", "--json")
    assert code == 0
    P_a, height = joint_positions(tmp_path / "a.usdc")
    P_c, _ = joint_positions(tmp_path / "c.usdc")
    return first, float(np.abs(P_a - P_c).max() / height)


def test_walk_round_trip_import_export_import(capsys, tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text(walk_bvh_text())
    report, error = round_trip(capsys, tmp_path, src)
    assert report["units"]["assumed"] == "metres" and report["joints"] == 19 and report["frames"] == 40
    assert report["preset"] == 48 and not report["unmapped"]
    assert error < 1e-4, error


def test_cmu_round_trip_keeps_names_channels_and_units(capsys, tmp_path):
    bvh = read_bvh(shared_file("bvh/cmu_01_01.bvh")).with_frames(slice(0, 241))
    src = write_bvh(tmp_path / "cmu_part.bvh", bvh)
    report, error = round_trip(capsys, tmp_path, src, "--skip-first-frame")
    assert report["units"]["assumed"] == "CMU units" and report["frames"] == 240
    assert report["height_m"] == pytest.approx(1.7, abs=0.08)
    assert error < 1e-4, error
    back = read_bvh(tmp_path / "b.bvh")
    assert back.names == bvh.names and [j.channels for j in back.joints] == [j.channels for j in bvh.joints]
    assert np.allclose([j.offset for j in back.joints[1:]], [j.offset for j in bvh.joints[1:]], atol=1e-5)


def test_export_renames_joints_to_another_convention(capsys, tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text(walk_bvh_text())
    assert run(capsys, "import-bvh", src, "-o", tmp_path / "a.usda")[0] == 0
    assert run(capsys, "export-bvh", tmp_path / "a.usda", "-o", tmp_path / "m.bvh", "--names", "mixamo", "--scale",
               "0.01")[0] == 0
    mixamo = read_bvh(tmp_path / "m.bvh")
    assert mixamo.names[0] == "mixamorig:Hips" and "mixamorig:LeftUpLeg" in mixamo.names
    assert mixamo.joints[0].offset[1] > 50  # centimetres
    code, report, _ = run(capsys, "import-bvh", tmp_path / "m.bvh", "-o", tmp_path / "m.usdc", "--json")
    assert code == 0 and report["units"]["assumed"] == "centimetres" and report["height_m"] == pytest.approx(1.75)
    assert report["roles"]["LeftUpLeg"] == "thigh_l" and report["role_sources"]["LeftUpLeg"] == "convention"


def test_map_file_gives_roles_and_missing_joints_are_refused(capsys, tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text(walk_bvh_text().replace("Spine1", "Chesty"))
    good = tmp_path / "map.toml"
    good.write_text('[roles]\nspine_upper = "Chesty"\n')
    code, report, _ = run(capsys, "import-bvh", src, "-o", tmp_path / "a.usdc", "--map", good, "--json")
    assert code == 0 and report["roles"]["Chesty"] == "spine_upper" and report["role_sources"]["Chesty"] == "map"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"joints": {"NoSuchJoint": "thigh_l"}}))
    out = tmp_path / "b.usdc"
    code, _, err = run(capsys, "import-bvh", src, "-o", out, "--map", bad)
    assert code == 2 and "joint 'NoSuchJoint' does not exist" in err and not out.exists()
    bad.write_text(json.dumps({"roles": {"tail": "Hips"}}))
    code, _, err = run(capsys, "import-bvh", src, "-o", out, "--map", bad)
    assert code == 2 and "role 'tail' (joint 'Hips') does not exist" in err


def test_truncated_file_and_wrong_channel_count_change_no_file(tmp_path):
    text = walk_bvh_text()
    out = tmp_path / "out.usda"
    out.write_text("#usda 1.0\n")
    before = digest(out)
    truncated = tmp_path / "truncated.bvh"
    truncated.write_text(text[: len(text) // 2])
    result = modan("import-bvh", truncated, "-o", out)
    assert_one_line_error(result, "truncated.bvh line", "is it truncated?")
    lines = text.splitlines()
    lines[-3] = " ".join(lines[-3].split()[:-1])
    wrong = tmp_path / "wrong.bvh"
    wrong.write_text("\n".join(lines) + "\n")
    code = main(["import-bvh", str(wrong), "-o", str(out)])
    assert code == 2 and digest(out) == before


OUT_OF_RANGE_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
0 {value} 1 0 5 0 0 3 0
"""


@pytest.mark.parametrize(("value", "extra", "fragment"), [
    ("1e300", [], "frame 1 has the value 1e+300, beyond any unit's range"),  # was written as inf, exit 0
    ("90", ["--scale", "1e300"], "the character would be 1.223e+301 m tall"),  # was an OverflowError traceback
    ("90", ["--height", "1e9"], "valid: 0.05 to 50 m"),
    ("90", ["--mass", "1e300"], "--mass 1e+300 kg is out of range"),  # was accepted
    ("90", ["--fps", "1e9"], "would make 3.33e+07 frames (at most 200000)"),  # was resampled for minutes
])
def test_numbers_no_character_can_have_are_refused(tmp_path, value, extra, fragment):
    bvh = tmp_path / "tiny.bvh"
    bvh.write_text(OUT_OF_RANGE_BVH.replace("{value}", value))
    out = tmp_path / "tiny.usda"
    result = modan("import-bvh", bvh, "-o", out, *extra, timeout=120)
    assert_one_line_error(result, fragment)
    assert not out.exists()
