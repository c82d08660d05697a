"""Keyframes, contacts and optimization results of a motion on the stage.

Times on the stage are time codes; the motion solvers work in seconds:
``t_s = time_code / timeCodesPerSecond``. Per-frame results of the dynamics
optimization are written as ``modan:`` time samples on the SkelAnimation so
other pipeline tools can read them:

=============================  ==============  ======================================
attribute                      type            per time sample
=============================  ==============  ======================================
``modan:jointTorques``         ``float[]``     generalized torques, N m (nv values; root rows 0)
``modan:contactForces``        ``vector3f[]``  force of each contact point, world axes, N
``modan:contactActive``        ``bool[]``      which contact points touch the ground
``modan:rootResidualForce``    ``vector3f``    the non-physical "ghost" force on the root, N
``modan:rootResidualTorque``   ``vector3f``    the ghost torque about the centre of mass, N m
``modan:contactPointNames``    ``token[]``     (uniform) names of the contact points
=============================  ==============  ======================================
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, Vt

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError, StageError
from modan_usd.usd.annotations_io import read_key_times, read_pins
from modan_usd.usd.character_reader import find_skel_root
from modan_usd.usd.motion_io import animation_of, read_motion, sample_times

F = Sdf.ValueTypeNames


def time_codes_per_second(stage: Usd.Stage) -> float:
    """The stage's time codes per second."""
    return float(stage.GetTimeCodesPerSecond())


def read_keys(stage: Usd.Stage, kin: KinematicModel, prim_path: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Key times (time codes) and key configurations of the bound animation.

    Raises:
        StageError: When the stage has fewer than two keys.
    """
    anim = animation_of(stage, prim_path)
    times = read_key_times(anim)
    if times.size < 2:
        raise StageError(f"the motion has {times.size} key(s); interpolation needs at least 2 "
                         "(add keys with 'modan pose --key')")
    _, Q = read_motion(stage, kin, times, prim_path)
    return times, Q


def read_samples(stage: Usd.Stage, kin: KinematicModel, prim_path: str | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All samples of the bound animation: time codes, configurations, and which are keys.

    Raises:
        StageError: When the animation has fewer than 3 samples.
    """
    times = sample_times(stage, prim_path)
    if times.size < 3:
        raise StageError(f"the motion has {times.size} time samples; run 'modan interpolate' first")
    _, Q = read_motion(stage, kin, times, prim_path)
    keys = read_key_times(animation_of(stage, prim_path))
    return times, Q, np.isin(times, keys)


def contact_intervals_s(stage: Usd.Stage, prim_path: str | None = None) -> dict[str, list[tuple[float, float]]]:
    """Ground contacts stored as ``ModanPin`` prims of kind ``contact``: link -> [(start_s, end_s)]."""
    tcps = time_codes_per_second(stage)
    out: dict[str, list[tuple[float, float]]] = {}
    for pin in read_pins(stage, find_skel_root(stage, prim_path)):
        if pin.kind == "contact":
            out.setdefault(pin.link, []).append((pin.start_time / tcps, pin.end_time / tcps))
    return out


def write_results(stage: Usd.Stage, anim_path: Sdf.Path, time_codes: np.ndarray, tau_Nm: np.ndarray,
                  contact_forces_N: np.ndarray, contact_active: np.ndarray, root_residual: np.ndarray,
                  point_names: list[str]) -> None:
    """Author the per-frame optimization outputs on the animation (see the module table)."""
    prim = stage.GetPrimAtPath(anim_path)
    if not prim:
        raise StageError(f"no animation at {anim_path}")
    prim.CreateAttribute("modan:contactPointNames", F.TokenArray, False, Sdf.VariabilityUniform).Set(
        Vt.TokenArray(point_names))
    attrs = {name: prim.CreateAttribute(name, kind) for name, kind in (
        ("modan:jointTorques", F.FloatArray), ("modan:contactForces", F.Vector3fArray),
        ("modan:contactActive", F.BoolArray), ("modan:rootResidualForce", F.Vector3f),
        ("modan:rootResidualTorque", F.Vector3f))}
    layer = stage.GetEditTarget().GetLayer()
    paths = {name: stage.GetEditTarget().MapToSpecPath(attr.GetPath()) for name, attr in attrs.items()}
    tau32 = tau_Nm.astype(np.float32)
    forces32 = contact_forces_N.astype(np.float32)
    with Sdf.ChangeBlock():
        for f, t in enumerate(np.asarray(time_codes, dtype=float)):
            layer.SetTimeSample(paths["modan:jointTorques"], t, Vt.FloatArray.FromNumpy(tau32[f]))
            layer.SetTimeSample(paths["modan:contactForces"], t, Vt.Vec3fArray.FromNumpy(forces32[f]))
            layer.SetTimeSample(paths["modan:contactActive"], t, Vt.BoolArray(contact_active[f].tolist()))
            layer.SetTimeSample(paths["modan:rootResidualForce"], t, tuple(map(float, root_residual[f, :3])))
            layer.SetTimeSample(paths["modan:rootResidualTorque"], t, tuple(map(float, root_residual[f, 3:])))


def read_results(stage: Usd.Stage, prim_path: str | None = None) -> dict[str, np.ndarray] | None:
    """The per-frame outputs written by :func:`write_results`, or ``None`` when absent."""
    anim = animation_of(stage, prim_path)
    if anim is None:
        return None
    prim = anim.GetPrim()
    attr = prim.GetAttribute("modan:contactForces")
    if not attr or not attr.GetTimeSamples():
        return None
    times = np.array(attr.GetTimeSamples())
    return {
        "time_codes": times,
        "contact_forces_N": np.stack([np.array(attr.Get(t), dtype=float) for t in times]),
        "contact_point_names": list(prim.GetAttribute("modan:contactPointNames").Get() or []),
    }


def check_uniform(time_codes: np.ndarray) -> float:
    """The spacing of uniformly spaced samples (time codes).

    Raises:
        InputError: When the samples are not evenly spaced.
    """
    steps = np.diff(time_codes)
    if steps.size == 0 or np.abs(steps - steps[0]).max() > 1e-6 * max(1.0, abs(steps[0])):
        raise InputError("the motion's samples are not evenly spaced; run 'modan interpolate' to resample it")
    return float(steps[0])

