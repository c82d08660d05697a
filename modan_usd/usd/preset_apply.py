"""``modan preset apply``: make a character take a studio preset through USD composition.

The apply layer (``--layer`` or ``-o``)::

    (subLayers = [@preset.usda@])                       the preset's classes join the layer stack
    over "<root>" (prepend references = @character.usda@</<root>>)
        ... over "<SkelRoot>" (prepend inherits = </ModanPreset_x/Character>)
            over "Links" { over "<link>" (prepend inherits = [</ModanPreset_x/Roles/<role>>,
                                                                </_ModanScaled_<SkelRoot>/<link>>]) }
    class "_ModanScaled_<SkelRoot>" { class "<link>" { mass, centre of mass, inertia, max torque } }

Why a reference and not a sublayer: every value of a base character is a
local opinion, and local opinions in any layer of the layer stack beat
inherits (LIVRPS). Through a reference the character's own values become
weaker than the preset classes, so the preset wins; local opinions in this
layer or in any stronger layer (per-character overrides) still beat it.

Live: the preset's ``modan:`` values (limits, stiffness weight, importance,
environment). Baked at apply time into the ``_ModanScaled_`` class: mass,
centre of mass, inertia and maximum torque, from the composed
``modanPreset:`` ratios and this character's mass and skeleton height.
Re-running apply on the same layer refreshes them and keeps everything else
in the layer (e.g. overrides).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd

from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import build_model
from modan_usd.character.preset_values import canonical_rotations, scale_link, scale_masses, skeleton_height_m
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_reader import find_skel_root, read_character
from modan_usd.usd.presets import NS, PRESET_PREFIX, Preset, load_preset
from modan_usd.usd.rig import anchored_layer, copy_layer_metadata
from modan_usd.usd.stage_io import open_layer, open_stage, save_layer_atomic

SCALED_PREFIX = "_ModanScaled_"
F = Sdf.ValueTypeNames


@dataclass(frozen=True)
class ApplyReport:
    """What ``apply_preset`` did.

    Attributes:
        layer: The apply layer written.
        preset: The preset.
        character: The character as composed through the apply layer.
        matched: Links that take the preset.
        no_role: Links whose role the preset lacks (they keep their own values).
        joint_type_differs: Links whose joint type differs from the preset role's (they keep their own values).
        total_mass_kg: The character's total mass (kept), kg.
        skeleton_height_m: The size the preset was scaled by, m.
    """

    layer: Path
    preset: Preset
    character: Character
    matched: tuple[str, ...]
    no_role: tuple[str, ...]
    joint_type_differs: tuple[str, ...]
    total_mass_kg: float
    skeleton_height_m: float


def _ours(path: Sdf.Path) -> bool:
    root = str(path).lstrip("/")
    return root.startswith(PRESET_PREFIX) or root.startswith(SCALED_PREFIX)


def _set_inherits(spec: Sdf.PrimSpec, arcs: list[Sdf.Path]) -> None:
    """Replace this command's inherit arcs on a spec (others are kept, ours go first)."""
    old = spec.GetInfo("inheritPaths")
    new = Sdf.PathListOp()
    if old.isExplicit:
        new.explicitItems = arcs + [p for p in old.explicitItems if not _ours(p)]
    else:
        new.prependedItems = arcs + [p for p in old.prependedItems if not _ours(p)]
        new.appendedItems = [p for p in old.appendedItems if not _ours(p)]
        new.deletedItems = [p for p in old.deletedItems if not _ours(p)]
    if new.isExplicit or new.prependedItems or new.appendedItems or new.deletedItems:
        spec.SetInfo("inheritPaths", new)
    elif spec.HasInfo("inheritPaths"):
        spec.ClearInfo("inheritPaths")


def _prepend_reference(layer: Sdf.Layer, spec: Sdf.PrimSpec, reference: Sdf.Reference, target: Path) -> None:
    old = spec.GetInfo("references")

    def same(ref: Sdf.Reference) -> bool:
        return Path(layer.ComputeAbsolutePath(ref.assetPath)).resolve() == target and ref.primPath == reference.primPath

    new = Sdf.ReferenceListOp()
    new.prependedItems = [reference] + [r for r in old.prependedItems if not same(r)]
    new.appendedItems = [r for r in old.appendedItems if not same(r)]
    spec.SetInfo("references", new)


