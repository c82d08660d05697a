"""Recorded spans as USD layers: one sublayer per span, muted with USD layer muting, kept by merging.

The viewer (``docs/viewer.md``, *Recording model*) puts each recorded span
in its own anonymous layer, a sublayer of the stage's **session layer**, so
it is stronger than the recording layer (the stage's root, the user's
``--layer``) and every layer under it; the base layer is never written.
A span layer holds only the bound animation's ``translations`` and
``rotations`` time samples: the whole motion as shown with that span on
top (time samples of a stronger layer hide every weaker sample of the
attribute, so a layer cannot hold a span's frames alone). Hence:

* ``stage.MuteLayer`` on a span layer hides it (the next layer's motion
  shows) and unmuting shows it again (:func:`set_span_muted`);
* the strongest unmuted span layer decides the shown motion;
  :func:`merge_span_into` copies its samples into the root ("keep"), and
  :func:`save_flattened` writes root plus that layer as one file, leaving
  the layers in memory as they were.

The handles returned by :func:`new_span_layer` are ``Sdf.Layer`` objects;
callers treat them as opaque and keep them alive (an anonymous layer lives
as long as a reference to it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from pxr import Sdf, Usd, Vt

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.character.pose import q_to_local
from modan_usd.errors import StageError
from modan_usd.usd.motion_io import animation_of, sample_times
from modan_usd.usd.stage_io import save_layer_atomic, tf_error_detail

MOTION_ATTRIBUTES = ("translations", "rotations")
F = Sdf.ValueTypeNames
_TYPES = {"translations": F.Float3Array, "rotations": F.QuatfArray}


def animated_prim_path(stage: Usd.Stage) -> Sdf.Path:
    """The bound SkelAnimation that span layers override.

    Raises:
        StageError: When the character has no bound animation with samples (write the motion first).
    """
    anim = animation_of(stage)
    if anim is None or sample_times(stage).size == 0:
        raise StageError("the character has no bound animation with time samples to record over")
    return anim.GetPath()


def new_span_layer(stage: Usd.Stage, label: str = "span") -> Any:
    """A new empty span layer, inserted as the strongest sublayer of the stage's session layer."""
    safe = "".join(c if c.isalnum() else "_" for c in label) or "span"
    layer = Sdf.Layer.CreateAnonymous(f"modan_span_{safe}.usda")
    # a sublayer whose time codes per second differ from the stage's is time-scaled by USD (a new layer has 24):
    # the stage's rate keeps the span's samples at the stage's time codes
    layer.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    layer.framesPerSecond = stage.GetFramesPerSecond()
    attach_span_layer(stage, layer)
    return layer


def attach_span_layer(stage: Usd.Stage, layer: Any) -> None:
    """Put a (detached) span layer back on top of the session layer's sublayers."""
    session = stage.GetSessionLayer()
    if layer.identifier not in session.subLayerPaths:
        session.subLayerPaths.insert(0, layer.identifier)


def detach_span_layer(stage: Usd.Stage, layer: Any) -> None:
    """Take a span layer out of the stage (unmuted first, so the stage keeps no stale mute)."""
    if stage.IsLayerMuted(layer.identifier):
        stage.UnmuteLayer(layer.identifier)
    session = stage.GetSessionLayer()
    if layer.identifier in session.subLayerPaths:
        session.subLayerPaths.remove(layer.identifier)


def span_layers(stage: Usd.Stage) -> list[str]:
    """Identifiers of the attached span layers, strongest first."""
    return [p for p in stage.GetSessionLayer().subLayerPaths if "modan_span_" in p]


def set_span_muted(stage: Usd.Stage, layer: Any, muted: bool) -> None:
    """Mute (hide) or unmute (show) a span layer with USD layer muting."""
    if muted:
        stage.MuteLayer(layer.identifier)
    else:
        stage.UnmuteLayer(layer.identifier)


def is_span_muted(stage: Usd.Stage, layer: Any) -> bool:
    """Whether the stage mutes a span layer."""
    return bool(stage.IsLayerMuted(layer.identifier))


