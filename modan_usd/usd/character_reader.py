"""Read a character from any UsdSkel stage into an immutable :class:`Character`.

Accepts other units (``metersPerUnit``), Z-up stages and skeletons under
transformed prims (CesiumMan's ``Z_UP``): the composed transform of the
Skeleton prim and the unit scale become ``T_world_skel`` and
``meters_per_skel_unit``; everything in memory is in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel
from scipy.spatial.transform import Rotation

from modan_usd.character.model import LIMIT_INSTANCES, Character, Environment, Link
from modan_usd.character.roles import role_of
from modan_usd.errors import CharacterError, StageError, unknown_name


@dataclass(frozen=True)
class SkeletonData:
    """What a UsdSkel skeleton says, before any MODAN attribute is read.

    Attributes:
        skel_root: The SkelRoot prim.
        skeleton: The Skeleton schema object.
        joints: Joint paths in skeleton order.
        parents: Parent index per joint (-1 for roots).
        T_local_rest: (n, 4, 4) rest transforms, column-vector convention, skeleton units.
        T_world_skel: 4x4 rigid transform of skeleton space in the world, m.
        meters_per_skel_unit: Uniform scale from skeleton units to metres.
    """

    skel_root: Usd.Prim
    skeleton: UsdSkel.Skeleton
    joints: tuple[str, ...]
    parents: np.ndarray
    T_local_rest: np.ndarray
    T_world_skel: np.ndarray
    meters_per_skel_unit: float


def to_numpy(matrices: object) -> np.ndarray:
    """Gf.Matrix4d or an array of them (row-vector convention) to column-vector numpy."""
    return np.swapaxes(np.array(matrices, dtype=float), -1, -2)


def split_similarity(M: np.ndarray, what: str, *, tolerance: float = 1e-4) -> tuple[np.ndarray, float]:
    """Split a 4x4 into a rigid transform and a uniform scale.

    Raises:
        StageError: For non-uniform scale or shear.
    """
    A = M[:3, :3]
    det = np.linalg.det(A)
    if det <= 0:
        raise StageError(f"{what} has a mirroring or degenerate transform (determinant {det:.3g})")
    s = det ** (1.0 / 3.0)
    R = A / s
    if np.abs(R.T @ R - np.eye(3)).max() > tolerance:
        raise StageError(f"{what} has a non-uniform scale or shear; MODAN needs rigid transforms with uniform scale")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, M[:3, 3]
    return T, float(s)


def find_skel_root(stage: Usd.Stage, prim_path: str | None = None) -> Usd.Prim:
    """The SkelRoot to work on: ``prim_path`` or the first one on the stage."""
    if prim_path:
        prim = stage.GetPrimAtPath(prim_path)
        if not prim or not prim.IsA(UsdSkel.Root):
            roots = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
            raise unknown_name("SkelRoot", prim_path, roots)
        return prim
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            return prim
    raise StageError(f"'{stage.GetRootLayer().identifier}' has no SkelRoot prim: it holds no UsdSkel character")


def read_skeleton(stage: Usd.Stage, prim_path: str | None = None) -> SkeletonData:
    """Read the skeleton of a character (joints, hierarchy, rest pose, placement)."""
    root = find_skel_root(stage, prim_path)
    skel_prim = next((p for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)), None)
    if skel_prim is None:
        raise StageError(f"SkelRoot {root.GetPath()} has no Skeleton prim")
    skeleton = UsdSkel.Skeleton(skel_prim)
    joints = tuple(str(j) for j in (skeleton.GetJointsAttr().Get() or []))
    if not joints:
        raise StageError(f"Skeleton {skel_prim.GetPath()} has no joints")
    if len(set(joints)) != len(joints):
        dupes = sorted({j for j in joints if joints.count(j) > 1})
        raise CharacterError(f"Skeleton {skel_prim.GetPath()} lists joints twice: {', '.join(dupes)}")
    topology = UsdSkel.Topology(joints)
    ok, why = topology.Validate()
    if not ok:
        raise CharacterError(f"Skeleton {skel_prim.GetPath()} is not a valid joint tree: {why}")
    parents = np.array(topology.GetParentIndices(), dtype=int)
    if int((parents < 0).sum()) != 1:
        roots = [joints[i] for i in np.flatnonzero(parents < 0)]
        raise CharacterError(f"Skeleton {skel_prim.GetPath()} has {len(roots)} root joints ({', '.join(roots)}); "
                             "MODAN needs one tree")
    rest = skeleton.GetRestTransformsAttr().Get()
    if rest is None or len(rest) != len(joints):
        query = UsdSkel.Cache().GetSkelQuery(skeleton)
        rest = query.ComputeJointLocalTransforms(Usd.TimeCode.Default(), True) if query else None
        if rest is None or len(rest) != len(joints):
            raise StageError(f"Skeleton {skel_prim.GetPath()} has no restTransforms for its {len(joints)} joints")
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    M_world = to_numpy(UsdGeom.Xformable(skel_prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    T_world_skel, s = split_similarity(M_world, f"Skeleton {skel_prim.GetPath()}")
    T_world_skel[:3, 3] *= mpu
    return SkeletonData(root, skeleton, joints, parents, to_numpy(rest), T_world_skel, mpu * s)


def _link_prims(root: Usd.Prim) -> dict[str, Usd.Prim]:
    found: dict[str, Usd.Prim] = {}
    for prim in Usd.PrimRange(root):
        if "ModanLinkAPI" in prim.GetAppliedSchemas():
            found.setdefault(str(prim.GetAttribute("modan:joint").Get() or ""), prim)
    return found


def _get(prim: Usd.Prim, name: str, default: object) -> object:
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    return default if value is None else value


def _vector(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


def _refuse(prim: Usd.Prim, name: str, value: object, rule: str) -> None:
    raise CharacterError(f"link prim {prim.GetPath()}: {name} {value} {rule}; 'modan check' lists every problem "
                         "of the character")


def check_link_values(prim: Usd.Prim) -> None:
    """Refuse the authored link values no computation can use, each in one line naming the attribute.

    Refused: NaN or infinite values, a negative mass, inertia, weight, importance or torque, a zero
    rotation, a limit whose low end is above its high end. The consistency checker reads characters
    without this check, to report every problem at once.
    """
    def number(name: str) -> None:
        value = _get(prim, name, None)
        if value is not None and not (np.isfinite(float(value)) and float(value) >= 0.0):
            _refuse(prim, name, f"{float(value):g}", "must be a finite number >= 0")

    for name in ("modan:mass", "modan:stiffnessWeight", "modan:importance", "modan:maxTorque"):
        number(name)
    for name, rule in (("modan:diagonalInertia", ">= 0"), ("modan:centerOfMass", ""), ("modan:jointAxis", "")):
        value = _get(prim, name, None)
        if value is None:
            continue
        v = np.array(value, dtype=float)
        if not np.isfinite(v).all() or (rule and (v < 0.0).any()):
            _refuse(prim, name, _vector(v), "must be three finite numbers" + (f" {rule}" if rule else ""))
    w = _get(prim, "modan:principalAxes", None)
    if w is not None:
        q = np.array([w.GetReal(), *w.GetImaginary()], dtype=float)
        if not (np.isfinite(q).all() and np.linalg.norm(q) > 1e-6):
            _refuse(prim, "modan:principalAxes", _vector(q), "is not a rotation (a zero or non-finite quaternion)")
    for n in ("rotX", "rotY", "rotZ", "angle"):
        low, high = _get(prim, f"modan:limit:{n}:low", None), _get(prim, f"modan:limit:{n}:high", None)
        for side, value in (("low", low), ("high", high)):
            if value is not None and not np.isfinite(float(value)):
                _refuse(prim, f"modan:limit:{n}:{side}", f"{float(value):g}", "must be a finite number of degrees")
        if low is not None and high is not None and float(low) > float(high):
            _refuse(prim, f"modan:limit:{n}", f"[{float(low):g}, {float(high):g}] deg", "has its low end above its "
                    "high end")


def link_from_prim(prim: Usd.Prim, base: Link, *, check_values: bool = True) -> Link:
    """Overlay the MODAN attributes of a link prim on a base link (checked by :func:`check_link_values`)."""
    if check_values:
        check_link_values(prim)
    w = _get(prim, "modan:principalAxes", None)
    moments = np.array(_get(prim, "modan:diagonalInertia", np.diag(base.inertia_kgm2)), dtype=float)
    if w is not None:
        axes = Rotation.from_quat([*w.GetImaginary(), w.GetReal()]).as_matrix()
        inertia = axes @ np.diag(moments) @ axes.T
    else:
        inertia = np.diag(moments)
    joint_type = str(_get(prim, "modan:jointType", base.joint_type))
    if base.parent < 0:
        joint_type = "free" if joint_type not in ("free", "fixed") else joint_type
    names = LIMIT_INSTANCES.get(joint_type, ())
    low = [np.radians(float(_get(prim, f"modan:limit:{n}:low", -180.0))) for n in names]
    high = [np.radians(float(_get(prim, f"modan:limit:{n}:high", 180.0))) for n in names]
    return base.with_(
        joint_type=joint_type,
        axis=np.array(_get(prim, "modan:jointAxis", base.axis), dtype=float),
        mass_kg=float(_get(prim, "modan:mass", base.mass_kg)),
        com_m=np.array(_get(prim, "modan:centerOfMass", base.com_m), dtype=float),
        inertia_kgm2=inertia,
        limit_low_rad=np.array(low), limit_high_rad=np.array(high),
        stiffness_weight=float(_get(prim, "modan:stiffnessWeight", base.stiffness_weight)),
        importance=float(_get(prim, "modan:importance", base.importance)),
        max_torque_nm=float(_get(prim, "modan:maxTorque", base.max_torque_nm)),
        role=str(_get(prim, "modan:role", "") or base.role),
    )


def bare_links(skel: SkeletonData) -> list[Link]:
    """Links with the skeleton's geometry and neutral attributes (spherical joints, +-180 deg)."""
    names = [j.rsplit("/", 1)[-1] for j in skel.joints]
    if len(set(names)) != len(names):
        names = [j.replace("/", "_") for j in skel.joints]
    links = []
    sigma = skel.meters_per_skel_unit
    for i, joint in enumerate(skel.joints):
        T, scale = split_similarity(skel.T_local_rest[i], f"rest transform of joint '{joint}'", tolerance=1e-3)
        T[:3, 3] *= sigma
        if skel.parents[i] < 0:
            T = skel.T_world_skel @ T
        is_root = skel.parents[i] < 0
        links.append(Link(
            name=names[i], joint_path=joint, parent=int(skel.parents[i]),
            joint_type="free" if is_root else "spherical", T_parent_joint=T,
            limit_low_rad=np.zeros(0) if is_root else np.full(3, -np.pi),
            limit_high_rad=np.zeros(0) if is_root else np.full(3, np.pi),
            max_torque_nm=0.0 if is_root else 100.0, role=role_of(names[i]),
        ))
    return links


