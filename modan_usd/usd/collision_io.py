"""Collision data on stages: link and environment meshes, UsdPhysics approximations, contact events.

Reading:

* Link geometry: every Mesh skinned to the character's skeleton (UsdSkel
  binding). A rigidly bound mesh goes to its joint; a skinned mesh is split
  by dominant joint. Points are brought into each link's joint frame through
  the mesh's ``geomBindTransform`` and the joint's bind transform, in metres.
* Environment: the Mesh prims at (or under) the paths the user names, in
  world coordinates, in metres.
* The approximation of each mesh is the standard UsdPhysics choice:
  ``MeshCollisionAPI`` ``physics:approximation`` (``convexHull`` -> convex
  hull; ``none`` -> triangle mesh; ``convexDecomposition``,
  ``boundingSphere`` and ``boundingCube`` -> convex hull;
  ``meshSimplification`` -> triangle mesh). Without the API, links default
  to ``convexHull`` and environment meshes to ``none``. ``CollisionAPI``
  ``physics:collisionEnabled = false`` leaves a mesh out.
* Pairs to ignore: ``FilteredPairsAPI`` ``physics:filteredPairs`` on a link
  prim (``ModanLinkAPI``) or a bound mesh, targeting other ones.

Writing: contact events as ``modan:`` time samples on ``<SkelRoot>/Contacts``
(world space, stage units): ``modan:contactCount`` (int),
``modan:contactPoints`` (point3f[], on the character), ``modan:contactOtherPoints``
(point3f[]), ``modan:contactNormals`` (normal3f[], from the character towards
what it touches), ``modan:contactDepths`` (float[], penetration depth,
negative for a clearance) and ``modan:contactPairs`` (token[] ``A|B``), plus
``modan:contactThreshold`` (float, stage units).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdPhysics, UsdSkel, Vt

from modan_usd.character.model import Character
from modan_usd.errors import InputError
from modan_usd.solvers.collision.contacts import ContactSet
from modan_usd.solvers.collision.link_geometry import (
    LinkGeometry,
    dominant_joints,
    merge_geometry,
    split_by_dominant_joint,
)
from modan_usd.solvers.collision.mesh_checks import check_points, check_triangles, fan_triangulate
from modan_usd.usd.character_reader import read_skeleton, split_similarity, to_numpy

APPROXIMATION_MAP: dict[str, str] = {
    "convexHull": "convexHull", "convexDecomposition": "convexHull", "boundingSphere": "convexHull",
    "boundingCube": "convexHull", "none": "none", "meshSimplification": "none",
}
F = Sdf.ValueTypeNames


@dataclass(frozen=True, eq=False)
class EnvironmentMesh:
    """An environment mesh prim in world coordinates.

    Attributes:
        path: Prim path.
        points_m: (N, 3) world points, m.
        faces: (M, 3) triangles.
        approximation: ``convexHull`` or ``none``.
    """

    path: str
    points_m: np.ndarray
    faces: np.ndarray
    approximation: str


def read_approximation(prim: Usd.Prim, default: str) -> str | None:
    """The approximation a prim states (mapped onto ``convexHull``/``none``); None if collision is disabled."""
    if prim.HasAPI(UsdPhysics.CollisionAPI):
        enabled = UsdPhysics.CollisionAPI(prim).GetCollisionEnabledAttr().Get()
        if enabled is False:
            return None
    if prim.HasAPI(UsdPhysics.MeshCollisionAPI):
        token = str(UsdPhysics.MeshCollisionAPI(prim).GetApproximationAttr().Get() or "none")
        if token not in APPROXIMATION_MAP:
            raise InputError(f"prim {prim.GetPath()} has physics:approximation '{token}'; "
                             f"valid: {', '.join(APPROXIMATION_MAP)}")
        return APPROXIMATION_MAP[token]
    return default


def author_approximation(stage: Usd.Stage, prim_path: str, approximation: str) -> None:
    """Apply ``CollisionAPI`` and ``MeshCollisionAPI`` to a prim and author its approximation."""
    prim = stage.GetPrimAtPath(prim_path)
    if not prim:
        raise InputError(f"prim '{prim_path}' does not exist")
    if approximation not in APPROXIMATION_MAP:
        raise InputError(f"approximation '{approximation}' is not a UsdPhysics choice; "
                         f"valid: {', '.join(APPROXIMATION_MAP)}")
    UsdPhysics.CollisionAPI.Apply(prim)
    UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr().Set(approximation)


def author_filtered_pair(stage: Usd.Stage, prim_path: str, other_path: str) -> None:
    """Record on the stage that two prims' collisions are ignored (UsdPhysics ``FilteredPairsAPI``)."""
    prim = stage.GetPrimAtPath(prim_path)
    if not prim:
        raise InputError(f"prim '{prim_path}' does not exist")
    UsdPhysics.FilteredPairsAPI.Apply(prim).CreateFilteredPairsRel().AddTarget(Sdf.Path(other_path))