def _is_preset(layer_path: str) -> bool:
    try:
        layer = Sdf.Layer.FindOrOpen(layer_path)
    except Tf.ErrorException:  # an unreadable sublayer is not ours to judge; leave it in place
        return False
    return layer is not None and any(p.specifier == Sdf.SpecifierClass and p.name.startswith(PRESET_PREFIX)
                                     for p in layer.rootPrims)


def _work_layer(layer_path: Path, fresh: bool) -> Sdf.Layer:
    """The apply layer in memory: a copy of the existing one (unless ``fresh``), anchored in its folder."""
    work = anchored_layer(layer_path)
    if not fresh and layer_path.exists():
        work.TransferContent(open_layer(layer_path, f"--layer '{layer_path}'"))
    return work


def _link_prims(root: Usd.Prim) -> dict[str, Usd.Prim]:
    found: dict[str, Usd.Prim] = {}
    for prim in Usd.PrimRange(root):
        if "ModanLinkAPI" in prim.GetAppliedSchemas():
            found.setdefault(str(prim.GetAttribute("modan:joint").Get() or ""), prim)
    return found


def _check_inputs(stage: Usd.Stage, links: dict[str, Usd.Prim], layer_path: Path, preset: Preset) -> None:
    target = layer_path.resolve()
    if target == preset.path.resolve():
        raise InputError(f"the apply layer '{layer_path}' is the preset file; choose another layer")
    used = {Path(layer.realPath).resolve() for layer in stage.GetUsedLayers() if layer.realPath}
    if target in used:
        raise InputError(f"the apply layer '{layer_path}' is one of the character's own layers; presets never "
                         "write into a character's layers")
    applied = [p for p in links.values() if p.GetAttribute(NS + "massFraction").IsValid()]
    if applied:
        raise InputError(f"{applied[0].GetPath()} already takes a preset through composition; apply presets to "
                         "the base character (the file that layer references) instead")


def _author_arcs(work: Sdf.Layer, char_stage: Usd.Stage, char_abs: Path, skel_root: Usd.Prim, base: Character,
                 links: dict[str, Usd.Prim], preset: Preset) -> tuple[dict[int, Sdf.Path], list[str], list[str]]:
    """Sublayer the preset, reference the character, inherit the classes; an empty scaled class per match.

    Returns:
        Link index -> its (empty) scaled class, links without a preset role, links of another joint type.
    """
    folder = Path(work.realPath or work.identifier).parent
    for p in list(work.subLayerPaths):
        resolved = work.ComputeAbsolutePath(p)
        if Path(resolved).resolve() == char_abs or _is_preset(resolved):
            work.subLayerPaths.remove(p)
    work.subLayerPaths.insert(0, os.path.relpath(preset.path.resolve(), folder))
    copy_layer_metadata(char_stage.GetRootLayer(), work)
    for root in char_stage.GetPseudoRoot().GetChildren():
        reference = Sdf.Reference(os.path.relpath(char_abs, folder), root.GetPath())
        _prepend_reference(work, Sdf.CreatePrimInLayer(work, root.GetPath()), reference, char_abs)
    _set_inherits(Sdf.CreatePrimInLayer(work, skel_root.GetPath()), [preset.class_path.AppendChild("Character")])
    scaled_name = SCALED_PREFIX + Tf.MakeValidIdentifier(skel_root.GetName())
    if work.GetPrimAtPath("/" + scaled_name):
        del work.rootPrims[scaled_name]
    scaled = Sdf.PrimSpec(work, scaled_name, Sdf.SpecifierClass)
    scaled.documentation = "Generated by 'modan preset apply': size-dependent preset values baked for this character."
    matched: dict[int, Sdf.Path] = {}
    no_role, differs = [], []
    for i, link in enumerate(base.links):
        role_type = preset.joint_types.get(link.role)
        if role_type is None:
            no_role.append(link.name)
        elif role_type not in (link.joint_type, ""):
            differs.append(link.name)
        else:
            child_name, n = Tf.MakeValidIdentifier(link.name), 1
            while child_name in scaled.nameChildren:
                child_name, n = f"{Tf.MakeValidIdentifier(link.name)}_{n}", n + 1
            matched[i] = Sdf.PrimSpec(scaled, child_name, Sdf.SpecifierClass).path
        spec = Sdf.CreatePrimInLayer(work, links[link.joint_path].GetPath())
        _set_inherits(spec, [preset.roles[link.role], matched[i]] if i in matched else [])
    return matched, no_role, differs


