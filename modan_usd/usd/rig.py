"""``modan rig``: give an existing UsdSkel character MODAN link attributes, non-destructively.

The output is a new layer that sublayers the input (by a relative path) and
holds only additions: ``ModanCharacterAPI`` on the SkelRoot and a ``Links``
scope under it with one ``ModanLinkAPI`` prim per joint. The skeleton, its
animation and the skinned meshes are not touched. The estimates come from
:mod:`modan_usd.character.rig_roles` (roles) and
:mod:`modan_usd.character.rig_estimate` (attributes); ``docs/presets.md``
describes both.
"""

from __future__ import annotations

import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel

from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.character.rig_estimate import (
    BMI_KG_M2,
    LinkSource,
    check_size,
    choose_preset,
    estimate_height_m,
    estimate_links,
)
from modan_usd.character.rig_roles import RoleGuess, guess_roles
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_reader import SkeletonData, bare_links, read_character, read_skeleton, to_numpy
from modan_usd.usd.character_writer import author_character_api, author_link
from modan_usd.usd.stage_io import open_stage, save_layer_atomic

LAYER_METADATA = ("upAxis", "metersPerUnit", "kilogramsPerUnit", "timeCodesPerSecond", "framesPerSecond",
                  "startTimeCode", "endTimeCode", "defaultPrim")


@dataclass(frozen=True)
class RigResult:
    """What ``modan rig`` estimated.

    Attributes:
        character: The rigged character (as read back from the output).
        skel_root: Path of the SkelRoot.
        dof: The humanoid preset the attributes came from.
        height_m: Standing height used, m, and ``height_source`` its origin.
        height_source: ``"geometry"``, ``"joints"`` or ``"given"``.
        mass_source: ``"height"`` (BMI rule) or ``"given"``.
        roles: Role guess per link.
        sources: Estimate sources per link.
        skinned_points: Number of skinned points used.
    """

    character: Character
    skel_root: str
    dof: int
    height_m: float
    height_source: str
    mass_source: str
    roles: tuple[RoleGuess, ...]
    sources: tuple[LinkSource, ...]
    skinned_points: int


def skinned_rest_points(skel: SkeletonData) -> tuple[np.ndarray, np.ndarray]:
    """Points of the meshes skinned to ``skel``, deformed to the rest pose, in the world (m).

    Linear blend skinning with the skeleton's rest and bind transforms; each
    point's owner is the joint with the largest weight.

    Returns:
        (k, 3) points in m and (k,) owner joint indices.
    """
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(skel.skel_root)
    cache.Populate(root, Usd.TraverseInstanceProxies())
    query = cache.GetSkelQuery(skel.skeleton)
    rest = to_numpy(query.ComputeJointSkelTransforms(Usd.TimeCode.Default(), True))
    bind_attr = skel.skeleton.GetBindTransformsAttr().Get()
    bind = to_numpy(bind_attr) if bind_attr is not None and len(bind_attr) == len(rest) else rest
    skin = np.einsum("nij,njk->nik", rest, np.linalg.inv(bind))
    M_world = to_numpy(UsdGeom.Xformable(skel.skeleton.GetPrim()).ComputeLocalToWorldTransform(
        Usd.TimeCode.Default()))
    index = {joint: i for i, joint in enumerate(skel.joints)}
    all_points, all_owners = [], []
    for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
        if binding.GetSkeleton().GetPrim() != skel.skeleton.GetPrim():
            continue
        for target in binding.GetSkinningTargets():
            prim = target.GetPrim()
            attr = UsdGeom.PointBased(prim).GetPointsAttr() if prim.IsA(UsdGeom.PointBased) else None
            if attr is None:
                continue
            value = attr.Get(Usd.TimeCode.Default())
            value = attr.Get(Usd.TimeCode.EarliestTime()) if value is None else value
            ok = value is not None and len(value) > 0
            influences = target.ComputeJointInfluences(Usd.TimeCode.Default()) if ok else None
            if not influences:
                continue
            points = np.array(value, dtype=float)
            k = target.GetNumInfluencesPerComponent()
            joints = np.array(influences[0], dtype=int).reshape(-1, k)
            weights = np.array(influences[1], dtype=float).reshape(-1, k)
            if len(joints) == 1:  # constant interpolation: one set for every point
                joints, weights = np.repeat(joints, len(points), 0), np.repeat(weights, len(points), 0)
            order = target.GetJointOrder()
            if order:
                lookup = np.array([index.get(str(j), -1) for j in order])
                joints = lookup[np.clip(joints, 0, len(lookup) - 1)]
            if len(joints) != len(points) or (joints < 0).any() or (joints >= len(skin)).any():
                continue
            P = np.c_[points, np.ones(len(points))] @ to_numpy(target.GetGeomBindTransform()).T
            deformed = np.einsum("pk,pkij,pj->pi", weights, skin[joints], P)
            deformed /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
            all_points.append(deformed @ M_world.T)
            all_owners.append(joints[np.arange(len(joints)), weights.argmax(axis=1)])
    if not all_points:
        return np.zeros((0, 3)), np.zeros(0, dtype=int)
    mpu = float(UsdGeom.GetStageMetersPerUnit(skel.skel_root.GetStage()))
    return np.vstack(all_points)[:, :3] * mpu, np.concatenate(all_owners)


