"""Humanoid link-structure builder (paper function 6): 40, 48 and 54 DOF presets.

The builder places landmarks of a standing T-pose (Y up, facing +Z, the
character's left on +X, feet on the ground at y = 0) from de Leva's segment
lengths scaled to the requested stature, then fills every link's mass,
centre of mass, inertia, limits, stiffness weight and torque limit.
The three presets (DOF counts include the 6-DOF free root):

=========  ===============================================================
preset     joints (type: S spherical 3 DOF, R revolute 1 DOF)
=========  ===============================================================
40         Hips (free), Spine S, Neck S, Left/Right Arm S, ForeArm R,
           Hand S, UpLeg S, Leg R, Foot S
48         40 + Spine1 S, Head S, Left/Right ToeBase R
54         48 + Left/Right Shoulder (clavicle) S
=========  ===============================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.anthropometry import (
    ANKLE_HEIGHT_FRACTION,
    DE_LEVA_MALE,
    MAX_TORQUE_NM,
    REFERENCE_HEIGHT_M,
    ROM_DEG,
    TORQUE_REFERENCE_HEIGHT_M,
    TORQUE_REFERENCE_MASS_KG,
    combine_bodies,
    segment_inertia_kgm2,
)
from modan_usd.character.model import Character, Environment, Link
from modan_usd.character.roles import HUMANIK_ROLES
from modan_usd.errors import InputError

PRESET_DOFS: tuple[int, ...] = (40, 48, 54)
X, Y, Z = 0, 1, 2


@dataclass(frozen=True)
class _Body:
    """Mass properties of one link at its joint, in world-aligned axes."""

    mass_kg: float
    com_world_m: np.ndarray
    inertia_kgm2: np.ndarray


def _segment_body(name: str, fraction: float, total_mass_kg: float, start: np.ndarray,
                  end: np.ndarray, com_fraction: float | None = None) -> _Body:
    """A de Leva segment (or a share of it) between two landmarks."""
    seg = DE_LEVA_MALE[name]
    vec = end - start
    length = float(np.linalg.norm(vec))
    long_axis = int(np.argmax(np.abs(vec)))
    ap_axis = Z if long_axis != Z else Y
    mass = seg.mass_fraction * fraction * total_mass_kg
    cf = seg.com_fraction if com_fraction is None else com_fraction
    return _Body(mass, start + cf * vec, segment_inertia_kgm2(seg, mass, length, long_axis, ap_axis))


def _lump(*bodies: _Body) -> _Body:
    mass, com, inertia = combine_bodies(
        np.array([b.mass_kg for b in bodies]),
        np.array([b.com_world_m for b in bodies]),
        np.array([b.inertia_kgm2 for b in bodies]),
    )
    return _Body(mass, com, inertia)


def _limits(key: str, side: str, divide: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Limits in radians; right-side joints mirror left ones across the YZ plane.

    Mirroring x -> -x keeps rotations about X and negates those about Y and Z.
    """
    rom = ROM_DEG[key]
    names = ("angle",) if "angle" in rom else ("rotX", "rotY", "rotZ")
    low, high = [], []
    for axis_name in names:
        lo, hi = rom[axis_name]
        if side == "r" and axis_name in ("rotY", "rotZ"):
            lo, hi = -hi, -lo
        low.append(lo / divide)
        high.append(hi / divide)
    return np.radians(low), np.radians(high)


def _torque(key: str, mass_kg: float, height_m: float) -> float:
    """Peak torque scaled by dynamic similarity, ``tau ~ m g L``."""
    return MAX_TORQUE_NM[key] * (mass_kg / TORQUE_REFERENCE_MASS_KG) * (height_m / TORQUE_REFERENCE_HEIGHT_M)


def _validate(dof: int, height_m: float, mass_kg: float) -> None:
    if dof not in PRESET_DOFS:
        raise InputError(f"--dof {dof} is not a preset; valid: {', '.join(map(str, PRESET_DOFS))}")
    for label, value, lo, hi in (("height", height_m, 0.1, 10.0), ("mass", mass_kg, 1.0, 2000.0)):
        if not np.isfinite(value) or not lo <= value <= hi:
            raise InputError(f"{label} {value} is out of range; valid: {lo} to {hi}")


