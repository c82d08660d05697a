"""Stages for motion reuse: imported BVH characters, motions read back for export, retargeted motion layers.

An imported BVH becomes a character with its SkelAnimation; a stage's bound
motion is read back on a uniform grid for ``modan export-bvh``; ``modan
retarget`` and ``modan exaggerate`` write their motions as layers over a
character's stage.

What the import keeps of the BVH file, for a faithful export, sits on the
Skeleton prim as custom attributes (plain USD; no schema needed):

=========================  ==========  ==================================================
attribute                  type        meaning
=========================  ==========  ==================================================
``bvh:jointNames``         string[]    the file's joint names, in skeleton order
``bvh:channels``           string[]    each joint's channels, space separated, file order
``bvh:endSiteCounts``      int[]       End Sites per joint
``bvh:endSiteOffsets``     double3[]   their offsets in the joint frame, m
``bvh:metersPerUnit``      double      the file's length unit, m
``bvh:source``             string      the file name
=========================  ==========  ==================================================
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdSkel, Vt

from modan_usd.character.annotations import StoredPin
from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import KinematicModel, build_model
from modan_usd.reuse.bvh_export import BvhLayout
from modan_usd.reuse.bvh_import import BvhImport
from modan_usd.usd.annotations_io import write_pins
from modan_usd.usd.character_reader import find_skel_root, read_character, read_skeleton
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import read_motion, sample_times, write_motion
from modan_usd.usd.rig import anchored_layer, copy_layer_metadata
from modan_usd.usd.stage_io import new_stage, save_layer_atomic

F = Sdf.ValueTypeNames
MOTION_PATH = "Animations/Motion"


def _custom(prim: Usd.Prim, name: str, type_name: Sdf.ValueTypeName, value: object) -> None:
    prim.CreateAttribute(name, type_name, True, Sdf.VariabilityUniform).Set(value)


def bvh_stage(imported: BvhImport, *, source: str = "") -> Usd.Stage:
    """An in-memory stage with the imported character (UsdSkel + MODAN links + meshes) and its motion.

    The stage is Y up, in metres, with ``timeCodesPerSecond`` the motion's
    frame rate; the motion is ``<SkelRoot>/Animations/Motion``, bound to the skeleton.

    Args:
        imported: The import (:func:`modan_usd.reuse.bvh_import.import_bvh`).
        source: The BVH file name, recorded on the skeleton.

    Returns:
        The stage (save it with :func:`modan_usd.usd.stage_io.save_stage_as`).
    """
    character = imported.character
    stage = new_stage(up_axis="Y", meters_per_unit=1.0, time_codes_per_second=imported.fps)
    root = write_character(stage, character, with_meshes=True)
    kin = build_model(character)
    write_motion(stage, kin, imported.times, imported.Q, root.GetPath().AppendPath(MOTION_PATH))
    stage.SetStartTimeCode(float(imported.times[0]))
    stage.SetEndTimeCode(float(imported.times[-1]))
    skel = read_skeleton(stage).skeleton.GetPrim()
    ends = [np.asarray(e).reshape(-1, 3) for e in imported.end_sites]
    _custom(skel, "bvh:jointNames", F.StringArray, Vt.StringArray(list(imported.bvh_names)))
    _custom(skel, "bvh:channels", F.StringArray, Vt.StringArray([" ".join(c) for c in imported.channels]))
    _custom(skel, "bvh:endSiteCounts", F.IntArray, Vt.IntArray([len(e) for e in ends]))
    offsets = np.concatenate(ends) if any(len(e) for e in ends) else np.zeros((0, 3))
    _custom(skel, "bvh:endSiteOffsets", F.Double3Array, Vt.Vec3dArray.FromNumpy(offsets.astype(float)))
    _custom(skel, "bvh:metersPerUnit", F.Double, float(imported.units.meters_per_unit))
    _custom(skel, "bvh:source", F.String, source)
    return stage


def bvh_layout(stage: Usd.Stage, prim_path: str | None = None) -> BvhLayout | None:
    """What the skeleton remembers of its BVH file, or ``None`` (not imported from BVH, or inconsistent)."""
    skel = read_skeleton(stage, prim_path)
    prim = skel.skeleton.GetPrim()

    def get(name: str) -> object:
        attr = prim.GetAttribute(name)
        return attr.Get() if attr and attr.HasAuthoredValue() else None

    names, channels, counts = get("bvh:jointNames"), get("bvh:channels"), get("bvh:endSiteCounts")
    offsets, mpu = get("bvh:endSiteOffsets"), get("bvh:metersPerUnit")
    n = len(skel.joints)
    if names is None or channels is None or counts is None or mpu is None:
        return None
    if len(names) != n or len(channels) != n or len(counts) != n:
        return None
    offsets = np.array(offsets if offsets is not None else [], dtype=float).reshape(-1, 3)
    if int(sum(counts)) != len(offsets):
        return None
    splits = np.split(offsets, np.cumsum(list(counts))[:-1]) if n else []
    return BvhLayout(tuple(str(x) for x in names), tuple(tuple(str(c).split()) for c in channels),
                     tuple(splits), float(mpu))


def read_stage_motion(stage: Usd.Stage, prim_path: str | None = None, *,
                      require_links: bool = False) -> tuple[Character, KinematicModel, np.ndarray, np.ndarray, float]:
    """A stage's character and its bound motion on a uniform grid of whole time codes.

    Sparse or fractional samples are evaluated by UsdSkel at every time code
    between the first and the last sample.

    Returns:
        ``(character, kin, times, Q, fps)``: times in time codes, ``fps`` the
        stage's time codes per second.
    """
    character = read_character(stage, prim_path, require_links=require_links)
    kin = build_model(character)
    samples = sample_times(stage, prim_path)
    if samples.size >= 2:
        grid = np.arange(np.ceil(samples[0] - 1e-9), np.floor(samples[-1] + 1e-9) + 0.5, 1.0)
        times = grid if grid.size >= 2 else samples
    else:
        times = samples if samples.size else np.array([stage.GetStartTimeCode()])
    times, Q = read_motion(stage, kin, times, prim_path)
    return character, kin, times, Q, float(stage.GetTimeCodesPerSecond())


def write_motion_layer(input_path: str | os.PathLike[str], output_path: str | os.PathLike[str],
                       kin: KinematicModel, times: np.ndarray, Q: np.ndarray, *, anim_name: str,
                       fps: float | None = None, pins: list[StoredPin] | None = None,
                       prim_path: str | None = None) -> Path:
    """Write a motion as a new layer over a character's stage.

    The layer sublayers ``input_path`` by a relative path, copies its layer
    metadata, holds a new SkelAnimation ``<SkelRoot>/Animations/<anim_name>``
    bound to the skeleton (and the contacts as ``ModanPin`` prims), and is
    saved atomically; the input is never written.

    Args:
        input_path: The character's stage.
        output_path: The new layer (``.usda``, ``.usdc`` or ``.usd``).
        kin: The character's kinematic model.
        times: (F,) time codes.
        Q: (F, nq) configurations.
        anim_name: Name of the SkelAnimation prim.
        fps: Time codes per second of the layer (default: the input's).
        pins: Contacts to record (kind ``contact``).
        prim_path: SkelRoot path.

    Returns:
        The written path.
    """
    from modan_usd.usd.stage_io import open_stage

    source = open_stage(input_path)
    layer = anchored_layer(output_path)
    layer.subLayerPaths.append(os.path.relpath(Path(input_path).resolve(), Path(output_path).resolve().parent))
    copy_layer_metadata(source.GetRootLayer(), layer)
    if fps is not None:
        layer.timeCodesPerSecond = float(fps)
        layer.framesPerSecond = float(fps)
    stage = Usd.Stage.Open(layer)
    stage.SetEditTarget(stage.GetRootLayer())
    root = find_skel_root(stage, prim_path)
    anim_path = root.GetPath().AppendPath(f"Animations/{anim_name}")
    write_motion(stage, kin, times, Q, anim_path, bind=False)
    skel = read_skeleton(stage, prim_path)
    UsdSkel.BindingAPI.Apply(skel.skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([anim_path])
    stage.SetStartTimeCode(float(times[0]))
    stage.SetEndTimeCode(float(times[-1]))
    if pins:
        write_pins(stage, root, kin.character, pins)
    return save_layer_atomic(layer, output_path)
