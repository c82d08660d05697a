"""Edit one link attribute in the edit layer, say where each value comes from, and revert an edit.

The viewer's attribute editor (``docs/viewer.md``) works through these three
functions, so the viewer never imports ``pxr``:

* :func:`set_link_attribute` authors a validated value into the stage's edit
  target (the viewer's ``--layer``); it is a local opinion, so it beats the
  character's own value and a preset's (inherits).
* :func:`attribute_sources` tells, for each editable attribute of a link, the
  composed value, the layer holding the strongest opinion, and its kind:

  ``override``   authored in the stage's edit target layer
  ``preset``     reaches the prim through an ``inherits`` arc from a preset
                 class (``ModanPreset_*`` roles, or the ``_ModanScaled_*``
                 class of values scaled by ``modan preset apply``)
  ``character``  any other authored opinion (the character's own file, a
                 reference to it, another sublayer)
  ``fallback``   no authored opinion: the schema fallback (or no value)

* :func:`revert_link_attribute` clears the edit target's opinion, so the
  next weaker one (preset or character) shows again.

Units are the stage's authored ones: kilograms, metres, newton metres, and
limits in degrees (``modan:limit:<rotX|rotY|rotZ|angle>:<low|high>``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pxr import Gf, Pcp, Sdf, Usd

from modan_usd.errors import InputError, StageError, unknown_name
from modan_usd.usd.character_reader import find_skel_root
from modan_usd.usd.motion_io import animation_of

F = Sdf.ValueTypeNames
PRESET_CLASS_PREFIXES = ("ModanPreset_", "_ModanScaled_")
SCALAR_ATTRIBUTES = ("modan:mass", "modan:stiffnessWeight", "modan:importance", "modan:maxTorque")
VECTOR_ATTRIBUTES = ("modan:centerOfMass",)
LIMIT_NAMES = ("rotX", "rotY", "rotZ", "angle")


def _is_limit(attr_name: str) -> bool:
    parts = attr_name.split(":")
    return len(parts) == 4 and parts[:2] == ["modan", "limit"] and parts[2] in LIMIT_NAMES and parts[3] in (
        "low", "high")


def editable_attribute_names(prim: Usd.Prim) -> list[str]:
    """The editable ``modan:`` attributes present on a link prim, in editor order."""
    names = [n for n in (*SCALAR_ATTRIBUTES[:1], *VECTOR_ATTRIBUTES, *SCALAR_ATTRIBUTES[1:]) if prim.GetAttribute(n)]
    for limit in LIMIT_NAMES:
        for side in ("low", "high"):
            if prim.GetAttribute(f"modan:limit:{limit}:{side}"):
                names.append(f"modan:limit:{limit}:{side}")
    return names


def link_prim(stage: Usd.Stage, link_name: str, prim_path: str | None = None) -> Usd.Prim:
    """The link prim of a link (``/<SkelRoot>/Links/<link>``, else any ``ModanLinkAPI`` prim of that name).

    Raises:
        StageError: When the stage has no character.
        InputError: When no link prim has that name.
    """
    root = find_skel_root(stage, prim_path)
    prim = stage.GetPrimAtPath(root.GetPath().AppendPath(f"Links/{link_name}")) if Sdf.Path.IsValidIdentifier(
        link_name) else None
    if prim and "ModanLinkAPI" in prim.GetAppliedSchemas():
        return prim
    names = []
    for candidate in Usd.PrimRange(root):
        if "ModanLinkAPI" not in candidate.GetAppliedSchemas():
            continue
        joint = str(candidate.GetAttribute("modan:joint").Get() or "").rsplit("/", 1)[-1]
        if link_name in (candidate.GetName(), joint):
            return candidate
        names.append(candidate.GetName())
    raise unknown_name("link", link_name, names)


def _finite(attr_name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{attr_name} must be a number, not {value!r}") from None
    if not math.isfinite(number):
        raise InputError(f"{attr_name} must be a finite number, not {value!r}")
    return number


def _validated(prim: Usd.Prim, attr_name: str, value: Any) -> Any:
    """The USD value to author for ``attr_name`` (raises InputError on a bad value)."""
    if attr_name in VECTOR_ATTRIBUTES:
        try:
            parts = [float(v) for v in value]
        except (TypeError, ValueError):
            raise InputError(f"{attr_name} must be three numbers, not {value!r}") from None
        if len(parts) != 3 or not all(math.isfinite(v) for v in parts):
            raise InputError(f"{attr_name} must be three finite numbers, not {value!r}")
        return Gf.Vec3f(*parts)
    number = _finite(attr_name, value)
    if attr_name == "modan:mass" and number <= 0:
        raise InputError(f"modan:mass must be > 0 kg, not {number:g}")
    if attr_name in ("modan:stiffnessWeight", "modan:importance", "modan:maxTorque") and number < 0:
        raise InputError(f"{attr_name} must be >= 0, not {number:g}")
    if _is_limit(attr_name):
        base, side = attr_name.rsplit(":", 1)
        other_name = f"{base}:{'high' if side == 'low' else 'low'}"
        other = prim.GetAttribute(other_name).Get() if prim.GetAttribute(other_name) else None
        if other is not None:
            low, high = (number, float(other)) if side == "low" else (float(other), number)
            if not low < high:
                raise InputError(f"{base}: low ({low:g} deg) must be below high ({high:g} deg)")
        if abs(number) > 360.0:
            raise InputError(f"{attr_name} must be within +-360 degrees, not {number:g}")
    return number


def set_link_attribute(stage: Usd.Stage, link_name: str, attr_name: str, value: Any,
                       prim_path: str | None = None) -> Any:
    """Author a link attribute into the stage's edit target (a local opinion: an override).

    Args:
        stage: Stage whose edit target is the edit layer.
        link_name: The link (``/<SkelRoot>/Links/<link>``).
        attr_name: ``modan:mass`` (kg, > 0), ``modan:centerOfMass`` (3 numbers, m),
            ``modan:stiffnessWeight``, ``modan:importance``, ``modan:maxTorque`` (N m, all >= 0)
            or ``modan:limit:<rotX|rotY|rotZ|angle>:<low|high>`` (degrees, low < high).
        value: The new value.
        prim_path: SkelRoot path (default: the first one).

    Returns:
        The value authored.

    Raises:
        InputError: Unknown link or attribute, or a bad value (nothing is written then).
    """
    prim = link_prim(stage, link_name, prim_path)
    known = (*SCALAR_ATTRIBUTES, *VECTOR_ATTRIBUTES)
    if attr_name not in known and not _is_limit(attr_name):
        raise InputError(f"'{attr_name}' is not an editable link attribute; valid: {', '.join(known)}, "
                         "modan:limit:<rotX|rotY|rotZ|angle>:<low|high>")
    if _is_limit(attr_name) and not prim.GetAttribute(attr_name):
        present = [n for n in editable_attribute_names(prim) if _is_limit(n)]
        raise InputError(f"link '{link_name}' has no {attr_name} (its limits: {', '.join(present) or 'none'})")
    authored = _validated(prim, attr_name, value)
    attr = prim.GetAttribute(attr_name)
    if not attr:
        attr = prim.CreateAttribute(attr_name, F.Point3f if attr_name in VECTOR_ATTRIBUTES else F.Float)
    if not attr.Set(authored):
        raise StageError(f"could not author {attr.GetPath()} into {stage.GetEditTarget().GetLayer().identifier}")
    return authored


def _strongest_spec(attr: Usd.Attribute) -> Sdf.AttributeSpec | None:
    for spec in attr.GetPropertyStack(Usd.TimeCode.Default()):
        if spec.HasDefaultValue() or spec.layer.GetNumTimeSamplesForPath(spec.path):
            return spec
    return None


def _kind(stage: Usd.Stage, attr: Usd.Attribute, spec: Sdf.AttributeSpec | None) -> str:
    info = attr.GetResolveInfo(Usd.TimeCode.Default())
    if spec is None or info.GetSource() in (Usd.ResolveInfoSourceNone, Usd.ResolveInfoSourceFallback):
        return "fallback"
    if spec.layer == stage.GetEditTarget().GetLayer():
        return "override"
    node = info.GetNode()
    while node and node.arcType != Pcp.ArcTypeRoot:  # the value's node or an ancestor reached through inherits
        if node.arcType == Pcp.ArcTypeInherit and node.path.pathElementCount and str(
                node.path.GetPrefixes()[0].name).startswith(PRESET_CLASS_PREFIXES):
            return "preset"
        node = node.parent
    if str(spec.path.GetPrefixes()[0].name).startswith(PRESET_CLASS_PREFIXES):
        return "preset"
    return "character"


def _plain(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    try:
        return tuple(float(v) for v in value)
    except TypeError:
        return value


def attribute_sources(stage: Usd.Stage, link_name: str, prim_path: str | None = None) -> dict[str, dict[str, Any]]:
    """Where each editable attribute of a link gets its value.

    Returns:
        ``{attr_name: {"value": composed value (float or tuple), "layer": identifier of the
        layer with the strongest opinion (``""`` for a fallback), "kind": "override" | "preset" |
        "character" | "fallback"}}`` for every editable attribute present (see the module text).
    """
    prim = link_prim(stage, link_name, prim_path)
    out: dict[str, dict[str, Any]] = {}
    for name in editable_attribute_names(prim):
        attr = prim.GetAttribute(name)
        spec = _strongest_spec(attr)
        kind = _kind(stage, attr, spec)
        layer = "" if kind == "fallback" or spec is None else (spec.layer.realPath or spec.layer.identifier)
        out[name] = {"value": _plain(attr.Get()), "layer": layer, "kind": kind}
    return out


def revert_link_attribute(stage: Usd.Stage, link_name: str, attr_name: str, prim_path: str | None = None) -> bool:
    """Clear the edit target's opinion of a link attribute, so the weaker one (preset, character) shows.

    Returns:
        Whether the edit target held an opinion to clear.
    """
    prim = link_prim(stage, link_name, prim_path)
    target = stage.GetEditTarget()
    layer = target.GetLayer()
    spec = layer.GetAttributeAtPath(target.MapToSpecPath(prim.GetPath().AppendProperty(attr_name)))
    if spec is None or not spec.HasDefaultValue():
        return False
    with Sdf.ChangeBlock():
        spec.ClearDefaultValue()
        owner = spec.owner
        if not layer.GetNumTimeSamplesForPath(spec.path):
            owner.RemoveProperty(spec)
        while owner is not None and owner.path != Sdf.Path.absoluteRootPath and owner.specifier == Sdf.SpecifierOver \
                and not owner.properties and not owner.nameChildren and set(owner.ListInfoKeys()) <= {"specifier"}:
            parent = owner.nameParent if owner.nameParent else layer.pseudoRoot
            del parent.nameChildren[owner.name]
            owner = parent
    return True


# --------------------------------------------------------------------------- the viewer's plots


def read_result_samples(stage: Usd.Stage, prim_path: str | None = None) -> dict[str, Any]:
    """The optimization outputs on the bound animation, for plotting (``motion_stage`` writes them).

    Returns:
        ``{"joint_torques": (times (T,), (T, nv) N m) or None, "contact_forces": (times, (T, P, 3) N) or
        None, "root_residual_force": (times, (T, 3) N) or None, "root_residual_torque": (times, (T, 3) N m)
        or None, "contact_point_names": [str]}``; an attribute without time samples gives None.
    """
    out: dict[str, Any] = {"joint_torques": None, "contact_forces": None, "root_residual_force": None,
                           "root_residual_torque": None, "contact_point_names": []}
    anim = animation_of(stage, prim_path)
    if anim is None:
        return out
    prim = anim.GetPrim()
    for key, name in (("joint_torques", "modan:jointTorques"), ("contact_forces", "modan:contactForces"),
                      ("root_residual_force", "modan:rootResidualForce"),
                      ("root_residual_torque", "modan:rootResidualTorque")):
        attr = prim.GetAttribute(name)
        times = attr.GetTimeSamples() if attr else []
        if times:
            values = [np.array(attr.Get(t), dtype=float) for t in times]
            if len({v.shape for v in values}) == 1:
                out[key] = (np.array(times, dtype=float), np.stack(values))
    names = prim.GetAttribute("modan:contactPointNames")
    out["contact_point_names"] = [str(n) for n in (names.Get() or [])] if names else []
    return out