def build_humanoid(dof: int = 54, height_m: float = 1.75, mass_kg: float = 70.0,
                   name: str = "Humanoid") -> Character:
    """Build a humanoid preset scaled to a stature and body mass.

    Args:
        dof: 40, 48 or 54 (including the 6-DOF root).
        height_m: Standing height (vertex to floor), m.
        mass_kg: Total body mass, kg.
        name: Character (SkelRoot) name.

    Returns:
        The character in its T-pose rest pose.

    Raises:
        InputError: For an unsupported DOF count or out-of-range numbers.
    """
    _validate(dof, height_m, mass_kg)
    H, M = float(height_m), float(mass_kg)
    chain = ["shank", "thigh", "lower_trunk", "middle_trunk", "upper_trunk", "head"]
    ankle_y = ANKLE_HEIGHT_FRACTION * H
    # stretch de Leva's lengths so that the vertex lands exactly at height H
    c = (H - ankle_y) / (sum(DE_LEVA_MALE[s].length_m for s in chain) * H / REFERENCE_HEIGHT_M)
    L = {k: v.length_m * H / REFERENCE_HEIGHT_M * c for k, v in DE_LEVA_MALE.items()}
    knee_y = ankle_y + L["shank"]
    hip_y = knee_y + L["thigh"]
    omph_y = hip_y + L["lower_trunk"]
    xyph_y = omph_y + L["middle_trunk"]
    c7_y = xyph_y + L["upper_trunk"]
    vertex_y = c7_y + L["head"]
    hip_x, gh_x = 0.05 * H, 0.11 * H
    gh_y = c7_y - 0.03 * H
    p = np.array

    pos: dict[str, np.ndarray] = {
        "Hips": p([0, hip_y + 0.3 * L["lower_trunk"], 0]),
        "Spine": p([0, omph_y, 0]),
        "Spine1": p([0, xyph_y, 0]),
        "Neck": p([0, c7_y, 0]),
        "Head": p([0, c7_y + 0.38 * L["head"], 0]),
    }
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        pos[f"{side}Shoulder"] = p([s * 0.015 * H, c7_y - 0.04 * H, 0.03 * H])
        pos[f"{side}Arm"] = p([s * gh_x, gh_y, 0])
        pos[f"{side}ForeArm"] = p([s * (gh_x + L["upper_arm"]), gh_y, 0])
        pos[f"{side}Hand"] = p([s * (gh_x + L["upper_arm"] + L["forearm"]), gh_y, 0])
        pos[f"{side}UpLeg"] = p([s * hip_x, hip_y, 0])
        pos[f"{side}Leg"] = p([s * hip_x, knee_y, 0])
        pos[f"{side}Foot"] = p([s * hip_x, ankle_y, 0])
        pos[f"{side}ToeBase"] = p([s * hip_x, 0.2 * ankle_y, 0.52 * L["foot"]])

    has_spine1, has_head, has_toe, has_clav = dof >= 48, dof >= 48, dof >= 48, dof >= 54
    bodies: dict[str, _Body] = {}
    neck_top = p([0, vertex_y, 0])
    bodies["Hips"] = _segment_body("lower_trunk", 1.0, M, pos["Spine"], p([0, hip_y, 0]))
    mid = _segment_body("middle_trunk", 1.0, M, pos["Spine1"], pos["Spine"])
    upper_share = 0.84 if has_clav else 1.0
    up = _segment_body("upper_trunk", upper_share, M, pos["Neck"], pos["Spine1"])
    if has_spine1:
        bodies["Spine"], bodies["Spine1"] = mid, up
    else:
        bodies["Spine"] = _lump(mid, up)
    if has_head:
        bodies["Neck"] = _segment_body("head", 0.2, M, pos["Neck"], pos["Head"], com_fraction=0.5)
        bodies["Head"] = _segment_body("head", 0.8, M, pos["Head"], neck_top, com_fraction=0.5)
    else:
        bodies["Neck"] = _segment_body("head", 1.0, M, pos["Neck"], neck_top, com_fraction=1 - 0.5002)
    for side in ("Left", "Right"):
        if has_clav:
            bodies[f"{side}Shoulder"] = _segment_body(
                "upper_trunk", 0.08, M, pos[f"{side}Shoulder"], pos[f"{side}Arm"], com_fraction=0.5)
        bodies[f"{side}Arm"] = _segment_body("upper_arm", 1.0, M, pos[f"{side}Arm"], pos[f"{side}ForeArm"])
        bodies[f"{side}ForeArm"] = _segment_body("forearm", 1.0, M, pos[f"{side}ForeArm"], pos[f"{side}Hand"])
        hand_end = pos[f"{side}Hand"] + (pos[f"{side}Hand"] - pos[f"{side}ForeArm"]) * L["hand"] / L["forearm"]
        bodies[f"{side}Hand"] = _segment_body("hand", 1.0, M, pos[f"{side}Hand"], hand_end)
        bodies[f"{side}UpLeg"] = _segment_body("thigh", 1.0, M, pos[f"{side}UpLeg"], pos[f"{side}Leg"])
        bodies[f"{side}Leg"] = _segment_body("shank", 1.0, M, pos[f"{side}Leg"], pos[f"{side}Foot"])
        heel = pos[f"{side}Foot"] * p([1, 0, 1]) - p([0, 0, 0.25 * L["foot"]])
        tip = heel + p([0, 0, L["foot"]])
        foot = _segment_body("foot", 1.0, M, heel, tip)
        foot = _Body(foot.mass_kg, foot.com_world_m + p([0, 0.5 * ankle_y, 0]), foot.inertia_kgm2)
        if has_toe:
            toe = _segment_body("foot", 0.15, M, pos[f"{side}ToeBase"], tip, com_fraction=0.5)
            rest_mass = foot.mass_kg - toe.mass_kg
            rest_com = (foot.com_world_m * foot.mass_kg - toe.com_world_m * toe.mass_kg) / rest_mass
            bodies[f"{side}Foot"] = _Body(rest_mass, rest_com, foot.inertia_kgm2 * 0.85)
            bodies[f"{side}ToeBase"] = toe
        else:
            bodies[f"{side}Foot"] = foot

    spine_parts = 2 if has_spine1 else 1
    neck_parts = 2 if has_head else 1
    top_spine = "Spine1" if has_spine1 else "Spine"
    # name, parent, joint type, ROM key, divide ROM by, torque key, stiffness weight
    spec: list[tuple[str, str | None, str, str, int, str, float]] = [
        ("Hips", None, "free", "", 1, "root", 1.0),
        ("Spine", "Hips", "spherical", "spine_total", spine_parts, "spine", 2.0),
    ]
    if has_spine1:
        spec.append(("Spine1", "Spine", "spherical", "spine_total", spine_parts, "spine", 2.0))
    spec.append(("Neck", top_spine, "spherical", "neck_total", neck_parts, "neck", 1.5))
    if has_head:
        spec.append(("Head", "Neck", "spherical", "neck_total", neck_parts, "head", 1.5))
    for side in ("Left", "Right"):
        arm_parent = top_spine
        if has_clav:
            spec.append((f"{side}Shoulder", top_spine, "spherical", "clavicle", 1, "clavicle", 3.0))
            arm_parent = f"{side}Shoulder"
        spec += [
            (f"{side}Arm", arm_parent, "spherical", "shoulder", 1, "shoulder", 1.0),
            (f"{side}ForeArm", f"{side}Arm", "revolute", "elbow", 1, "elbow", 1.0),
            (f"{side}Hand", f"{side}ForeArm", "spherical", "wrist", 1, "wrist", 1.0),
        ]
    for side in ("Left", "Right"):
        spec += [
            (f"{side}UpLeg", "Hips", "spherical", "hip", 1, "hip", 1.0),
            (f"{side}Leg", f"{side}UpLeg", "revolute", "knee", 1, "knee", 1.0),
            (f"{side}Foot", f"{side}Leg", "spherical", "ankle", 1, "ankle", 1.0),
        ]
        if has_toe:
            spec.append((f"{side}ToeBase", f"{side}Foot", "revolute", "toe", 1, "toe", 1.0))

    axes = {"ForeArm": {"Left": (0.0, -1.0, 0.0), "Right": (0.0, 1.0, 0.0)}}
    index: dict[str, int] = {}
    paths: dict[str, str] = {}
    links: list[Link] = []
    for joint, parent, jtype, rom_key, divide, torque_key, weight in spec:
        side = "l" if joint.startswith("Left") else "r" if joint.startswith("Right") else ""
        T = np.eye(4)
        T[:3, 3] = pos[joint] - (pos[parent] if parent else 0.0)
        if jtype in ("spherical", "revolute"):
            low, high = _limits(rom_key, side, divide)
        else:
            low, high = np.zeros(0), np.zeros(0)
        stem = joint.removeprefix("Left").removeprefix("Right")
        axis = axes.get(stem, {}).get(joint[: len(joint) - len(stem)], (1.0, 0.0, 0.0))
        body = bodies[joint]
        paths[joint] = f"{paths[parent]}/{joint}" if parent else joint
        index[joint] = len(links)
        links.append(Link(
            name=joint, joint_path=paths[joint], parent=index[parent] if parent else -1,
            joint_type=jtype, T_parent_joint=T, axis=np.array(axis),
            mass_kg=body.mass_kg, com_m=body.com_world_m - pos[joint], inertia_kgm2=body.inertia_kgm2,
            limit_low_rad=low, limit_high_rad=high, stiffness_weight=weight, importance=1.0,
            max_torque_nm=_torque(torque_key, M, H), role=HUMANIK_ROLES[joint],
        ))
    character = Character(name=name, links=tuple(links), environment=Environment(),
                          preset=f"humanoid{dof}", up_axis="Y")
    assert character.dof == dof, (character.dof, dof)
    return character