def mesh_triangles(mesh: UsdGeom.Mesh, time: Usd.TimeCode) -> tuple[np.ndarray, np.ndarray]:
    """Points (prim units, local) and checked triangles of a Mesh prim."""
    where = str(mesh.GetPath())
    points = mesh.GetPointsAttr().Get(time)
    if points is None or len(points) == 0:
        raise InputError(f"mesh '{where}' has no points")
    points = check_points(np.array(points, dtype=float), where)
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(time)
    faces = fan_triangulate(np.array(counts if counts is not None else [], dtype=np.int64),
                            np.array(indices if indices is not None else [], dtype=np.int64), where)
    return check_triangles(points, faces, where)


def _bind_transforms_m(skeleton: UsdSkel.Skeleton, sigma: float, n: int) -> np.ndarray:
    bind = skeleton.GetBindTransformsAttr().Get()
    if bind is None or len(bind) != n:
        raise InputError(f"Skeleton {skeleton.GetPath()} has no bindTransforms for its {n} joints; "
                         "skinned meshes cannot be placed on links")
    out = []
    for k, M in enumerate(to_numpy(bind)):
        T, _ = split_similarity(M, f"bind transform of joint {k} of {skeleton.GetPath()}", tolerance=1e-3)
        T[:3, 3] *= sigma
        out.append(T)
    return np.stack(out)


def read_link_geometry(stage: Usd.Stage, character: Character, prim_path: str | None = None,
                       time: float | None = None) -> tuple[list[LinkGeometry | None], list[str]]:
    """Per-link geometry from the meshes skinned to the character's skeleton.

    Args:
        stage: The stage.
        character: The character read from it (gives the link order).
        prim_path: SkelRoot path (default: the first).
        time: Time code of the mesh points (default: the default time).

    Returns:
        ``(geometry, mesh paths)``: one entry per link (None where no mesh
        is bound) and the mesh prims used.

    Raises:
        InputError: Naming the prim of a mesh without faces, with degenerate
            triangles or non-finite points.
    """
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    skel = read_skeleton(stage, prim_path)
    joint_index = {j: i for i, j in enumerate(skel.joints)}
    by_path = {link.joint_path: i for i, link in enumerate(character.links)}
    missing = [j for j in skel.joints if j not in by_path]
    if missing:
        raise InputError(f"the character does not match skeleton {skel.skeleton.GetPath()} (joints {missing[:3]})")
    link_of_joint = np.array([by_path[j] for j in skel.joints])
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(skel.skel_root)
    cache.Populate(root, Usd.PrimDefaultPredicate)
    binding = next((b for b in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
                    if b.GetSkeleton().GetPrim() == skel.skeleton.GetPrim()), None)
    parts: list[list[LinkGeometry]] = [[] for _ in character.links]
    used: list[str] = []
    if binding is None:
        return [None] * len(character.links), used
    T_bind = None
    for query in binding.GetSkinningTargets():
        prim = query.GetPrim()
        if not prim.IsA(UsdGeom.Mesh):
            continue
        approximation = read_approximation(prim, "convexHull")
        if approximation is None:
            continue
        T_bind = _bind_transforms_m(skel.skeleton, skel.meters_per_skel_unit, len(skel.joints)) \
            if T_bind is None else T_bind
        points, faces = mesh_triangles(UsdGeom.Mesh(prim), code)
        geom_bind = to_numpy(query.GetGeomBindTransform(code))
        p_skel = (points @ geom_bind[:3, :3].T + geom_bind[:3, 3]) * skel.meters_per_skel_unit
        order = query.GetJointOrder()
        local_to_skel = (np.array([joint_index[str(j)] for j in order]) if order
                         else np.arange(len(skel.joints)))
        indices, weights = query.ComputeVaryingJointInfluences(len(points), code)
        k = query.GetNumInfluencesPerComponent()
        dominant_local = dominant_joints(np.array(indices).reshape(-1, k), np.array(weights).reshape(-1, k))
        skel_joint = local_to_skel[dominant_local]
        for joint, geo in split_by_dominant_joint(p_skel, faces, skel_joint, T_bind, str(prim.GetPath())).items():
            parts[int(link_of_joint[joint])].append(LinkGeometry(geo.points, geo.faces, approximation, geo.sources))
        used.append(str(prim.GetPath()))
    return [merge_geometry(p) if p else None for p in parts], used


