"""Joint names and roles across naming conventions, and user-editable map files.

A role names what a joint is (``thigh_l``; see
:mod:`modan_usd.character.roles`). Retargeting matches joints by role, so a
skeleton's joints need roles first. They come, strongest first, from:

1. a **map file** the user writes (JSON or TOML, see :func:`load_role_map`);
2. the skeleton's **convention**, recognised from its names (:func:`detect_convention`):
   ``humanik`` (our presets, HumanIK, MotionBuilder: ``LeftUpLeg``),
   ``mixamo`` (``mixamorig:LeftUpLeg``), ``cmu`` (the CMU BVH conversion:
   ``LHipJoint``, ``LowerBack``, ``Neck1``), ``cmu_asf`` (the CMU ASF names:
   ``lfemur``, ``lhumerus``) or ``snake_case`` (``left_upper_arm``);
3. :func:`~modan_usd.character.roles.role_of` on each name and then the
   skeleton's shape (:func:`~modan_usd.character.rig_roles.guess_roles`).

A role is given to one joint only (the stronger source, then the first
joint in tree order, keeps it).
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from modan_usd.character.rig_roles import RoleGuess, guess_roles
from modan_usd.character.roles import HUMANIK_ROLES
from modan_usd.errors import InputError

SIDES = ("l", "r")
_LIMB = ("clavicle", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe")
ROLES: tuple[str, ...] = ("pelvis", "spine_lower", "spine_upper", "chest", "neck", "head",
                          *(f"{part}_{side}" for side in SIDES for part in _LIMB))
CONVENTIONS: tuple[str, ...] = ("humanik", "mixamo", "cmu", "cmu_asf", "snake_case")

_HUMANIK = {role: name for name, role in HUMANIK_ROLES.items()}
_CMU = {
    "pelvis": "Hips", "spine_lower": "LowerBack", "spine_upper": "Spine", "chest": "Spine1", "neck": "Neck",
    "head": "Head", **{r: n for r, n in _HUMANIK.items() if r.rsplit("_", 1)[-1] in SIDES},
}
_CMU_ASF = {
    "pelvis": "root", "spine_lower": "lowerback", "spine_upper": "upperback", "chest": "thorax",
    "neck": "lowerneck", "head": "head",
    **{f"{part}_{side}": f"{side}{asf}" for side in SIDES for part, asf in (
        ("clavicle", "clavicle"), ("upper_arm", "humerus"), ("forearm", "radius"), ("hand", "wrist"),
        ("thigh", "femur"), ("shin", "tibia"), ("foot", "foot"), ("toe", "toes"))},
}
_SNAKE = {
    **{r: r for r in ROLES[:6]},
    **{f"{part}_{side}": f"{'left' if side == 'l' else 'right'}_{part}" for side in SIDES for part in _LIMB},
}
TABLES: dict[str, dict[str, str]] = {
    "humanik": _HUMANIK,
    "mixamo": {role: f"mixamorig:{name}" for role, name in _HUMANIK.items()},
    "cmu": _CMU,
    "cmu_asf": _CMU_ASF,
    "snake_case": _SNAKE,
}


def leaf_name(name: str) -> str:
    """A joint name without its path and namespace (``mixamorig:Hips`` -> ``Hips``)."""
    return name.rsplit("/", 1)[-1].rsplit(":", 1)[-1]


def normalized(name: str) -> str:
    """A name for loose comparison: leaf, lower case, letters and digits only."""
    return re.sub(r"[^a-z0-9]", "", leaf_name(name).lower())


def detect_convention(names: list[str] | tuple[str, ...]) -> str:
    """The naming convention a skeleton's joint names follow (``humanik`` when none stands out)."""
    leaves = {leaf_name(n) for n in names}
    lower = {n.lower() for n in leaves}
    if any(n.lower().startswith("mixamorig") for n in names):
        return "mixamo"
    if "LowerBack" in leaves or {"LHipJoint", "RHipJoint"} <= leaves:
        return "cmu"
    if {"lfemur", "rfemur", "lhumerus"} <= lower:
        return "cmu_asf"
    snake = sum(1 for n in leaves if n == n.lower() and "_" in n)
    return "snake_case" if snake >= max(3, len(leaves) // 2) else "humanik"


def joint_name(role: str, convention: str) -> str:
    """The joint name of a role in a convention (``("thigh_l", "mixamo")`` -> ``mixamorig:LeftUpLeg``)."""
    if convention not in TABLES:
        raise InputError(f"naming convention '{convention}' does not exist; conventions are: {', '.join(CONVENTIONS)}")
    table = TABLES[convention]
    if role not in table:
        raise InputError(f"role '{role}' has no name in the {convention} convention; it names: {', '.join(table)}")
    return table[role]


@dataclass(frozen=True)
class RoleMap:
    """A user's joint-to-role map (from a map file).

    Attributes:
        roles: Joint name -> role.
        ignore: Joints that get no role at all.
        source: The file it came from (for messages).
    """

    roles: dict[str, str] = field(default_factory=dict)
    ignore: tuple[str, ...] = ()
    source: str = "<map>"

    def check(self, names: list[str] | tuple[str, ...], what: str = "skeleton") -> None:
        """Every joint the map names must exist in ``names`` (original or leaf spelling).

        Raises:
            InputError: Naming the first missing joint and listing the joints there are.
        """
        known = set(names) | {leaf_name(n) for n in names}
        for joint in [*self.roles, *self.ignore]:
            if joint not in known:
                listed = ", ".join(names[:40]) + (" ..." if len(names) > 40 else "")
                raise InputError(f"map {self.source}: joint '{joint}' does not exist in the {what}; "
                                 f"its joints are: {listed}")

    def role_for(self, name: str) -> str | None:
        """The mapped role of a joint, ``""`` if ignored, ``None`` if the map says nothing."""
        for key in (name, leaf_name(name)):
            if key in self.ignore:
                return ""
            if key in self.roles:
                return self.roles[key]
        return None


def _parse_map(data: object, source: str) -> RoleMap:
    if not isinstance(data, dict):
        raise InputError(f"map {source}: expected a table with 'roles' (role = joint) and/or 'joints' (joint = role)")
    unknown = sorted(set(data) - {"roles", "joints", "ignore"})
    if unknown:
        raise InputError(f"map {source}: unknown key '{unknown[0]}'; keys are: roles, joints, ignore")
    joints: dict[str, str] = {}
    pairs = [(str(j), str(r)) for r, j in dict(data.get("roles", {})).items()]
    pairs += [(str(j), str(r)) for j, r in dict(data.get("joints", {})).items()]
    for joint, role in pairs:
        if role not in ROLES:
            raise InputError(f"map {source}: role '{role}' (joint '{joint}') does not exist; roles are: "
                             f"{', '.join(ROLES)}")
        if joints.get(joint, role) != role:
            raise InputError(f"map {source}: joint '{joint}' is given two roles ({joints[joint]}, {role})")
        joints[joint] = role
    taken: dict[str, str] = {}
    for joint, role in joints.items():
        if role in taken:
            raise InputError(f"map {source}: role '{role}' is given to two joints ('{taken[role]}', '{joint}')")
        taken[role] = joint
    ignore = data.get("ignore", [])
    if not isinstance(ignore, list):
        raise InputError(f"map {source}: 'ignore' must be a list of joint names")
    return RoleMap(joints, tuple(str(j) for j in ignore), source)


def load_role_map(path: str | os.PathLike[str]) -> RoleMap:
    """Read a map file (``.json`` or ``.toml``).

    TOML example (JSON has the same keys)::

        ignore = ["Bip01 Ponytail1"]   # joints that get no role (before the tables)
        [roles]                        # role = "joint"
        pelvis = "Bip01 Pelvis"
        thigh_l = "Bip01 L Thigh"
        [joints]                       # "joint" = role (either table, or both)
        "Bip01 R Thigh" = "thigh_r"

    Raises:
        InputError: For a missing file, bad syntax, unknown roles, or a role given twice.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"map file '{path}' does not exist")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix.lower() == ".toml":
            data: object = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise InputError(f"map file '{path}' must end in .json or .toml")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"map {path.name}: {str(exc).splitlines()[0]}") from None
    return _parse_map(data, path.name)


def assign_roles(names: list[str] | tuple[str, ...], parents: np.ndarray, positions: np.ndarray, up: np.ndarray,
                 *, role_map: RoleMap | None = None, convention: str | None = None) -> list[RoleGuess]:
    """Roles of a skeleton's joints: the map file, then the convention, then names and shape.

    Args:
        names: Joint names (original spellings; namespaces allowed).
        parents: (n,) parent index per joint, -1 for the root; parents first.
        positions: (n, 3) rest joint positions (any unit).
        up: World up vector.
        role_map: The user's map (its joints must exist).
        convention: Force a convention (default: :func:`detect_convention`).

    Returns:
        One :class:`RoleGuess` per joint (``source``: ``map``, ``convention``, ``name``, ``topology`` or ``""``).
    """
    names = list(names)
    if role_map is not None:
        role_map.check(names)
    convention = convention or detect_convention(names)
    by_name = {leaf_name(n): r for r, n in TABLES[convention].items()}
    out = [RoleGuess("", "")] * len(names)
    taken: set[str] = set()
    fixed = [False] * len(names)
    for i, name in enumerate(names):
        mapped = role_map.role_for(name) if role_map is not None else None
        if mapped is not None:
            fixed[i] = True
            if mapped:
                out[i] = RoleGuess(mapped, "map")
                taken.add(mapped)
    for i, name in enumerate(names):
        role = by_name.get(leaf_name(name), "")
        if not fixed[i] and role and role not in taken:
            out[i], fixed[i] = RoleGuess(role, "convention"), True
            taken.add(role)
    leaves = [leaf_name(n) for n in names]
    for i, guess in enumerate(guess_roles(leaves, np.asarray(parents), np.asarray(positions, dtype=float), up)):
        if not fixed[i] and guess.role and guess.role not in taken:
            out[i] = guess
            taken.add(guess.role)
    return out


def match_joints(source_roles: list[str], target_roles: list[str], source_names: list[str],
                 target_names: list[str]) -> list[tuple[int, int, str]]:
    """Pairs of corresponding joints: same role first, then the same normalized name.

    Returns:
        ``(source index, target index, role or "name:<name>")`` for every pair, in target order.
    """
    by_role = {r: i for i, r in enumerate(source_roles) if r}
    pairs: dict[int, tuple[int, str]] = {}
    for j, role in enumerate(target_roles):
        if role and role in by_role:
            pairs[j] = (by_role[role], role)
    used = {i for i, _ in pairs.values()}
    by_name: dict[str, int] = {}
    for i, name in enumerate(source_names):
        by_name.setdefault(normalized(name), i)
    for j, name in enumerate(target_names):
        i = by_name.get(normalized(name))
        if j not in pairs and i is not None and i not in used and not (source_roles[i] and target_roles[j]):
            pairs[j] = (i, f"name:{leaf_name(name)}")
            used.add(i)
    return [(pairs[j][0], j, pairs[j][1]) for j in sorted(pairs)]