def write_span_samples(layer: Any, anim_path: Sdf.Path, kin: KinematicModel, times: np.ndarray, Q: np.ndarray) -> None:
    """Replace a span layer's motion with ``Q`` at ``times`` (translations and rotations time samples).

    Args:
        layer: A span layer handle.
        anim_path: The bound animation (:func:`animated_prim_path`).
        kin: The character's kinematic model (the layout of ``q``).
        times: (F,) time codes.
        Q: (F, nq) the motion as shown with this span on top.
    """
    times = np.asarray(times, dtype=float)
    trans, quat = q_to_local(kin, np.atleast_2d(Q))
    values = {"translations": trans.astype(np.float32), "rotations": quat.astype(np.float32)}
    with Sdf.ChangeBlock():
        prim = Sdf.CreatePrimInLayer(layer, anim_path)
        for name in MOTION_ATTRIBUTES:
            path = anim_path.AppendProperty(name)
            spec = layer.GetAttributeAtPath(path) or Sdf.AttributeSpec(prim, name, _TYPES[name])
            for t in layer.ListTimeSamplesForPath(path):
                layer.EraseTimeSample(path, t)
            wrap = Vt.Vec3fArray if name == "translations" else Vt.QuatfArray
            for f, t in enumerate(times):
                layer.SetTimeSample(spec.path, float(t), wrap.FromNumpy(values[name][f]))


def _copy_motion(source: Any, target: Sdf.Layer) -> None:
    """Copy a span layer's motion attribute specs into ``target`` (replacing its samples there)."""
    paths: list[Sdf.Path] = []
    source.Traverse(Sdf.Path.absoluteRootPath, lambda p: paths.append(p) if p.IsPropertyPath() else None)
    with Sdf.ChangeBlock():
        for path in paths:
            if path.name not in MOTION_ATTRIBUTES:
                continue
            Sdf.CreatePrimInLayer(target, path.GetPrimPath())
            if not Sdf.CopySpec(source, path, target, path):
                raise StageError(f"could not copy {path} into the recording layer")


def strongest_unmuted(stage: Usd.Stage, layers: list[Any]) -> Any | None:
    """The first of ``layers`` (strongest first) the stage does not mute, or None."""
    return next((layer for layer in layers if not stage.IsLayerMuted(layer.identifier)), None)


def merge_span_into(stage: Usd.Stage, layer: Any) -> None:
    """Keep: copy a span layer's motion into the stage's root (recording) layer."""
    _copy_motion(layer, stage.GetRootLayer())


def _root_folder(root: Sdf.Layer) -> Path:
    return Path(root.realPath or root.identifier).resolve().parent


def flattened_layer(stage: Usd.Stage, top: Any | None, folder: Path | None = None) -> Sdf.Layer:
    """An anonymous copy of the root layer with the motion of span layer ``top`` (if any) merged in.

    Args:
        stage: The edit stage.
        top: The strongest unmuted span layer, or None.
        folder: Where the copy will be written; its relative sublayer paths are re-anchored there.
    """
    root = stage.GetRootLayer()
    out = Sdf.Layer.CreateAnonymous(f"flat{Path(root.identifier).suffix or '.usda'}")
    out.TransferContent(root)
    if top is not None:
        _copy_motion(top, out)
    if folder is not None and folder != _root_folder(root):
        anchored = []
        for sub in root.subLayerPaths:
            absolute = root.ComputeAbsolutePath(sub)
            anchored.append(os.path.relpath(absolute, folder) if absolute and Path(absolute).exists() else sub)
        out.subLayerPaths = anchored
    return out


def load_into_root(stage: Usd.Stage, path: str | os.PathLike[str]) -> None:
    """Replace the root (recording) layer's content with a saved layer's (restoring an autosave).

    Raises:
        StageError: When the file is not a readable layer (the root is unchanged).
    """
    try:
        source = Sdf.Layer.OpenAsAnonymous(str(Path(path).resolve()))
    except Exception as exc:  # pxr raises Tf.ErrorException for a damaged file
        raise StageError(f"'{path}' is not a readable USD layer: {tf_error_detail(exc)}") from None
    if source is None:
        raise StageError(f"'{path}' is not a readable USD layer")
    stage.GetRootLayer().TransferContent(source)


def save_flattened(stage: Usd.Stage, path: str | os.PathLike[str], top: Any | None) -> Path:
    """Write the root layer with ``top``'s motion merged in to ``path`` atomically (memory unchanged).

    Without a span layer this is the plain atomic save of the root. With one,
    the root itself stays as it was in memory (the spans stay undoable and
    mutable); a layer registered at ``path`` is reloaded by the save, so the
    root's content is put back when it is that layer. Saved into another
    folder than the root's (a "save as"), the relative sublayer paths are
    re-anchored there.
    """
    root = stage.GetRootLayer()
    folder = Path(path).resolve().parent
    if top is None and folder == _root_folder(root):
        return save_layer_atomic(root, path)
    snapshot = Sdf.Layer.CreateAnonymous("snapshot.usda")
    snapshot.TransferContent(root)
    try:
        return save_layer_atomic(flattened_layer(stage, top, folder), path)
    finally:
        if root.ExportToString() != snapshot.ExportToString():
            root.TransferContent(snapshot)
