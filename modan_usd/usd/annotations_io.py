"""Pins, contacts (``ModanPin`` prims) and key marks (``ModanMotionAPI``) on stages."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from modan_usd.character.annotations import StoredPin, validate_key_times
from modan_usd.character.model import Character
from modan_usd.errors import InputError, StageError

F = Sdf.ValueTypeNames


def _link_prim_paths(root: Usd.Prim) -> dict[str, Sdf.Path]:
    """Link name -> link prim path, for the links under ``root``."""
    out: dict[str, Sdf.Path] = {}
    for prim in Usd.PrimRange(root):
        if "ModanLinkAPI" in prim.GetAppliedSchemas():
            joint = str(prim.GetAttribute("modan:joint").Get() or "")
            out[joint.rsplit("/", 1)[-1]] = prim.GetPath()
    return out


def write_pins(stage: Usd.Stage, root: Usd.Prim, character: Character, pins: list[StoredPin]) -> list[Usd.Prim]:
    """Author pins as ``ModanPin`` prims under ``<root>/Pins`` in the edit target."""
    links = _link_prim_paths(root)
    prims = []
    for pin in pins:
        character.index(pin.link)  # clear error for unknown names
        if pin.link not in links:
            raise StageError(f"link '{pin.link}' has no link prim on the stage; run 'modan rig' first")
        if not Sdf.Path.IsValidIdentifier(pin.name):
            raise InputError(f"pin name '{pin.name}' is not a valid prim name")
        prim = stage.DefinePrim(root.GetPath().AppendPath(f"Pins/{pin.name}"), "ModanPin")
        stage.GetPrimAtPath(root.GetPath().AppendChild("Pins")).SetTypeName("Scope")
        prim.CreateRelationship("modan:link").SetTargets([links[pin.link]])
        uniform = Sdf.VariabilityUniform
        prim.CreateAttribute("modan:kind", F.Token, False, uniform).Set(pin.kind)
        prim.CreateAttribute("modan:pinMode", F.Token, False, uniform).Set(pin.mode)
        prim.CreateAttribute("modan:localPoint", F.Point3f, False, uniform).Set(Gf.Vec3f(*map(float, pin.point_m)))
        has_target = pin.p_world_target_m is not None
        prim.CreateAttribute("modan:useTarget", F.Bool, False, uniform).Set(has_target)
        if has_target:
            prim.CreateAttribute("modan:targetPosition", F.Point3f, False, uniform).Set(
                Gf.Vec3f(*map(float, pin.p_world_target_m)))
        if pin.R_world_target is not None:
            x, y, z, w = Rotation.from_matrix(pin.R_world_target).as_quat()
            prim.CreateAttribute("modan:targetOrientation", F.Quatf, False, uniform).Set(Gf.Quatf(w, x, y, z))
        prim.CreateAttribute("modan:importance", F.Float, False, uniform).Set(float(pin.importance))
        prim.CreateAttribute("modan:level", F.Int, False, uniform).Set(int(pin.level))
        prim.CreateAttribute("modan:startTime", F.Double, False, uniform).Set(float(pin.start_time))
        prim.CreateAttribute("modan:endTime", F.Double, False, uniform).Set(float(pin.end_time))
        prims.append(prim)
    return prims


def read_pins(stage: Usd.Stage, root: Usd.Prim) -> list[StoredPin]:
    """Every ``ModanPin`` under ``root`` as :class:`StoredPin` (in prim order)."""
    names = {path: name for name, path in _link_prim_paths(root).items()}
    pins = []
    for prim in Usd.PrimRange(root):
        if prim.GetTypeName() != "ModanPin" or not prim.IsActive():
            continue
        targets = prim.GetRelationship("modan:link").GetForwardedTargets()
        if len(targets) != 1 or targets[0] not in names:
            raise StageError(f"pin {prim.GetPath()} must target exactly one link prim (modan:link)")
        def get(name: str, p: Usd.Prim = prim) -> object:
            return p.GetAttribute(name).Get()
        q = get("modan:targetOrientation")
        has_orientation = prim.GetAttribute("modan:targetOrientation").HasAuthoredValue()
        pins.append(StoredPin(
            name=prim.GetName(), link=names[targets[0]], kind=str(get("modan:kind")), mode=str(get("modan:pinMode")),
            point_m=np.array(get("modan:localPoint"), dtype=float),
            p_world_target_m=np.array(get("modan:targetPosition"), dtype=float) if get("modan:useTarget") else None,
            R_world_target=(Rotation.from_quat([*q.GetImaginary(), q.GetReal()]).as_matrix()
                            if has_orientation and get("modan:useTarget") else None),
            importance=float(get("modan:importance")), level=int(get("modan:level")),
            start_time=float(get("modan:startTime")), end_time=float(get("modan:endTime")),
        ))
    return pins


def read_key_times(anim: UsdSkel.Animation | None) -> np.ndarray:
    """The animation's ``modan:keyTimes`` (empty when none)."""
    if anim is None:
        return np.zeros(0)
    value = anim.GetPrim().GetAttribute("modan:keyTimes").Get()
    return np.array(value if value is not None else [], dtype=float)


def write_key_times(anim: UsdSkel.Animation, times: np.ndarray) -> None:
    """Apply ``ModanMotionAPI`` and author the key times (validated, strictly increasing)."""
    times = validate_key_times(np.asarray(times, dtype=float))
    prim = anim.GetPrim()
    prim.ApplyAPI("ModanMotionAPI")
    prim.CreateAttribute("modan:keyTimes", F.DoubleArray, False, Sdf.VariabilityUniform).Set(
        Vt.DoubleArray(times.tolist()))
