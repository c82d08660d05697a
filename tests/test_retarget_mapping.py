"""Name and role mapping across conventions (presets/HumanIK, Mixamo, CMU, snake_case) and map files."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from modan_usd import build_humanoid, build_model
from modan_usd.errors import InputError
from modan_usd.reuse.kinematics import link_poses
from modan_usd.reuse.mapping import (
    CONVENTIONS,
    ROLES,
    TABLES,
    assign_roles,
    detect_convention,
    joint_name,
    load_role_map,
    match_joints,
)

UP = np.array([0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def preset():
    kin = build_model(build_humanoid(54))
    T = link_poses(kin, kin.neutral()[None])[0]
    return kin.character, np.array([link.parent for link in kin.character.links]), T[:, :3, 3]


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_every_convention_names_the_preset_roles_and_is_recognised(preset, convention):
    character, parents, positions = preset
    names = [joint_name(link.role, convention) if link.role in TABLES[convention] else link.name
             for link in character.links]
    assert detect_convention(names) == convention or convention == "humanik"
    roles = [g.role for g in assign_roles(names, parents, positions, UP)]
    assert roles == [link.role for link in character.links]


def test_cmu_spellings_and_mixamo_namespaces():
    assert joint_name("thigh_l", "cmu_asf") == "lfemur" and joint_name("spine_upper", "cmu") == "Spine"
    assert joint_name("toe_r", "mixamo") == "mixamorig:RightToeBase"
    assert joint_name("upper_arm_l", "snake_case") == "left_upper_arm"
    with pytest.raises(InputError, match="conventions are: humanik, mixamo"):
        joint_name("head", "bip01")
    assert all(set(table) == set(ROLES) for table in TABLES.values())


def test_map_files_json_and_toml_and_their_errors(preset, tmp_path):
    character, parents, positions = preset
    names = ["Bip01 " + link.name for link in character.links]
    path = tmp_path / "bip.toml"
    path.write_text('ignore = ["Bip01 Head"]\n[roles]\npelvis = "Bip01 Hips"\n'
                    '[joints]\n"Bip01 LeftUpLeg" = "thigh_l"\n')
    role_map = load_role_map(path)
    guesses = assign_roles(names, parents, positions, UP, role_map=role_map)
    by_name = dict(zip(names, guesses, strict=True))
    assert by_name["Bip01 Hips"].role == "pelvis" and by_name["Bip01 Hips"].source == "map"
    assert by_name["Bip01 LeftUpLeg"].source == "map" and by_name["Bip01 Head"].role == ""
    assert by_name["Bip01 RightUpLeg"].role == "thigh_r"  # not in the map: guessed from the skeleton
    for content, fragment in [
        ({"roles": {"wing_l": "Bip01 Hips"}}, "role 'wing_l' (joint 'Bip01 Hips') does not exist"),
        ({"joints": {"A": "thigh_l", "B": "thigh_l"}}, "role 'thigh_l' is given to two joints"),
        ({"roles": {"head": "A"}, "joints": {"A": "neck"}}, "joint 'A' is given two roles"),
        ({"bones": {}}, "unknown key 'bones'"),
    ]:
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(content))
        with pytest.raises(InputError, match=re.escape(fragment)):
            load_role_map(bad)
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"roles": {"thigh_l": "Bip01 Tail"}}))
    with pytest.raises(InputError, match="joint 'Bip01 Tail' does not exist"):
        assign_roles(names, parents, positions, UP, role_map=load_role_map(missing))
    (tmp_path / "syntax.toml").write_text("[roles\n")
    with pytest.raises(InputError, match="map syntax.toml"):
        load_role_map(tmp_path / "syntax.toml")
    with pytest.raises(InputError, match="does not exist"):
        load_role_map(tmp_path / "nowhere.json")


def test_meaningless_names_get_roles_from_the_skeleton_shape(preset):
    character, parents, positions = preset
    names = [f"joint_{i}" for i in range(len(character.links))]
    roles = [g.role for g in assign_roles(names, parents, positions, UP)]
    expected = [link.role for link in character.links]
    agree = sum(a == b for a, b in zip(roles, expected, strict=True))
    assert roles[0] == "pelvis" and agree >= len(expected) - 4


def test_match_by_role_then_by_name():
    source = ["pelvis", "thigh_l", "", ""]
    target = ["pelvis", "thigh_l", "", "hand_l"]
    pairs = match_joints(source, target, ["Hips", "L", "Tail1", "mixamorig:Hat"], ["Root", "Thigh", "tail1", "Hat"])
    assert pairs == [(0, 0, "pelvis"), (1, 1, "thigh_l"), (2, 2, "name:tail1"), (3, 3, "name:Hat")]
    assert len(ROLES) == 22 and len(set(ROLES)) == 22
