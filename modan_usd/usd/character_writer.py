"""Author a :class:`~modan_usd.character.model.Character` onto a USD stage.

Prim layout under the SkelRoot ``/<name>``::

    /<name>                    SkelRoot + ModanCharacterAPI (environment, preset, DOF count)
    /<name>/Skeleton           Skeleton: joints, restTransforms, bindTransforms
    /<name>/Animations/Rest    SkelAnimation holding the rest pose (the skeleton's animationSource)
    /<name>/Links/<link>       Scope + ModanLinkAPI + ModanJointLimitAPI:<rotX|rotY|rotZ|angle>
    /<name>/Geom/<link>        Mesh rigidly bound to its joint (constant skel:jointIndices)

Every value is authored, so readers without the MODAN plugin see masses and
limits too.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from modan_usd.character.geometry import segment_meshes
from modan_usd.character.model import Character, Link
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.character.pose import q_to_local

F = Sdf.ValueTypeNames


def _matrix(T: np.ndarray) -> Gf.Matrix4d:
    """Column-vector 4x4 (numpy) to USD's row-vector Gf.Matrix4d."""
    return Gf.Matrix4d(np.asarray(T, dtype=float).T.tolist())


def principal_inertia(inertia_kgm2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments and a right-handed axes rotation (x, y, z, w) of a symmetric tensor."""
    from scipy.spatial.transform import Rotation

    moments, axes = np.linalg.eigh(0.5 * (inertia_kgm2 + inertia_kgm2.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return moments, Rotation.from_matrix(axes).as_quat()


def _set(prim: Usd.Prim, name: str, type_name: Sdf.ValueTypeName, value: object, *, uniform: bool = False) -> None:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    prim.CreateAttribute(name, type_name, False, variability).Set(value)


def author_link(prim: Usd.Prim, link: Link) -> None:
    """Apply the MODAN link schemas to a prim and author every attribute of ``link`` (SI units)."""
    prim.ApplyAPI("ModanLinkAPI")
    moments, axes_xyzw = principal_inertia(link.inertia_kgm2)
    _set(prim, "modan:mass", F.Float, float(link.mass_kg))
    _set(prim, "modan:centerOfMass", F.Point3f, Gf.Vec3f(*map(float, link.com_m)))
    _set(prim, "modan:diagonalInertia", F.Float3, Gf.Vec3f(*map(float, np.maximum(moments, 0.0))))
    _set(prim, "modan:principalAxes", F.Quatf, Gf.Quatf(float(axes_xyzw[3]), *map(float, axes_xyzw[:3])))
    _set(prim, "modan:jointType", F.Token, link.joint_type, uniform=True)
    _set(prim, "modan:jointAxis", F.Float3, Gf.Vec3f(*map(float, link.axis)), uniform=True)
    _set(prim, "modan:joint", F.Token, link.joint_path, uniform=True)
    _set(prim, "modan:role", F.Token, link.role, uniform=True)
    _set(prim, "modan:stiffnessWeight", F.Float, float(link.stiffness_weight))
    _set(prim, "modan:importance", F.Float, float(link.importance))
    _set(prim, "modan:maxTorque", F.Float, float(link.max_torque_nm))
    author_limits(prim, link)


def author_limits(prim: Usd.Prim, link: Link) -> None:
    """Apply one ``ModanJointLimitAPI`` instance per rotational DOF, in degrees."""
    for name, low, high in zip(link.limit_names, link.limit_low_rad, link.limit_high_rad, strict=True):
        prim.ApplyAPI("ModanJointLimitAPI", name)
        _set(prim, f"modan:limit:{name}:low", F.Float, float(np.degrees(low)))
        _set(prim, f"modan:limit:{name}:high", F.Float, float(np.degrees(high)))


def author_character_api(prim: Usd.Prim, character: Character) -> None:
    """Apply ``ModanCharacterAPI`` to the SkelRoot and author the environment."""
    env = character.environment
    prim.ApplyAPI("ModanCharacterAPI")
    _set(prim, "modan:gravity", F.Float, float(env.gravity_mps2))
    _set(prim, "modan:staticFriction", F.Float, float(env.static_friction))
    _set(prim, "modan:dynamicFriction", F.Float, float(env.dynamic_friction))
    _set(prim, "modan:relaxation", F.Float, float(env.relaxation))
    _set(prim, "modan:epsilon", F.Float, float(env.epsilon))
    _set(prim, "modan:groundHeight", F.Float, float(env.ground_height_m))
    _set(prim, "modan:preset", F.Token, character.preset, uniform=True)
    _set(prim, "modan:dofCount", F.Int, int(character.dof), uniform=True)


def write_character(stage: Usd.Stage, character: Character, *, with_meshes: bool = True) -> Usd.Prim:
    """Author a whole character (skeleton, rest animation, links, meshes) on a stage.

    The stage should have MODAN's metadata (see ``stage_io.new_stage``); the
    skeleton is written in metres with ``T_world_skel`` as identity.

    Args:
        stage: Target stage (its edit target receives everything).
        character: The character to write.
        with_meshes: Also write the segment meshes.

    Returns:
        The SkelRoot prim.
    """
    root_path = Sdf.Path(f"/{character.name}")
    skel_root = UsdSkel.Root.Define(stage, root_path)
    stage.SetDefaultPrim(skel_root.GetPrim())
    UsdGeom.ModelAPI.Apply(skel_root.GetPrim())
    Usd.ModelAPI(skel_root.GetPrim()).SetKind("component")
    author_character_api(skel_root.GetPrim(), character)

    kin = build_model(character)
    q_rest = kin.neutral()
    T_world_rest = link_placements(kin, q_rest)
    T_skel_world = np.linalg.inv(character.T_world_skel)
    sigma = character.meters_per_skel_unit
    T_skel_rest = np.einsum("ij,njk->nik", T_skel_world, T_world_rest)
    T_skel_rest[:, :3, 3] /= sigma
    T_local = np.stack([link.T_parent_joint for link in character.links])
    T_local[:, :3, 3] /= sigma
    T_local[0] = T_skel_rest[0]

    skeleton = UsdSkel.Skeleton.Define(stage, root_path.AppendChild("Skeleton"))
    joints = [link.joint_path for link in character.links]
    skeleton.CreateJointsAttr(Vt.TokenArray(joints))
    skeleton.CreateJointNamesAttr(Vt.TokenArray([link.name for link in character.links]))
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray([_matrix(T) for T in T_local]))
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray([_matrix(T) for T in T_skel_rest]))

    anim = UsdSkel.Animation.Define(stage, root_path.AppendPath("Animations/Rest"))
    trans, quat = q_to_local(kin, q_rest)
    anim.CreateJointsAttr(Vt.TokenArray(joints))
    anim.CreateTranslationsAttr(Vt.Vec3fArray.FromNumpy(trans[0].astype(np.float32)))
    anim.CreateRotationsAttr(Vt.QuatfArray.FromNumpy(quat[0].astype(np.float32)))
    anim.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(np.ones((len(joints), 3), dtype=np.float16)))
    binding = UsdSkel.BindingAPI.Apply(skeleton.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    links_scope = UsdGeom.Scope.Define(stage, root_path.AppendChild("Links"))
    for link in character.links:
        prim = UsdGeom.Scope.Define(stage, links_scope.GetPath().AppendChild(link.name)).GetPrim()
        author_link(prim, link)

    if with_meshes:
        _write_meshes(stage, character, skeleton, T_skel_rest, root_path)
    return skel_root.GetPrim()


def _write_meshes(stage: Usd.Stage, character: Character, skeleton: UsdSkel.Skeleton,
                  T_skel_rest: np.ndarray, root_path: Sdf.Path) -> None:
    geom = UsdGeom.Scope.Define(stage, root_path.AppendChild("Geom"))
    sigma = character.meters_per_skel_unit
    for index, (link, mesh) in enumerate(zip(character.links, segment_meshes(character), strict=True)):
        points = mesh.vertices @ T_skel_rest[index, :3, :3].T * (1.0 / sigma) + T_skel_rest[index, :3, 3]
        usd_mesh = UsdGeom.Mesh.Define(stage, geom.GetPath().AppendChild(link.name))
        usd_mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
        usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(mesh.faces)))
        usd_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(mesh.faces.reshape(-1).tolist()))
        usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        usd_mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*points.min(0)), Gf.Vec3f(*points.max(0))]))
        binding = UsdSkel.BindingAPI.Apply(usd_mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
        binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([index]))
        binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
        binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
