"""Anatomical roles of links and the naming conventions that map onto them.

A role names what a link is (``thigh_l``), independent of how a rig spells
its joint (``LeftUpLeg``, ``mixamorig:LeftUpLeg``, ``left_up_leg``, ``lfemur``).
Presets, retargeting and ``modan rig`` match links by role.
"""

from __future__ import annotations

import re

# HumanIK / Mixamo joint name -> role.
HUMANIK_ROLES: dict[str, str] = {
    "Hips": "pelvis",
    "Spine": "spine_lower",
    "Spine1": "spine_upper",
    "Spine2": "chest",
    "Neck": "neck",
    "Head": "head",
    "LeftShoulder": "clavicle_l",
    "LeftArm": "upper_arm_l",
    "LeftForeArm": "forearm_l",
    "LeftHand": "hand_l",
    "LeftUpLeg": "thigh_l",
    "LeftLeg": "shin_l",
    "LeftFoot": "foot_l",
    "LeftToeBase": "toe_l",
    "RightShoulder": "clavicle_r",
    "RightArm": "upper_arm_r",
    "RightForeArm": "forearm_r",
    "RightHand": "hand_r",
    "RightUpLeg": "thigh_r",
    "RightLeg": "shin_r",
    "RightFoot": "foot_r",
    "RightToeBase": "toe_r",
}

# Other spellings seen in real rigs, lower-cased, separators removed -> role.
_ALIASES: dict[str, str] = {
    "pelvis": "pelvis", "hip": "pelvis", "root": "pelvis",
    "spine": "spine_lower", "abdomen": "spine_lower", "lowerback": "spine_lower",
    "spine1": "spine_upper", "torso": "spine_upper", "upperback": "spine_upper",
    "spine2": "chest", "chest": "chest", "thorax": "chest", "upperchest": "chest",
    "neck": "neck", "neck1": "neck", "head": "head", "skull": "head",
    "shoulder": "clavicle", "clavicle": "clavicle", "collar": "clavicle",
    "arm": "upper_arm", "upperarm": "upper_arm", "humerus": "upper_arm",
    "forearm": "forearm", "lowerarm": "forearm", "elbow": "forearm", "radius": "forearm",
    "hand": "hand", "wrist": "hand",
    "upleg": "thigh", "thigh": "thigh", "upperleg": "thigh", "femur": "thigh",
    "leg": "shin", "shin": "shin", "lowerleg": "shin", "knee": "shin", "calf": "shin", "tibia": "shin",
    "foot": "foot", "ankle": "foot", "toebase": "toe", "toe": "toe", "toes": "toe", "ball": "toe",
}
_SIDE_PATTERNS: tuple[tuple[str, str], ...] = (
    (r"^(left|l)(?=[a-z])", "l"), (r"^(right|r)(?=[a-z])", "r"),
    (r"(left|l)$", "l"), (r"(right|r)$", "r"),
)


def role_of(joint_name: str) -> str:
    """Guess the role of a joint from its name, or ``""`` when unknown.

    Handles HumanIK/Mixamo names (with or without a ``mixamorig:`` style
    namespace), snake_case (``left_upper_arm``, ``upperarm_l``) and
    CMU-like names (``lfemur``).

    Args:
        joint_name: The last component of a UsdSkel joint path.

    Returns:
        A role such as ``"thigh_l"``.
    """
    leaf = joint_name.rsplit("/", 1)[-1].rsplit(":", 1)[-1]
    if leaf in HUMANIK_ROLES:
        return HUMANIK_ROLES[leaf]
    key = re.sub(r"[^a-z0-9]", "", leaf.lower())
    side = ""
    for pattern, tag in _SIDE_PATTERNS:
        stripped = re.sub(pattern, "", key)
        if stripped != key and stripped in _ALIASES:
            key, side = stripped, tag
            break
    role = _ALIASES.get(key, "")
    if role in {"clavicle", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe"}:
        return f"{role}_{side}" if side else ""
    return role


def mirror_role(role: str) -> str:
    """The role on the other side (``hand_l`` -> ``hand_r``); midline roles map to themselves."""
    if role.endswith("_l"):
        return role[:-2] + "_r"
    if role.endswith("_r"):
        return role[:-2] + "_l"
    return role