def _refuse_rigged(root: Usd.Prim) -> None:
    rigged = [p for p in Usd.PrimRange(root) if "ModanLinkAPI" in p.GetAppliedSchemas()]
    if rigged:
        raise StageError(f"SkelRoot {root.GetPath()} already has MODAN link prims ({rigged[0].GetPath()} ...); "
                         "'modan rig' works on plain UsdSkel characters")


def estimate_rig(stage: Usd.Stage, prim_path: str | None = None, *, dof: int | None = None,
                 mass_kg: float | None = None, height_m: float | None = None) -> RigResult:
    """Estimate every MODAN attribute of a UsdSkel character (nothing is authored).

    Args:
        stage: The input stage.
        prim_path: The SkelRoot (default: the first one).
        dof: Preset to take attributes from (default: the best match by role).
        mass_kg: Body mass (default: ``BMI_KG_M2 * height^2``).
        height_m: Standing height (default: from the skinned geometry or the joints).

    Returns:
        The estimate; ``character`` holds the links to author.
    """
    skel = read_skeleton(stage, prim_path)
    _refuse_rigged(skel.skel_root)
    up = "Z" if str(UsdGeom.GetStageUpAxis(stage)) == "Z" else "Y"
    bare = Character(name=skel.skel_root.GetName(), links=tuple(bare_links(skel)), up_axis=up,
                     meters_per_skel_unit=skel.meters_per_skel_unit, T_world_skel=skel.T_world_skel)
    kin = build_model(bare)
    T_world = link_placements(kin, kin.neutral())
    parents = np.array([link.parent for link in bare.links])
    roles = guess_roles(list(bare.link_names), parents, T_world[:, :3, 3], bare.up_vector)
    dof = dof or choose_preset([g.role for g in roles])
    points, owners = skinned_rest_points(skel)
    height_source = "given"
    if height_m is None:
        height_m, height_source = estimate_height_m(points, T_world[:, :3, 3], bare.up_vector, dof)
    if height_source != "given" and (not np.isfinite(height_m) or height_m < 1e-3):
        raise InputError(f"cannot estimate the height of {skel.skel_root.GetPath()} (it has no extent); "
                         "give --height")
    check_size(height_m, mass_kg, height_reason="--height" if height_source == "given" else
               f"estimated from the {height_source}; give --height")
    mass_source = "given" if mass_kg is not None else "height"
    mass_kg = float(mass_kg) if mass_kg is not None else BMI_KG_M2 * height_m**2
    links, sources = estimate_links(list(bare.links), T_world, [g.role for g in roles], points, owners,
                                    dof=dof, total_mass_kg=mass_kg, height_m=height_m)
    character = bare.with_(links=tuple(links), preset=f"humanoid{dof}")
    return RigResult(character, str(skel.skel_root.GetPath()), dof, float(height_m), height_source,
                     mass_source, tuple(roles), tuple(sources), len(points))