def read_environment(root: Usd.Prim, *, check_values: bool = True) -> tuple[Environment, str]:
    """Environment data and preset name from ``ModanCharacterAPI`` (defaults when absent).

    With ``check_values``, a non-finite value, or a negative gravity or friction, is refused in one line.
    """
    env = Environment()
    values = {
        "gravity_mps2": float(_get(root, "modan:gravity", env.gravity_mps2)),
        "static_friction": float(_get(root, "modan:staticFriction", env.static_friction)),
        "dynamic_friction": float(_get(root, "modan:dynamicFriction", env.dynamic_friction)),
        "relaxation": float(_get(root, "modan:relaxation", env.relaxation)),
        "epsilon": float(_get(root, "modan:epsilon", env.epsilon)),
        "ground_height_m": float(_get(root, "modan:groundHeight", env.ground_height_m)),
    }
    if check_values:
        names = {"gravity_mps2": "modan:gravity", "static_friction": "modan:staticFriction",
                 "dynamic_friction": "modan:dynamicFriction", "relaxation": "modan:relaxation",
                 "epsilon": "modan:epsilon", "ground_height_m": "modan:groundHeight"}
        for key, value in values.items():
            at_least_zero = key in ("gravity_mps2", "static_friction", "dynamic_friction")
            if not np.isfinite(value) or (at_least_zero and value < 0.0):
                raise CharacterError(f"{root.GetPath()}: {names[key]} {value:g} must be a finite number"
                                     + (" >= 0" if at_least_zero else "") + "; 'modan check' lists every problem "
                                     "of the character")
    return Environment(**values), str(_get(root, "modan:preset", ""))


