"""``modan pose`` end to end: pins hold, the drag arrives, the pose lands in the named layer only."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, digest, modan

from modan_usd import build_model, link_placements
from modan_usd.usd.annotations_io import read_key_times
from modan_usd.usd.character_reader import read_character
from modan_usd.usd.motion_io import animation_of, read_motion
from modan_usd.usd.stage_io import open_stage


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    path = tmp_path_factory.mktemp("pose") / "h54.usda"
    assert modan("new", "--dof", "54", "-o", path).returncode == 0
    return path


def _placements(stage_path, time):
    stage = open_stage(stage_path)
    kin = build_model(read_character(stage))
    _, Q = read_motion(stage, kin, np.array([time]))
    return kin, link_placements(kin, Q[0])


def test_pose_pins_feet_and_drags_hand_into_layer(tmp_path, base):
    before = digest(base)
    layer = tmp_path / "edit.usda"
    _, T0 = _placements(base, 0.0)
    kin, _ = _placements(base, 0.0)
    names = kin.character.link_names
    hand = names.index("LeftHand")
    target = T0[hand, :3, 3] + np.array([0.0, -0.25, 0.2])
    result = modan("pose", base, "--time", "0", "--pin", "LeftFoot", "--pin", "RightFoot",
                   "--drag", "LeftHand=" + ",".join(map(str, target)), "--layer", layer, "--key", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["status"] == "converged" and report["layer"] == str(layer)
    assert digest(base) == before  # the input is never changed
    _, T1 = _placements(layer, 0.0)
    for foot in ("LeftFoot", "RightFoot"):
        i = names.index(foot)
        assert np.abs(T1[i, :3, 3] - T0[i, :3, 3]).max() < 1e-4
        assert np.abs(T1[i, :3, :3] - T0[i, :3, :3]).max() < 1e-3
    assert np.linalg.norm(T1[hand, :3, 3] - target) < 1e-4
    stage = open_stage(layer)
    assert read_key_times(animation_of(stage)).tolist() == [0.0]
    assert stage.GetRootLayer().subLayerPaths[0] == "h54.usda" or base.name in stage.GetRootLayer().subLayerPaths[0]


def test_second_key_keeps_the_first(tmp_path, base):
    layer = tmp_path / "edit.usda"
    _, T0 = _placements(base, 0.0)
    assert modan("pose", base, "--time", "0", "--pin", "LeftFoot", "--drag", "RightHand=-0.7,1.3,0.2",
                 "--layer", layer, "--key").returncode == 0
    layer2 = tmp_path / "edit2.usda"
    assert modan("pose", layer, "--time", "12", "--pin", "LeftFoot", "--drag", "LeftHand=0.6,1.1,0.3",
                 "--layer", layer2, "--key").returncode == 0
    stage = open_stage(layer2)
    assert read_key_times(animation_of(stage)).tolist() == [0.0, 12.0]
    kin = build_model(read_character(stage))
    i = kin.character.link_names.index("RightHand")
    _, Q = read_motion(stage, kin, np.array([0.0]))
    assert np.linalg.norm(link_placements(kin, Q[0])[i, :3, 3] - [-0.7, 1.3, 0.2]) < 1e-4


def test_unreachable_target_writes_nothing_and_exits_1(tmp_path, base):
    layer = tmp_path / "edit.usda"
    result = modan("pose", base, "--pin", "LeftFoot", "--pin", "RightFoot", "--drag", "LeftHand=5,5,5",
                   "--layer", layer, "--json")
    assert result.returncode == 1
    report = json.loads(result.stdout)
    assert "drag LeftHand" in report["unmet"] and "pin LeftFoot" not in report["unmet"]
    assert not layer.exists()


@pytest.mark.parametrize(("args", "fragment"), [
    (["--drag", "hand_l=0,1,0"], "links are: Hips"),
    (["--pin", "LeftHand", "--drag", "LeftHand=0,1,0"], "both pinned and dragged"),
    (["--drag", "LeftHand=nan,1,0"], "finite"),
    (["--drag", "LeftHand=1,2"], "3 finite comma-separated"),
    (["--time", "50", "--drag", "LeftHand=0.5,1.2,0.2"], "outside the stage's range"),
    (["--orient", "LeftHand=2,0,0,0"], "unit quaternion"),
    (["--level", "LeftHand=-1", "--drag", "LeftHand=0.5,1.2,0.2"], ">= 0"),
    # conflicting or idle conditions were resolved silently (the last target won, the weight was dropped)
    (["--drag", "LeftHand=0.5,1.2,0.2", "--drag", "LeftHand=0.4,1.2,0.2"], "--drag names link 'LeftHand' twice"),
    (["--orient", "Head=1,0,0,0", "--orient", "Head=0,1,0,0"], "--orient names link 'Head' twice"),
    (["--pin", "Head", "--orient", "Head=1,0,0,0"], "both pinned and turned"),
    (["--level", "Head=2", "--drag", "LeftHand=0.5,1.2,0.2"], "'Head' is not pinned, dragged or turned"),
    (["--importance", "Head=2", "--drag", "LeftHand=0.5,1.2,0.2"], "no condition to weigh"),
    (["--drag", "LeftHand=0.5,1.2,0.2", "--layer", "/nonexistent/dir/l.usda"], "cannot write"),
])
def test_bad_input(tmp_path, base, args, fragment):
    before = digest(base)
    assert_one_line_error(modan("pose", base, *args), fragment)
    assert digest(base) == before
