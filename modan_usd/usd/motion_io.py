"""Motions as SkelAnimation time samples, read and written for many frames at once."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.character.pose import local_to_q, q_to_local
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_reader import read_skeleton, to_numpy

#: Largest joint translation an animation may hold, in stage units (1e7 m is 10000 km): beyond it a value
#: is damaged, and the solvers' sums overflow
MAX_TRANSLATION = 1e7


def animation_of(stage: Usd.Stage, prim_path: str | None = None) -> UsdSkel.Animation | None:
    """The SkelAnimation bound to the character's skeleton (``skel:animationSource``), if any."""
    skel = read_skeleton(stage, prim_path)
    source = UsdSkel.BindingAPI(skel.skeleton.GetPrim()).GetAnimationSourceRel().GetForwardedTargets()
    if not source:
        return None
    prim = stage.GetPrimAtPath(source[0])
    return UsdSkel.Animation(prim) if prim and prim.IsA(UsdSkel.Animation) else None


def sample_times(stage: Usd.Stage, prim_path: str | None = None) -> np.ndarray:
    """Union of the bound animation's time samples (empty when it has none)."""
    anim = animation_of(stage, prim_path)
    if anim is None:
        return np.zeros(0)
    times: set[float] = set()
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        times.update(attr.GetTimeSamples())
    return np.array(sorted(times))


def read_local_transforms(stage: Usd.Stage, times: np.ndarray, prim_path: str | None = None) -> np.ndarray:
    """UsdSkel's own joint-local transforms at each time (skeleton order, rest where unanimated).

    Returns:
        (F, n, 4, 4) column-vector matrices in skeleton units.
    """
    skel = read_skeleton(stage, prim_path)
    query = UsdSkel.Cache().GetSkelQuery(skel.skeleton)
    anim = animation_of(stage, prim_path)
    out = []
    for t in np.atleast_1d(times):
        if anim is not None:
            check_sample_sizes(anim, float(t))
        xf = query.ComputeJointLocalTransforms(Usd.TimeCode(float(t)), False)
        if xf is None or len(xf) != len(skel.joints):
            raise StageError(f"UsdSkel could not compute joint transforms at time {t}")
        out.append(to_numpy(xf))
    M = np.stack(out)
    check_local_transforms(M, np.atleast_1d(times), skel.joints, str(skel.skel_root.GetPath()))
    return M


def check_local_transforms(M: np.ndarray, times: np.ndarray, joints: tuple[str, ...] | list[str], where: str) -> None:
    """Refuse joint transforms (F, n, 4, 4) with a non-finite entry or a translation above ``MAX_TRANSLATION``.

    Raises:
        StageError: Naming the first such time and joint.
    """
    finite = np.isfinite(M).all(axis=(2, 3))
    small = (np.abs(np.where(np.isfinite(M[..., :3, 3]), M[..., :3, 3], 0.0)) <= MAX_TRANSLATION).all(axis=2)
    bad = ~(finite & small)
    if bad.any():
        f, j = (int(i) for i in np.argwhere(bad)[0])
        what = "a non-finite transform" if not finite[f, j] else \
            f"a translation beyond {MAX_TRANSLATION:g} stage units ({np.abs(M[f, j, :3, 3]).max():.3g})"
        raise StageError(f"the animation of {where} has {what} at time {float(times[f]):g}, joint '{joints[j]}'")


def check_sample_sizes(anim: UsdSkel.Animation, t: float) -> None:
    """Refuse an animation whose arrays at ``t`` do not hold one value per joint (UsdSkel only warns)."""
    n = len(anim.GetJointsAttr().Get() or [])
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        value = attr.Get(Usd.TimeCode(t))
        if value is not None and len(value) != n:
            raise StageError(f"{attr.GetPath()} holds {len(value)} values at time {t:g} for the animation's {n} "
                             "joints")


def read_motion(stage: Usd.Stage, kin: KinematicModel, times: np.ndarray | None = None,
                prim_path: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Configurations of the bound animation.

    Args:
        stage: The stage.
        kin: The character's kinematic model.
        times: Time codes to read; default: the animation's samples (or the default time).
        prim_path: SkelRoot path.

    Returns:
        ``(times, Q)`` with Q of shape (F, nq).
    """
    if times is None:
        times = sample_times(stage, prim_path)
        if times.size == 0:
            times = np.array([stage.GetStartTimeCode()])
    times = np.asarray(times, dtype=float)
    M = read_local_transforms(stage, times, prim_path)
    A = M[..., :3, :3]
    A = A / np.linalg.norm(A, axis=-2, keepdims=True)  # drop joint scales
    quat = Rotation.from_matrix(A.reshape(-1, 3, 3)).as_quat().reshape(*A.shape[:2], 4)
    return times, local_to_q(kin, M[..., :3, 3], quat)


def write_motion(stage: Usd.Stage, kin: KinematicModel, times: np.ndarray, Q: np.ndarray,
                 anim_path: str | Sdf.Path, *, bind: bool = True) -> UsdSkel.Animation:
    """Author configurations as time samples of a SkelAnimation in the stage's edit target.

    Time samples are written with Sdf inside one ``Sdf.ChangeBlock`` (about
    2x faster than ``UsdAttribute.Set`` per sample).

    Args:
        stage: The stage; its edit target receives the animation.
        kin: The character's kinematic model.
        times: (F,) time codes.
        Q: (F, nq) configurations.
        anim_path: Where the SkelAnimation lives (created when missing).
        bind: Point the skeleton's ``skel:animationSource`` at it.

    Returns:
        The animation.
    """
    times = np.asarray(times, dtype=float)
    Q = np.atleast_2d(Q)
    trans, quat = q_to_local(kin, Q)
    anim = UsdSkel.Animation.Define(stage, Sdf.Path(str(anim_path)))
    joints = Vt.TokenArray([link.joint_path for link in kin.character.links])
    anim.CreateJointsAttr(joints)
    t_attr, r_attr = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr()
    s_attr = anim.CreateScalesAttr()
    s_attr.Set(Vt.Vec3hArray.FromNumpy(np.ones((len(joints), 3), dtype=np.float16)))
    layer = stage.GetEditTarget().GetLayer()
    path_t = stage.GetEditTarget().MapToSpecPath(t_attr.GetPath())
    path_r = stage.GetEditTarget().MapToSpecPath(r_attr.GetPath())
    with np.errstate(over="ignore"):
        trans32, quat32 = trans.astype(np.float32), quat.astype(np.float32)
    if not (np.isfinite(trans32).all() and np.isfinite(quat32).all()):
        worst = float(np.abs(trans).max()) if trans.size else float("nan")
        raise InputError(f"the motion cannot be written: its joint translations reach {worst:.3g} stage units, "
                         "beyond the range of the 32-bit floats UsdSkel stores (or are not finite)")
    with Sdf.ChangeBlock():
        for f, t in enumerate(times):
            layer.SetTimeSample(path_t, float(t), Vt.Vec3fArray.FromNumpy(trans32[f]))
            layer.SetTimeSample(path_r, float(t), Vt.QuatfArray.FromNumpy(quat32[f]))
    if bind:
        skel = read_skeleton(stage)
        UsdSkel.BindingAPI.Apply(skel.skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    if times.size:
        stage.SetStartTimeCode(min(stage.GetStartTimeCode(), float(times.min())) if stage.HasAuthoredTimeCodeRange()
                               else float(times.min()))
        stage.SetEndTimeCode(max(stage.GetEndTimeCode(), float(times.max())) if stage.HasAuthoredTimeCodeRange()
                             else float(times.max()))
    return anim