def read_character(stage: Usd.Stage, prim_path: str | None = None, *, require_links: bool = True,
                   check_values: bool = True) -> Character:
    """Read a character: skeleton, MODAN link attributes and environment.

    Args:
        stage: The stage.
        prim_path: The SkelRoot to read (default: the first one).
        require_links: Refuse joints that have no ``ModanLinkAPI`` prim
            (otherwise they get neutral attributes, as ``modan rig`` starts from).
        check_values: Refuse link values no computation can use (:func:`check_link_values`); the
            consistency checker reads without, to report every problem itself.

    Returns:
        The character, in metres, in the stage's world frame.

    Raises:
        StageError, CharacterError: With one line saying what is wrong.
    """
    skel = read_skeleton(stage, prim_path)
    links = bare_links(skel)
    prims = _link_prims(skel.skel_root)
    missing = [link.joint_path for link in links if link.joint_path not in prims]
    if require_links and missing:
        shown = ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else "")
        raise CharacterError(f"{len(missing)} joints have no MODAN link prim ({shown}); "
                             "run 'modan rig' on this stage first")
    links = [link_from_prim(prims[link.joint_path], link, check_values=check_values) if link.joint_path in prims
             else link for link in links]
    env, preset = read_environment(skel.skel_root, check_values=check_values)
    up = str(UsdGeom.GetStageUpAxis(stage))
    return Character(name=skel.skel_root.GetName(), links=tuple(links), environment=env, preset=preset,
                     up_axis="Z" if up == "Z" else "Y", meters_per_skel_unit=skel.meters_per_skel_unit,
                     T_world_skel=skel.T_world_skel)