def _under_skel_root(prim: Usd.Prim) -> bool:
    while prim and not prim.IsPseudoRoot():
        if prim.IsA(UsdSkel.Root):
            return True
        prim = prim.GetParent()
    return False


def _mesh_prims(stage: Usd.Stage, path: str) -> list[Usd.Prim]:
    prim = stage.GetPrimAtPath(path) if Sdf.Path.IsValidPathString(path) else Usd.Prim()
    if not prim:
        meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
        props = [str(p.GetPath()) for p in meshes if not _under_skel_root(p)]
        shown = props or [str(p.GetPath()) for p in meshes]
        listed = ", ".join(shown[:10]) + (" ..." if len(shown) > 10 else "") if shown else "(none)"
        what = "mesh prims outside characters" if props else "mesh prims"
        raise InputError(f"--env prim '{path}' does not exist; {what} are: {listed}")
    found = [p for p in Usd.PrimRange(prim) if p.IsA(UsdGeom.Mesh)]
    if not found:
        raise InputError(f"--env prim '{path}' is not a Mesh and has no Mesh prims under it")
    return found


def read_environment(stage: Usd.Stage, paths: Iterable[str], time: float | None = None) -> list[EnvironmentMesh]:
    """The Mesh prims at or under ``paths`` as world-space environment meshes (m).

    Raises:
        InputError: For a path that does not exist (listing the mesh prims),
            a non-finite transform, or a bad mesh (naming the prim).
    """
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    cache = UsdGeom.XformCache(code)
    out: list[EnvironmentMesh] = []
    seen: set[str] = set()
    for path in paths:
        for prim in _mesh_prims(stage, path):
            if str(prim.GetPath()) in seen:
                continue
            seen.add(str(prim.GetPath()))
            approximation = read_approximation(prim, "none")
            if approximation is None:
                continue
            M = to_numpy(cache.GetLocalToWorldTransform(prim))
            if not np.isfinite(M).all():
                raise InputError(f"prim {prim.GetPath()} has a non-finite (NaN or infinite) transform")
            points, faces = mesh_triangles(UsdGeom.Mesh(prim), code)
            world = (points @ M[:3, :3].T + M[:3, 3]) * mpu
            out.append(EnvironmentMesh(str(prim.GetPath()), world, faces, approximation))
    return out


def read_filtered_pairs(stage: Usd.Stage, character: Character, mesh_links: dict[str, str] | None = None,
                        prim_path: str | None = None) -> list[tuple[str, str]]:
    """Link-name pairs named by ``FilteredPairsAPI`` on link prims or bound meshes.

    Args:
        stage: The stage.
        character: The character.
        mesh_links: Mesh prim path -> link name (rigidly bound meshes), optional.
        prim_path: SkelRoot path.
    """
    root = read_skeleton(stage, prim_path).skel_root
    link_of: dict[str, str] = dict(mesh_links or {})
    by_joint = {link.joint_path: link.name for link in character.links}
    for prim in Usd.PrimRange(root):
        if "ModanLinkAPI" in prim.GetAppliedSchemas():
            joint = str(prim.GetAttribute("modan:joint").Get() or "")
            if joint in by_joint:
                link_of[str(prim.GetPath())] = by_joint[joint]
    pairs = []
    for prim in Usd.PrimRange(root):
        if not prim.HasAPI(UsdPhysics.FilteredPairsAPI) or str(prim.GetPath()) not in link_of:
            continue
        for target in UsdPhysics.FilteredPairsAPI(prim).GetFilteredPairsRel().GetTargets():
            if str(target) in link_of and link_of[str(target)] != link_of[str(prim.GetPath())]:
                pairs.append((link_of[str(prim.GetPath())], link_of[str(target)]))
    return pairs


