"""Retargeting a walk to characters 3x larger and 3x smaller, other joint counts and rest poses.

Contacts, ground and joint ranges are measured here from Pinocchio's FK and
``pin.difference``, independently of the metrics module.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin
import pytest

from modan_usd import build_humanoid, build_model, link_placements
from modan_usd.character.model import Character, Link
from modan_usd.errors import InputError
from modan_usd.reuse.bvh import read_bvh
from modan_usd.reuse.bvh_import import import_bvh
from modan_usd.reuse.metrics import contact_metrics
from modan_usd.reuse.retarget import RetargetOptions, retarget
from modan_usd.reuse.walk import synthetic_walk
from tests.conftest import shared_file

FPS = 30.0
SKATE_M_PER_LEG_M = 0.002 / 0.85


@lru_cache(maxsize=2)
def walk(dof: int = 54, frames: int = 90):
    kin = build_model(build_humanoid(dof, 1.75, 70.0))
    return kin, synthetic_walk(kin, frames, FPS)


@lru_cache(maxsize=8)
def character(dof: int, height: float):
    return build_model(build_humanoid(dof, height, 70.0 * (height / 1.75) ** 3))


def positions(kin, Q, names):
    idx = [kin.character.index(n) for n in names]
    return np.array([link_placements(kin, q)[idx, :3, 3] for q in Q])


def leg_length(kin) -> float:
    p = {link.name: link_placements(kin, kin.neutral())[i, :3, 3] for i, link in enumerate(kin.character.links)}
    return float(np.linalg.norm(p["LeftLeg"] - p["LeftUpLeg"]) + np.linalg.norm(p["LeftFoot"] - p["LeftLeg"]))


def range_excess(kin, Q) -> float:
    worst = 0.0
    for q in Q:
        v = pin.difference(kin.model, kin.neutral(), q)
        for i, link in enumerate(kin.character.links):
            if link.joint_type in ("spherical", "revolute"):
                n = 3 if link.joint_type == "spherical" else 1
                c = v[kin.idx_v[i]:kin.idx_v[i] + n]
                worst = max(worst, float(np.max(np.maximum(link.limit_low_rad - c, c - link.limit_high_rad))))
    return worst


def check_contacts(kin, result):
    """Skating during plants, plant heights, ground penetration: all from FK, in m."""
    foot_links = list(result.clearance_m)
    P = positions(kin, result.Q, foot_links)
    skate = err = 0.0
    for plant in result.plants:
        X = P[plant.start:plant.stop, foot_links.index(plant.link)]
        d = np.diff(X, axis=0)
        skate = max(skate, float(np.hypot(d[:, 0], d[:, 2]).max(initial=0.0)))
        err = max(err, float(np.abs(X - plant.p_world_m).max()))
    rest = positions(kin, kin.neutral()[None], foot_links)[0, :, 1]  # the presets stand on the ground at rest
    depth = float(np.max(rest[None, :] - P[..., 1]))
    return skate, err, depth


@pytest.mark.parametrize(("dof", "height"), [(54, 5.25), (54, 1.75 / 3), (40, 5.25), (48, 1.75 / 3)])
def test_walk_on_a_3x_and_a_third_character_keeps_feet_and_ranges(dof, height):
    src, Q = walk()
    tgt = character(dof, height)
    result = retarget(src, Q, FPS, tgt)
    assert result.size_ratio == pytest.approx(height / 1.75, rel=1e-6) and result.size_method == "legs"
    assert len(result.Q) == len(Q) and np.isfinite(result.Q).all()
    assert result.clearance_from == "target rest" and result.hold.not_converged == 0
    names = {p.link for p in result.plants}
    assert {"LeftFoot", "RightFoot"} <= names
    planted = sum(p.stop - p.start for p in result.plants if p.link == "LeftFoot")
    assert planted >= 0.25 * len(Q)  # a walk stands on each foot a good part of the time
    skate, err, depth = check_contacts(tgt, result)
    assert skate <= SKATE_M_PER_LEG_M * leg_length(tgt)
    assert err <= 1e-4 * height and depth <= 0.002
    assert range_excess(tgt, result.Q) <= 1e-6
    # the root travels the scaled distance
    hips = positions(tgt, result.Q[[0, -1]], ["Hips"])[:, 0]
    hips_src = positions(src, Q[[0, -1]], ["Hips"])[:, 0]
    assert hips[1, 2] - hips[0, 2] == pytest.approx((hips_src[1, 2] - hips_src[0, 2]) * height / 1.75, rel=0.02)
    m = contact_metrics(tgt, result.Q, result.plants, result.clearance_m)
    assert m.holds(leg_length(tgt)) and m.max_skate_m == pytest.approx(skate, abs=1e-9)


@pytest.mark.parametrize("height", [5.25, 1.75 / 3])
def test_froude_scales_the_duration_by_the_square_root_of_the_size_ratio(height):
    src, Q = walk()
    tgt = character(54, height)
    plain = retarget(src, Q, FPS, tgt)
    froude = retarget(src, Q, FPS, tgt, RetargetOptions(time_scale="froude"))
    ratio = plain.size_ratio
    duration = (len(froude.Q) - 1) / FPS
    assert duration == pytest.approx((len(Q) - 1) / FPS * np.sqrt(ratio), abs=0.5 / FPS)
    assert froude.time_factor == pytest.approx(np.sqrt(ratio))
    skate, _, depth = check_contacts(tgt, froude)
    assert skate <= SKATE_M_PER_LEG_M * leg_length(tgt) and depth <= 0.002
    # speeds grow by sqrt(ratio) (equal Froude number)
    hips = positions(tgt, froude.Q[[0, -1]], ["Hips"])[:, 0]
    hips_src = positions(src, Q[[0, -1]], ["Hips"])[:, 0]
    speed, speed_src = (hips[1, 2] - hips[0, 2]) / duration, (hips_src[1, 2] - hips_src[0, 2]) / ((len(Q) - 1) / FPS)
    assert speed / speed_src == pytest.approx(np.sqrt(ratio), rel=0.03)


def a_pose(kin):
    """The same character with its arms 45 degrees down at rest (other rest orientations, same joint names)."""
    from scipy.spatial.transform import Rotation

    links = []
    for link in kin.character.links:
        if link.name in ("LeftArm", "RightArm"):
            T = link.T_parent_joint.copy()
            sign = 1.0 if link.name == "LeftArm" else -1.0
            T[:3, :3] = Rotation.from_rotvec([0.0, 0.0, -sign * np.pi / 4]).as_matrix()
            link = link.with_(T_parent_joint=T, limit_low_rad=np.full(3, -np.pi), limit_high_rad=np.full(3, np.pi))
        links.append(link)
    return build_model(kin.character.with_links(links))


def test_rest_poses_that_differ_give_the_same_world_bone_directions():
    src, Q = walk(48, 30)
    tgt = a_pose(character(48, 1.75 / 3))
    result = retarget(src, Q, FPS, tgt, RetargetOptions(contacts={}))  # no plants: the transfer alone
    for side in ("Left", "Right"):
        a = positions(src, Q, [f"{side}Arm", f"{side}ForeArm"])
        b = positions(tgt, result.Q, [f"{side}Arm", f"{side}ForeArm"])
        u = (a[:, 1] - a[:, 0]) / np.linalg.norm(a[:, 1] - a[:, 0], axis=1, keepdims=True)
        w = (b[:, 1] - b[:, 0]) / np.linalg.norm(b[:, 1] - b[:, 0], axis=1, keepdims=True)
        assert np.degrees(np.arccos(np.clip(np.sum(u * w, axis=1), -1, 1))).max() < 0.01


def chain_character() -> Character:
    """A three-link chain whose roles (chest, clavicles) the 40- and 48-DOF presets do not have."""
    links = []
    for i, (name, role) in enumerate(zip(("segment_a", "segment_b", "segment_c"), ("chest", "clavicle_l", "clavicle_r"),
                                         strict=True)):
        T = np.eye(4)
        T[:3, 3] = [0.3 * i, 1.0 if i == 0 else 0.0, 0.0]
        links.append(Link(name, "/".join(("segment_a", "segment_b", "segment_c")[: i + 1]), i - 1,
                          "free" if i == 0 else "spherical", T,
                          limit_low_rad=np.zeros(0) if i == 0 else -np.ones(3),
                          limit_high_rad=np.zeros(0) if i == 0 else np.ones(3), role=role))
    return Character("Chain", tuple(links))


def test_skeletons_without_common_roles_are_refused():
    src, Q = walk(40, 10)
    with pytest.raises(InputError, match="share no roles"):
        retarget(src, Q, FPS, build_model(chain_character()))


def test_contacts_given_instead_of_detected():
    src, Q = walk()
    planted = np.zeros(len(Q), dtype=bool)
    planted[:15] = True
    result = retarget(src, Q, FPS, character(40, 5.25), RetargetOptions(contacts={"LeftFoot": planted}))
    assert [(p.link, p.start, p.stop) for p in result.plants] == [("LeftFoot", 0, 15)]
    with pytest.raises(InputError, match="link 'Tail' does not exist"):
        retarget(src, Q, FPS, character(40, 5.25), RetargetOptions(contacts={"Tail": planted}))


def test_cmu_motion_on_a_3x_character():
    bvh = read_bvh(shared_file("bvh/cmu_01_01.bvh")).with_frames(slice(1, 721))
    imp = import_bvh(bvh, fps=30.0, name="cmu")
    src = build_model(imp.character)
    tgt = character(54, 5.25)
    result = retarget(src, imp.Q, imp.fps, tgt, RetargetOptions(time_scale="froude"))
    assert np.isfinite(result.Q).all() and range_excess(tgt, result.Q[::10]) <= 1e-6
    assert result.size_ratio == pytest.approx(3.0 * 0.85 / 0.80, rel=0.1)
    assert len(result.plants) >= 8
    # where the preset's 20 deg of dorsiflexion cannot keep a CMU heel down in a crouch, the toe holds and the heel
    # lifts: toes hold on every planted frame, ankles on nearly all
    foot_links = list(result.clearance_m)
    P = positions(tgt, result.Q, foot_links)
    tol = SKATE_M_PER_LEG_M * leg_length(tgt)
    held = total = 0
    for plant in result.plants:
        X = P[plant.start:plant.stop, foot_links.index(plant.link)]
        err = np.linalg.norm(X - plant.p_world_m, axis=1)
        if "Toe" in plant.link:
            assert err.max() < tol
        held += int((err < tol).sum())
        total += len(err)
    assert held >= 0.9 * total