def anchored_layer(output_path: str | os.PathLike[str]) -> Sdf.Layer:
    """A new in-memory layer whose identifier sits in the output's folder.

    Relative asset paths authored in it resolve exactly as they will in the
    saved file; nothing touches the disk until
    :func:`~modan_usd.usd.stage_io.save_layer_atomic` writes it.

    Raises:
        InputError: For a ``.usdz`` or non-USD name, or a missing or read-only folder.
    """
    path = Path(output_path)
    suffix = path.suffix.lower()
    if suffix not in (".usda", ".usdc", ".usd"):
        raise InputError(f"'{path}' must be a .usda, .usdc or .usd layer (a .usdz package cannot be edited)")
    folder = path.resolve().parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise InputError(f"cannot write '{path}': folder '{folder}' does not exist or is not writable")
    anchor = folder / f".{path.stem}.{uuid.uuid4().hex}{suffix}"
    return Sdf.Layer.New(Sdf.FileFormat.FindByExtension(suffix[1:]), str(anchor))


def copy_layer_metadata(source: Sdf.Layer, target: Sdf.Layer) -> None:
    """Carry units, up axis, time and default prim (not composed through arcs) to ``target`` where unset."""
    for key in LAYER_METADATA:
        if source.pseudoRoot.HasInfo(key) and not target.pseudoRoot.HasInfo(key):
            target.pseudoRoot.SetInfo(key, source.pseudoRoot.GetInfo(key))
    if not target.pseudoRoot.HasInfo("kilogramsPerUnit"):
        target.pseudoRoot.SetInfo("kilogramsPerUnit", 1.0)


def _prim_names(names: tuple[str, ...]) -> list[str]:
    out: list[str] = []
    for name in names:
        base = Tf.MakeValidIdentifier(name)
        candidate, n = base, 1
        while candidate in out:
            candidate, n = f"{base}_{n}", n + 1
        out.append(candidate)
    return out


def rig_file(input_path: str | os.PathLike[str], output_path: str | os.PathLike[str], *,
             prim_path: str | None = None, dof: int | None = None, mass_kg: float | None = None,
             height_m: float | None = None) -> RigResult:
    """Rig ``input_path`` and write the additions to a new layer at ``output_path``.

    The input is only read; the output sublayers it. The result is read back
    (every joint must have a link) and turned into a Pinocchio model before
    anything is written.

    Returns:
        The estimate, with ``character`` read back from the composed output.
    """
    source = open_stage(input_path)
    result = estimate_rig(source, prim_path, dof=dof, mass_kg=mass_kg, height_m=height_m)
    layer = anchored_layer(output_path)
    layer.subLayerPaths.append(os.path.relpath(Path(input_path).resolve(), Path(output_path).resolve().parent))
    copy_layer_metadata(source.GetRootLayer(), layer)
    stage = Usd.Stage.Open(layer)
    stage.SetEditTarget(stage.GetRootLayer())
    root = stage.GetPrimAtPath(result.skel_root)
    author_character_api(root, result.character)
    names = [c.GetName() for c in root.GetAllChildren()]
    scope_name = next(n for n in ("Links", "ModanLinks", "ModanLinks_1") if n not in names)
    scope = UsdGeom.Scope.Define(stage, root.GetPath().AppendChild(scope_name))
    for link, prim_name in zip(result.character.links, _prim_names(result.character.link_names), strict=True):
        author_link(UsdGeom.Scope.Define(stage, scope.GetPath().AppendChild(prim_name)).GetPrim(), link)
    readback = read_character(stage, result.skel_root, require_links=True)
    build_model(readback)
    save_layer_atomic(layer, output_path)
    return RigResult(readback, result.skel_root, result.dof, result.height_m, result.height_source,
                     result.mass_source, result.roles, result.sources, result.skinned_points)