def rigid_mesh_links(stage: Usd.Stage, character: Character, geometry: Sequence[LinkGeometry | None]) -> dict[str, str]:
    """Mesh prim path -> link name for meshes whose points all went to one link."""
    counts: dict[str, set[str]] = {}
    for link, geo in zip(character.links, geometry, strict=True):
        for source in geo.sources if geo is not None else ():
            counts.setdefault(source, set()).add(link.name)
    return {path: next(iter(names)) for path, names in counts.items() if len(names) == 1}


def write_contacts(stage: Usd.Stage, skel_root_path: str, times: np.ndarray, contacts: ContactSet,
                   threshold_m: float) -> Sdf.Path:
    """Author contact events as ``modan:`` time samples on ``<SkelRoot>/Contacts`` (stage units, world space).

    Every queried time gets a sample (an empty array where nothing touches),
    so held values never leak into contact-free frames; earlier samples of
    the layer inside the queried span are replaced, those outside it kept.

    Returns:
        The path of the Contacts prim.
    """
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    path = Sdf.Path(skel_root_path).AppendChild("Contacts")
    prim = UsdGeom.Scope.Define(stage, path).GetPrim()
    attrs = {
        "count": prim.CreateAttribute("modan:contactCount", F.Int),
        "points": prim.CreateAttribute("modan:contactPoints", F.Point3fArray),
        "others": prim.CreateAttribute("modan:contactOtherPoints", F.Point3fArray),
        "normals": prim.CreateAttribute("modan:contactNormals", F.Normal3fArray),
        "depths": prim.CreateAttribute("modan:contactDepths", F.FloatArray),
        "pairs": prim.CreateAttribute("modan:contactPairs", F.TokenArray),
    }
    prim.CreateAttribute("modan:contactThreshold", F.Float, False, Sdf.VariabilityUniform).Set(threshold_m / mpu)
    layer = stage.GetEditTarget().GetLayer()
    spec = {k: stage.GetEditTarget().MapToSpecPath(a.GetPath()) for k, a in attrs.items()}
    names = contacts.pair_names()
    times = np.asarray(times, dtype=float)
    with Sdf.ChangeBlock():
        if times.size:  # a rerun over the same span replaces the earlier events of that span
            for path in spec.values():
                for t in layer.ListTimeSamplesForPath(path):
                    if times.min() <= t <= times.max():
                        layer.EraseTimeSample(path, t)
        for f, t in enumerate(times):
            lo, hi = (int(x) for x in np.searchsorted(contacts.frame, [f, f + 1]))
            t = float(t)
            layer.SetTimeSample(spec["count"], t, hi - lo)
            layer.SetTimeSample(spec["points"], t, Vt.Vec3fArray.FromNumpy(
                (contacts.point_a[lo:hi] / mpu).astype(np.float32)))
            layer.SetTimeSample(spec["others"], t, Vt.Vec3fArray.FromNumpy(
                (contacts.point_b[lo:hi] / mpu).astype(np.float32)))
            layer.SetTimeSample(spec["normals"], t, Vt.Vec3fArray.FromNumpy(contacts.normal[lo:hi].astype(np.float32)))
            layer.SetTimeSample(spec["depths"], t, Vt.FloatArray.FromNumpy(
                (-contacts.distance[lo:hi] / mpu).astype(np.float32)))
            layer.SetTimeSample(spec["pairs"], t, Vt.TokenArray(names[lo:hi]))
    return path
