"""Pins, contacts and key marks round-trip through ModanPin prims and ModanMotionAPI."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modan_usd import build_humanoid
from modan_usd.character.annotations import StoredPin, validate_key_times
from modan_usd.errors import InputError
from modan_usd.usd.annotations_io import read_key_times, read_pins, write_key_times, write_pins
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import animation_of
from modan_usd.usd.stage_io import new_stage, open_stage, save_stage_as


@pytest.fixture()
def stage_and_character():
    character = build_humanoid(48)
    stage = new_stage()
    write_character(stage, character)
    return stage, character


def test_pins_round_trip(tmp_path, stage_and_character):
    stage, character = stage_and_character
    root = stage.GetPrimAtPath("/Humanoid")
    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    pins = [
        StoredPin("leftFoot", "LeftFoot", kind="contact", mode="position", point_m=np.array([0, -0.05, 0.1]),
                  start_time=6, end_time=18),
        StoredPin("hand", "RightHand", p_world_target_m=np.array([0.3, 1.2, 0.4]), R_world_target=R,
                  importance=2.5, level=1),
    ]
    write_pins(stage, root, character, pins)
    path = save_stage_as(stage, tmp_path / "pins.usda")
    stage = open_stage(path)
    back = read_pins(stage, stage.GetPrimAtPath("/Humanoid"))
    assert [p.name for p in back] == ["leftFoot", "hand"]
    a, b = back
    assert (a.link, a.kind, a.mode, a.start_time, a.end_time) == ("LeftFoot", "contact", "position", 6, 18)
    assert a.p_world_target_m is None and np.allclose(a.point_m, [0, -0.05, 0.1])
    assert a.active_at(6) and a.active_at(18) and not a.active_at(18.5)
    assert np.allclose(b.p_world_target_m, [0.3, 1.2, 0.4], atol=1e-6)
    assert np.allclose(b.R_world_target, R, atol=1e-6)
    assert (b.importance, b.level, b.hold) == (2.5, 1, "both")
    assert b.active_at(-1e6) and b.active_at(1e6)
    assert stage.GetPrimAtPath("/Humanoid/Pins/hand").GetTypeName() == "ModanPin"


def test_pin_to_unknown_link_lists_links(stage_and_character):
    stage, character = stage_and_character
    with pytest.raises(InputError, match="links are: Hips"):
        write_pins(stage, stage.GetPrimAtPath("/Humanoid"), character, [StoredPin("x", "hand_l")])


@pytest.mark.parametrize("kwargs", [dict(kind="glue"), dict(mode="twist"), dict(importance=-1.0), dict(level=-2),
                                    dict(start_time=5, end_time=1), dict(point_m=np.array([np.nan, 0, 0]))])
def test_bad_pins_refused(kwargs):
    with pytest.raises(InputError):
        StoredPin("p", "LeftFoot", **kwargs)


def test_key_times_round_trip(tmp_path, stage_and_character):
    stage, _ = stage_and_character
    anim = animation_of(stage)
    assert read_key_times(anim).size == 0
    write_key_times(anim, np.array([0.0, 12.0, 30.5]))
    stage = open_stage(save_stage_as(stage, tmp_path / "k.usda"))
    anim = animation_of(stage)
    assert "ModanMotionAPI" in anim.GetPrim().GetAppliedSchemas()
    assert read_key_times(anim).tolist() == [0.0, 12.0, 30.5]


@pytest.mark.parametrize("times", [[0, 0, 1], [3, 1], [0, np.nan]])
def test_key_times_must_increase(times):
    with pytest.raises(InputError):
        validate_key_times(np.array(times, dtype=float))
