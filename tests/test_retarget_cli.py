"""``modan retarget`` and ``modan exaggerate`` end to end on USD stages; bad input changes no file."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from modan_usd import build_humanoid, build_model
from modan_usd.cli.main import main
from modan_usd.reuse import optimize_bridge
from modan_usd.reuse.walk import synthetic_walk
from modan_usd.usd.annotations_io import read_pins
from modan_usd.usd.bvh_stage import read_stage_motion
from modan_usd.usd.character_reader import find_skel_root
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import write_motion
from modan_usd.usd.stage_io import new_stage, open_stage, save_stage_as
from tests.cli_helpers import assert_one_line_error, digest, modan
from tests.test_retarget import chain_character

FPS = 30.0


@lru_cache(maxsize=1)
def walk_q():
    kin = build_model(build_humanoid(48, 1.75, 70.0, name="Walker"))
    return kin, synthetic_walk(kin, 60, FPS)


def save(path: Path, character, Q=None) -> Path:
    stage = new_stage(time_codes_per_second=FPS)
    root = write_character(stage, character, with_meshes=False)
    if Q is not None:
        write_motion(stage, build_model(character), np.arange(len(Q), dtype=float), Q,
                     root.GetPath().AppendPath("Animations/Walk"))
    return save_stage_as(stage, path)


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reuse")
    kin, Q = walk_q()
    return {
        "folder": folder,
        "walker": save(folder / "walker.usda", kin.character, Q),
        "giant": save(folder / "giant.usda", build_humanoid(54, 5.25, 1890.0, name="Giant")),
        "tiny": save(folder / "tiny.usdc", build_humanoid(40, 1.75 / 3, 2.6, name="Tiny")),
        "chain": save(folder / "chain.usda", chain_character()),
    }


def run(capsys, *args) -> tuple[int, dict | None, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if "--json" in args and out.strip() else None), err


def test_retarget_to_a_giant_with_froude_time(capsys, stages):
    out = stages["folder"] / "giant_walk.usda"
    before = {k: digest(stages[k]) for k in ("walker", "giant")}
    code, report, _ = run(capsys, "retarget", stages["walker"], "--to", stages["giant"], "-o", out,
                          "--time-scale", "froude", "--json")
    assert code == 0, report
    assert report["links_fixed_by_hand"] == 0 and report["size_ratio"] == pytest.approx(3.0)
    assert report["duration_s"] == pytest.approx(report["duration_source_s"] * np.sqrt(3.0), abs=0.5 / FPS)
    assert report["metrics"]["contacts_held"] and report["plants"] >= 4
    assert report["unmapped_target_links"] == ["LeftShoulder", "RightShoulder"]  # the 48-DOF walker has none
    assert {k: digest(stages[k]) for k in ("walker", "giant")} == before
    stage = open_stage(out)
    character, _, times, Q, fps = read_stage_motion(stage)
    assert character.name == "Giant" and fps == FPS and len(times) == report["frames"]
    pins = read_pins(stage, find_skel_root(stage))
    assert len(pins) == report["plants"] and all(p.kind == "contact" for p in pins)
    assert "giant.usda" in open(out).read()  # a layer over the target, not a copy


def test_retarget_to_a_small_character_with_contacts_from_a_stage(capsys, stages):
    # contacts as stored by a first retarget onto the walker itself: they name the walker's links
    own = stages["folder"] / "walker_contacts.usda"
    assert run(capsys, "retarget", stages["walker"], "--to", stages["walker"], "-o", own)[0] == 0
    out = stages["folder"] / "tiny_walk.usdc"
    code, report, _ = run(capsys, "retarget", stages["walker"], "--to", stages["tiny"], "-o", out,
                          "--contacts", own, "--json")
    assert code == 0 and report["metrics"]["contacts_held"]
    assert report["size_ratio"] == pytest.approx(1 / 3, rel=1e-3)
    stored = open_stage(own)
    feet = [p for p in read_pins(stored, find_skel_root(stored)) if p.link in ("LeftFoot", "RightFoot")]
    assert report["plants"] == len(feet)


def test_optimize_says_when_the_optimizer_is_not_available(capsys, stages, monkeypatch):
    monkeypatch.setattr(optimize_bridge, "_load", lambda: optimize_bridge.NOT_AVAILABLE)  # as before it existed
    out = stages["folder"] / "opt.usda"
    code, report, err = run(capsys, "retarget", stages["walker"], "--to", stages["tiny"], "-o", out, "--optimize",
                            "--json")
    assert code == 0 and "not available yet" in err and "not available yet" in report["optimize"]


def test_bad_retarget_inputs_are_one_line_and_change_nothing(capsys, stages):
    out = stages["folder"] / "kept.usda"
    out.write_text("#usda 1.0\n")
    before = digest(out)
    result = modan("retarget", stages["walker"], "--to", stages["chain"], "-o", out)
    assert_one_line_error(result, "share no roles")
    bad_map = stages["folder"] / "map.json"
    bad_map.write_text(json.dumps({"roles": {"thigh_l": "NoSuchJoint"}}))
    code, _, err = run(capsys, "retarget", stages["walker"], "--to", stages["giant"], "-o", out, "--map", bad_map)
    assert code == 2 and "joint 'NoSuchJoint' does not exist in the source skeleton" in err
    code, _, err = run(capsys, "retarget", stages["giant"], "--to", stages["tiny"], "-o", out)
    assert code == 2 and "has no motion" in err
    code, _, err = run(capsys, "retarget", stages["walker"], "--to", stages["tiny"], "-o", stages["walker"])
    assert code == 2 and "is the input file" in err
    # contacts on a link the source does not have (the giant's clavicles)
    giant_contacts = stages["folder"] / "giant_contacts.usda"
    assert run(capsys, "retarget", stages["walker"], "--to", stages["giant"], "-o", giant_contacts)[0] == 0
    text = giant_contacts.read_text().replace("Links/LeftFoot>", "Links/LeftShoulder>")
    giant_contacts.write_text(text)
    code, _, err = run(capsys, "retarget", stages["walker"], "--to", stages["tiny"], "-o", out, "--contacts",
                       giant_contacts)
    assert code == 2 and "link 'LeftShoulder' does not exist" in err
    assert digest(out) == before


def test_exaggerate_proud_and_custom(capsys, stages):
    out = stages["folder"] / "proud.usda"
    code, report, _ = run(capsys, "exaggerate", stages["walker"], "--style", "proud", "--amount", "1", "-o", out,
                          "--json")
    assert code == 0 and report["metrics"]["contacts_held"] and report["stride"] == pytest.approx(1.15)
    assert report["offsets_deg"]["Spine"] < 0 and report["gains"]["LeftArm"] == pytest.approx(1.6)
    character, _, times, Q, _ = read_stage_motion(open_stage(out))
    assert len(times) == 60 and np.isfinite(Q).all()
    code, report, _ = run(capsys, "exaggerate", stages["walker"], "--style", "custom", "--amount", "0.5", "--roles",
                          "upper_arm_l", "RightArm", "-o", stages["folder"] / "arms.usdc", "--json")
    assert code == 0 and report["gains"] == {"LeftArm": 1.5, "RightArm": 1.5}


def test_bad_exaggerate_inputs(capsys, stages):
    out = stages["folder"] / "never.usda"
    result = modan("exaggerate", stages["walker"], "--style", "custom", "--amount", "1", "--roles", "Tail", "-o", out)
    assert_one_line_error(result, "'Tail' is neither a link nor a role")
    code, _, err = run(capsys, "exaggerate", stages["walker"], "--style", "custom", "--amount", "1", "-o", out)
    assert code == 2 and "needs --roles" in err
    code, _, err = run(capsys, "exaggerate", stages["walker"], "--style", "proud", "--amount", "-2", "-o", out)
    assert code == 2 and ">= 0" in err
    assert not out.exists()
