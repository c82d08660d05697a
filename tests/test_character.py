"""The humanoid builder and the in-memory character: counts, masses, anthropometry, errors."""

from __future__ import annotations

import numpy as np
import pytest

from modan_usd import build_humanoid, build_model
from modan_usd.character.anthropometry import DE_LEVA_MALE, combine_bodies
from modan_usd.character.model import Character
from modan_usd.character.roles import role_of
from modan_usd.character.summary import height_m
from modan_usd.errors import CharacterError, InputError

EXPECTED_JOINTS = {
    40: {"Hips", "Spine", "Neck", "LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot"},
    48: {"Spine1", "Head", "LeftToeBase", "RightToeBase"},
    54: {"LeftShoulder", "RightShoulder"},
}


@pytest.mark.parametrize("dof", [40, 48, 54])
def test_preset_dof_counts_include_root(humanoids, dof):
    character = humanoids[dof]
    kin = build_model(character)
    assert character.dof == dof == kin.nv
    assert character.links[0].joint_type == "free"
    names = set(character.link_names)
    for d in (40, 48, 54):
        if d <= dof:
            assert EXPECTED_JOINTS[d] - {n for n in EXPECTED_JOINTS[d] if n.startswith("Left")} <= names
            assert {n.replace("Left", "Right") for n in EXPECTED_JOINTS[d]} <= names


@pytest.mark.parametrize("dof", [40, 48, 54])
@pytest.mark.parametrize(("height", "mass"), [(1.75, 70.0), (0.6, 8.0), (5.0, 1500.0)])
def test_mass_and_height_scale(dof, height, mass):
    character = build_humanoid(dof, height, mass)
    assert character.total_mass_kg == pytest.approx(mass, rel=1e-9)
    assert height_m(character) == pytest.approx(height, rel=1e-3)
    for link in character.links:
        moments = np.linalg.eigvalsh(link.inertia_kgm2)
        assert link.mass_kg > 0 and (moments > 0).all()
        a, b, c = np.sort(moments)
        assert a + b >= c


def test_de_leva_fractions_sum_to_one():
    segs = DE_LEVA_MALE
    trunk_head = sum(segs[k].mass_fraction for k in ("head", "upper_trunk", "middle_trunk", "lower_trunk"))
    limbs = 2 * sum(segs[k].mass_fraction for k in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot"))
    assert trunk_head + limbs == pytest.approx(1.0, abs=1e-3)


def test_thigh_mass_follows_de_leva(humanoids):
    thigh = humanoids[54].link("LeftUpLeg")
    assert thigh.mass_kg == pytest.approx(0.1416 * 70.0)
    # centre of mass 40.95 % down the thigh
    knee = humanoids[54].link("LeftLeg").T_parent_joint[:3, 3]
    assert np.allclose(thigh.com_m, 0.4095 * knee)


def test_left_right_mirror(humanoids):
    c = humanoids[54]
    for left in [n for n in c.link_names if n.startswith("Left")]:
        a, b = c.link(left), c.link(left.replace("Left", "Right"))
        assert a.mass_kg == pytest.approx(b.mass_kg)
        mirror = np.diag([-1.0, 1.0, 1.0])
        assert np.allclose(mirror @ a.T_parent_joint[:3, 3], b.T_parent_joint[:3, 3])
        if a.joint_type == "spherical":
            assert np.allclose(a.limit_low_rad[0], b.limit_low_rad[0])
            assert np.allclose(a.limit_low_rad[1:], -b.limit_high_rad[1:])


def test_combine_bodies_parallel_axis():
    # two point-like masses 1 kg at +-1 m on x: I_yy = I_zz = 2, I_xx = 0
    mass, com, inertia = combine_bodies(np.ones(2), np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.zeros((2, 3, 3)))
    assert mass == 2 and np.allclose(com, 0) and np.allclose(np.diag(inertia), [0, 2, 2])


@pytest.mark.parametrize(("dof", "height", "mass"), [(41, 1.75, 70), (54, -1.0, 70), (54, 1.75, float("nan")),
                                                     (54, 1.75, 0.0), (54, 100.0, 70)])
def test_builder_rejects_bad_numbers(dof, height, mass):
    with pytest.raises(InputError) as err:
        build_humanoid(dof, height, mass)
    assert "valid" in str(err.value)


def test_character_rejects_duplicates_and_unknown_names(humanoids):
    c = humanoids[40]
    with pytest.raises(CharacterError, match="duplicate"):
        Character(name="x", links=c.links + (c.links[-1],))
    with pytest.raises(InputError, match="links are: Hips"):
        c.index("hand_l")


@pytest.mark.parametrize(("name", "role"), [
    ("LeftUpLeg", "thigh_l"), ("mixamorig:RightForeArm", "forearm_r"), ("left_upper_arm", "upper_arm_l"),
    ("upperarm_r", "upper_arm_r"), ("lfemur", "thigh_l"), ("Spine1", "spine_upper"), ("Head", "head"),
    ("banana", ""),
])
def test_role_of(name, role):
    assert role_of(name) == role