def _ratio(prim: Usd.Prim, name: str) -> object:
    value = prim.GetAttribute(NS + name).Get()
    if value is None:
        raise StageError(f"{prim.GetPath()} has no {NS}{name} from its preset role; re-export the preset")
    return value


def _bake(stage: Usd.Stage, base: Character, link_paths: dict[int, Sdf.Path], matched: dict[int, Sdf.Path],
          total_mass_kg: float, height_m: float) -> None:
    """Author the size-dependent values of every matched link into its scaled class (the stage's edit target)."""
    prims = {i: stage.GetPrimAtPath(path) for i, path in link_paths.items()}
    fractions = {i: float(_ratio(prims[i], "massFraction")) for i in matched}
    masses = scale_masses(fractions, np.array([link.mass_kg for link in base.links]), total_mass_kg)
    canon = canonical_rotations(base)
    for i, class_path in matched.items():
        axes = _ratio(prims[i], "principalAxes")
        values = scale_link(masses[i], np.array(_ratio(prims[i], "centerOfMassPerHeight")),
                            np.array(_ratio(prims[i], "inertiaPerMassHeight2")),
                            np.array([*axes.GetImaginary(), axes.GetReal()]),
                            float(_ratio(prims[i], "maxTorquePerMassHeight")), canon[i],
                            total_mass_kg=total_mass_kg, height_m=height_m)
        q = values.principal_axes_xyzw
        target = stage.GetPrimAtPath(class_path)
        for name, type_name, value in (
            ("modan:mass", F.Float, values.mass_kg),
            ("modan:centerOfMass", F.Point3f, Gf.Vec3f(*map(float, values.com_m))),
            ("modan:diagonalInertia", F.Float3, Gf.Vec3f(*map(float, values.moments_kgm2))),
            ("modan:principalAxes", F.Quatf, Gf.Quatf(float(q[3]), Gf.Vec3f(*map(float, q[:3])))),
            ("modan:maxTorque", F.Float, values.max_torque_nm),
        ):
            target.CreateAttribute(name, type_name, False).Set(value)


def apply_preset(preset_path: str | os.PathLike[str], character_path: str | os.PathLike[str],
                 layer_path: str | os.PathLike[str], *, fresh: bool = False,
                 prim_path: str | None = None) -> ApplyReport:
    """Make a character take a preset through composition, writing only ``layer_path``.

    Args:
        preset_path: A layer written by ``modan preset export``.
        character_path: The base character (never written).
        layer_path: The apply layer; an existing one keeps its other opinions unless ``fresh``.
        fresh: Start the layer from scratch (``-o``).
        prim_path: The SkelRoot (default: the first one).

    Returns:
        The report, with the character as composed through the new layer.
    """
    preset = load_preset(preset_path)
    layer_path = Path(layer_path)
    char_stage = open_stage(character_path)
    base = read_character(char_stage, prim_path, require_links=True)
    skel_root = find_skel_root(char_stage, prim_path)
    links = _link_prims(skel_root)
    _check_inputs(char_stage, links, layer_path, preset)
    total_mass, height = base.total_mass_kg, skeleton_height_m(base)
    work = _work_layer(layer_path, fresh)
    matched, no_role, differs = _author_arcs(work, char_stage, Path(character_path).resolve(), skel_root,
                                             base, links, preset)
    stage = Usd.Stage.Open(work)
    stage.SetEditTarget(stage.GetRootLayer())
    _bake(stage, base, {i: links[base.links[i].joint_path].GetPath() for i in matched}, matched, total_mass, height)
    composed = read_character(stage, str(skel_root.GetPath()), require_links=True)
    build_model(composed)
    save_layer_atomic(work, layer_path)
    registered = Sdf.Layer.Find(str(layer_path.resolve()))
    if registered is not None:
        registered.Reload(True)
    return ApplyReport(layer_path, preset, composed, tuple(base.links[i].name for i in matched), tuple(no_role),
                       tuple(differs), total_mass, height)
