"""Studio presets as USD class prims: writing them (``modan preset export``) and reading them.

Layout of a preset layer (``docs/presets.md``)::

    class "ModanPreset_<name>"              the preset (documentation says what it is)
        class "Character"                   ModanCharacterAPI values: gravity, friction, relaxation, epsilon, preset
        class "Roles"
            class "<role>"                  ModanLinkAPI + ModanJointLimitAPI values of one role

Characters take the preset through ``inherits`` arcs to these classes (see
:mod:`modan_usd.usd.preset_apply`), so the ``modan:`` values in the classes
compose live: editing the preset layer changes every character that uses
it. Size-dependent values are stored normalized in the ``modanPreset:``
namespace and are baked into each character at apply time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pxr import Gf, Sdf, Tf, Usd

from modan_usd.character.model import Character
from modan_usd.character.preset_values import RoleValues, normalize_character, skeleton_height_m
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_reader import read_character
from modan_usd.usd.stage_io import open_stage, save_layer_atomic

PRESET_PREFIX = "ModanPreset_"
NS = "modanPreset:"
F = Sdf.ValueTypeNames
LIVE_CHARACTER_ATTRS = ("modan:gravity", "modan:staticFriction", "modan:dynamicFriction", "modan:relaxation",
                        "modan:epsilon", "modan:preset")


@dataclass(frozen=True)
class Preset:
    """A preset layer as read back.

    Attributes:
        path: The preset file.
        name: Preset name (the class is ``ModanPreset_<name>``).
        class_path: Path of the preset class prim.
        roles: Role -> path of its class prim.
        joint_types: Role -> joint type the role's values were made for.
    """

    path: Path
    name: str
    class_path: Sdf.Path
    roles: dict[str, Sdf.Path]
    joint_types: dict[str, str]


def _set(prim: Usd.Prim, name: str, type_name: Sdf.ValueTypeName, value: object, *, uniform: bool = False) -> None:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    prim.CreateAttribute(name, type_name, False, variability).Set(value)


def _quat(xyzw: tuple[float, ...]) -> Gf.Quatf:
    return Gf.Quatf(float(xyzw[3]), Gf.Vec3f(*map(float, xyzw[:3])))


def _author_role(prim: Usd.Prim, values: RoleValues) -> None:
    """The live ``modan:`` values and the normalized ``modanPreset:`` values of one role class."""
    prim.ApplyAPI("ModanLinkAPI")
    _set(prim, "modan:stiffnessWeight", F.Float, float(values.stiffness_weight))
    _set(prim, "modan:importance", F.Float, float(values.importance))
    for name, low, high in zip(values.limit_names, values.limit_low_deg, values.limit_high_deg, strict=True):
        prim.ApplyAPI("ModanJointLimitAPI", name)
        _set(prim, f"modan:limit:{name}:low", F.Float, float(low))
        _set(prim, f"modan:limit:{name}:high", F.Float, float(high))
    _set(prim, NS + "role", F.Token, values.role, uniform=True)
    _set(prim, NS + "jointType", F.Token, values.joint_type, uniform=True)
    _set(prim, NS + "massFraction", F.Float, float(values.mass_fraction))
    _set(prim, NS + "centerOfMassPerHeight", F.Float3, Gf.Vec3f(*values.com_per_height))
    _set(prim, NS + "inertiaPerMassHeight2", F.Float3, Gf.Vec3f(*values.inertia_per_mass_height2))
    _set(prim, NS + "principalAxes", F.Quatf, _quat(values.principal_axes_xyzw))
    _set(prim, NS + "maxTorquePerMassHeight", F.Float, float(values.torque_per_mass_height))


def preset_layer(character: Character, name: str, *, source: str = "") -> tuple[Sdf.Layer, list[str]]:
    """Build the preset layer of a character (in memory).

    Args:
        character: The character whose per-role values become the preset.
        name: Preset name, a valid identifier.
        source: Where the character came from (recorded in the layer's customLayerData).

    Returns:
        The layer and the names of the links left out (no role, or a repeated role).
    """
    values, skipped = normalize_character(character)
    if not values:
        raise InputError(f"character '{character.name}' has no link with a role; a preset is made of roles "
                         "(run 'modan rig' or set modan:role)")
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.customLayerData = {"modanPreset": {
        "name": name, "sourceCharacter": source, "sourceMass_kg": float(character.total_mass_kg),
        "sourceSkeletonHeight_m": float(skeleton_height_m(character)), "version": 1}}
    root = Sdf.PrimSpec(layer, PRESET_PREFIX + name, Sdf.SpecifierClass)
    root.documentation = (f"MODAN studio preset '{name}'. Characters inherit Character and Roles/<role>; "
                          "modan: values compose live, modanPreset: values are baked per character by "
                          "'modan preset apply'.")
    Sdf.PrimSpec(root, "Character", Sdf.SpecifierClass)
    roles = Sdf.PrimSpec(root, "Roles", Sdf.SpecifierClass)
    for v in values:
        Sdf.PrimSpec(roles, Tf.MakeValidIdentifier(v.role), Sdf.SpecifierClass)
    stage = Usd.Stage.Open(layer)
    env = character.environment
    prim = stage.GetPrimAtPath(root.path.AppendChild("Character"))
    prim.ApplyAPI("ModanCharacterAPI")
    for attr, value in zip(LIVE_CHARACTER_ATTRS[:-1], (env.gravity_mps2, env.static_friction, env.dynamic_friction,
                                                       env.relaxation, env.epsilon), strict=True):
        _set(prim, attr, F.Float, float(value))
    _set(prim, "modan:preset", F.Token, name, uniform=True)
    for v in values:
        _author_role(stage.GetPrimAtPath(roles.path.AppendChild(Tf.MakeValidIdentifier(v.role))), v)
    return layer, skipped


def export_preset(character_path: str | os.PathLike[str], output_path: str | os.PathLike[str], *,
                  prim_path: str | None = None, name: str | None = None) -> tuple[Preset, list[str]]:
    """Write the preset of a character to a new file (``modan preset export``).

    Args:
        character_path: A stage whose character has link attributes and roles.
        output_path: The preset file to write (``.usda`` or ``.usdc``).
        prim_path: The SkelRoot (default: the first one).
        name: Preset name (default: the output file's stem).

    Returns:
        The preset as read back, and the links left out.
    """
    name = Tf.MakeValidIdentifier(name or Path(output_path).stem)
    character = read_character(open_stage(character_path), prim_path, require_links=True)
    layer, skipped = preset_layer(character, name, source=Path(character_path).name)
    save_layer_atomic(layer, output_path)
    return load_preset(output_path), skipped


def load_preset(path: str | os.PathLike[str]) -> Preset:
    """Read a preset layer: its class and its roles.

    Raises:
        StageError: If the file is missing, not USD, or holds no ``ModanPreset_`` class.
    """
    open_stage(path)  # the common messages for missing and unreadable files
    layer = Sdf.Layer.FindOrOpen(str(Path(path).resolve()))
    classes = [p for p in layer.rootPrims if p.specifier == Sdf.SpecifierClass and p.name.startswith(PRESET_PREFIX)]
    if len(classes) != 1:
        found = ", ".join(p.name for p in classes) or "none"
        raise StageError(f"'{path}' is not a MODAN preset: it needs exactly one class {PRESET_PREFIX}<name> "
                         f"at its root (found: {found}); make one with 'modan preset export'")
    root = classes[0]
    roles: dict[str, Sdf.Path] = {}
    joint_types: dict[str, str] = {}
    roles_spec = root.nameChildren.get("Roles")
    for spec in roles_spec.nameChildren if roles_spec else []:
        role_attr = spec.attributes.get(NS + "role")
        role = str(role_attr.default) if role_attr else spec.name
        roles[role] = spec.path
        type_attr = spec.attributes.get(NS + "jointType")
        joint_types[role] = str(type_attr.default) if type_attr else ""
    if not roles:
        raise StageError(f"preset '{path}' has no role classes under {root.path}/Roles")
    return Preset(Path(path), root.name[len(PRESET_PREFIX):], root.path, roles, joint_types)
