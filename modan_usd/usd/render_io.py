"""What a renderer draws, read from a stage as numpy arrays (pxr stays in this package).

Everything returned is in metres in the stage's world frame (``metersPerUnit``
folded in) with column-vector 4x4 matrices:

* Skinned meshes (UsdSkel bindings from ``UsdSkel.Cache.ComputeSkelBindings``):
  rest points, triangles, joint influences in skeleton joint order, and the
  ``geomBindTransform``. UsdSkel skins into *skeleton space*; the skeleton
  prim's world transform then places the result, so the mesh prim's own
  transform is ignored, exactly as UsdSkel's imaging does.
* Unbound ``UsdGeom.Mesh`` prims: static props with their world transform.
* Per skeleton and per animation sample: joint-local, joint skeleton-space
  and skinning transforms from UsdSkel's own ``SkeletonQuery``.
* Stage metadata, camera prims, MODAN link masses and pins when present.

:func:`usdskel_skinned_points` is the reference that tests compare a
renderer's own linear blend skinning with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel

from modan_usd.errors import StageError, unknown_name
from modan_usd.usd.character_reader import to_numpy
from modan_usd.usd.motion_io import check_local_transforms, check_sample_sizes

DEFAULT = Usd.TimeCode.Default()


@dataclass(frozen=True)
class StageMeta:
    """Stage metadata the renderer needs.

    Attributes:
        identifier: The root layer's identifier (file path).
        up_axis: ``"Y"`` or ``"Z"``.
        meters_per_unit: Stage linear unit in metres.
        time_codes_per_second: Time codes per second.
        start_time: First time code (authored, or of the animations' samples).
        end_time: Last time code.
        has_time_range: Whether the stage authors ``startTimeCode``/``endTimeCode``.
    """

    identifier: str
    up_axis: str
    meters_per_unit: float
    time_codes_per_second: float
    start_time: float
    end_time: float
    has_time_range: bool


@dataclass(frozen=True, eq=False)
class MeshData:
    """One mesh to draw.

    Attributes:
        path: Prim path.
        points: (P, 3) rest points in the prim's own space, stage units.
        faces: (T, 3) triangle vertex indices (fan-triangulated, holes dropped).
        skeleton: Index into ``RenderData.skeletons``, or -1 for a static prop.
        joint_indices: (P, k) influence joint indices in skeleton order (-1: no joint, identity).
        joint_weights: (P, k) influence weights as authored (UsdSkel does not renormalize).
        M_skel_geom: 4x4 ``geomBindTransform`` (prim space to skeleton space at bind time).
        M_world_mesh: 4x4 prim-to-world (metres) for static props; identity for skinned meshes.
        color: (3,) linear ``displayColor`` or NaN when none is authored.
        skinning_method: ``classicLinear`` or ``dualQuaternion`` (drawn as linear).
        normals: (P, 3) authored per-point normals (``primvars:normals`` or ``normals``
            with vertex or varying interpolation) in the prim's space, or None.
    """

    path: str
    points: np.ndarray
    faces: np.ndarray
    skeleton: int
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    M_skel_geom: np.ndarray
    M_world_mesh: np.ndarray
    color: np.ndarray
    skinning_method: str
    normals: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PinData:
    """A MODAN pin or contact (``ModanPin``), resolved to a skeleton joint.

    Attributes:
        name: Prim name.
        joint: Joint index in skeleton order.
        kind: ``"pin"`` or ``"contact"``.
        point_m: Held point in the joint frame, m.
        p_world_target_m: (3,) world target, m, or NaN when the pin has none.
        start_time: First time code held.
        end_time: Last time code held.
    """

    name: str
    joint: int
    kind: str
    point_m: np.ndarray
    p_world_target_m: np.ndarray
    start_time: float
    end_time: float


@dataclass(frozen=True, eq=False)
class SkeletonPoses:
    """A skeleton and its pose at each sample time of its animation.

    Attributes:
        path: Skeleton prim path.
        skel_root: Path of the SkelRoot that binds it.
        joints: Joint paths in skeleton order.
        parents: (J,) parent index per joint (-1 for roots).
        times: (F,) sample times (the animation's, or one time when static).
        T_local: (F, J, 4, 4) joint-local transforms, skeleton units.
        T_skel_joint: (F, J, 4, 4) joint transforms in skeleton space.
        skinning: (F, J, 4, 4) UsdSkel skinning transforms (``T_skel_joint @ inv(bind)``).
        T_skel_bind: (J, 4, 4) bind transforms in skeleton space.
        M_world_skel: 4x4 skeleton space to world metres (prim transforms and units).
        has_bind_pose: Whether the skeleton authors ``bindTransforms``.
        link_mass_kg: (J,) MODAN link masses, or None without ``ModanLinkAPI`` prims.
        link_com_m: (J, 3) link centres of mass in the joint frames, m (zeros without).
        pins: MODAN pins and contacts on this character.
    """

    path: str
    skel_root: str
    joints: tuple[str, ...]
    parents: np.ndarray
    times: np.ndarray
    T_local: np.ndarray
    T_skel_joint: np.ndarray
    skinning: np.ndarray
    T_skel_bind: np.ndarray
    M_world_skel: np.ndarray
    has_bind_pose: bool
    link_mass_kg: np.ndarray | None
    link_com_m: np.ndarray
    pins: tuple[PinData, ...]


@dataclass(frozen=True, eq=False)
class CameraData:
    """A USD camera sampled at some times (metres; apertures and focal length in mm).

    Attributes:
        path: Camera prim path.
        times: (F,) time codes.
        T_world_cam: (F, 4, 4) rigid camera-to-world, m (the camera looks along -Z, +Y up).
        projection: ``"perspective"`` or ``"orthographic"``.
        focal_length_mm: (F,) focal length.
        aperture_mm: (F, 2) horizontal and vertical aperture.
        aperture_offset_mm: (F, 2) horizontal and vertical aperture offsets.
        clipping_m: (F, 2) near and far clipping distances, m.
        window: (F, 4) left, right, bottom, top of the view window: at unit distance
            for a perspective camera (aperture / focal length), in metres for an
            orthographic one (aperture in tenths of a stage unit, as ``Gf.Camera``).
    """

    path: str
    times: np.ndarray
    T_world_cam: np.ndarray
    projection: str
    focal_length_mm: np.ndarray
    aperture_mm: np.ndarray
    aperture_offset_mm: np.ndarray
    clipping_m: np.ndarray
    window: np.ndarray


@dataclass(frozen=True, eq=False)
class RenderData:
    """Everything drawable on a stage.

    Attributes:
        meta: Stage metadata.
        meshes: Skinned meshes and static props.
        skeletons: Skeletons referenced by ``MeshData.skeleton``.
        cameras: Paths of the stage's camera prims.
    """

    meta: StageMeta
    meshes: tuple[MeshData, ...]
    skeletons: tuple[SkeletonPoses, ...]
    cameras: tuple[str, ...]


def read_stage_meta(stage: Usd.Stage) -> StageMeta:
    """Up axis, units, time codes per second and the frame range of a stage."""
    has_range = bool(stage.HasAuthoredTimeCodeRange())
    start, end = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    if not has_range:
        times = [t for root in _skel_roots(stage) for t in _root_sample_times(root)]
        if times:
            start, end = min(times), max(times)
    up = "Z" if str(UsdGeom.GetStageUpAxis(stage)) == "Z" else "Y"
    return StageMeta(identifier=stage.GetRootLayer().identifier, up_axis=up,
                     meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
                     time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
                     start_time=start, end_time=end, has_time_range=has_range)


def _skel_roots(stage: Usd.Stage) -> list[UsdSkel.Root]:
    return [UsdSkel.Root(p) for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdSkel.Root)]


def _root_sample_times(root: UsdSkel.Root) -> list[float]:
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    times: list[float] = []
    for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
        anim = cache.GetSkelQuery(binding.GetSkeleton()).GetAnimQuery()
        if anim:
            times += list(anim.GetJointTransformTimeSamples())
    return times


def _world_m(prim: Usd.Prim, mpu: float, time: Usd.TimeCode = DEFAULT) -> np.ndarray:
    M = to_numpy(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time))
    return np.diag([mpu, mpu, mpu, 1.0]) @ M


def triangulate(counts: np.ndarray, indices: np.ndarray, holes: np.ndarray | None = None,
                *, left_handed: bool = False) -> np.ndarray:
    """Fan-triangulate USD polygons.

    Args:
        counts: (N,) ``faceVertexCounts``.
        indices: ``faceVertexIndices``.
        holes: ``holeIndices`` (faces to drop).
        left_handed: Flip the winding of ``orientation = leftHanded`` meshes.

    Returns:
        (T, 3) int32 triangles, counter-clockwise seen from the front.
    """
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    keep = counts >= 3
    if holes is not None and len(holes):
        keep[np.asarray(holes, dtype=np.int64)] = False
    n_tri = np.where(keep, counts - 2, 0)
    face = np.repeat(np.arange(counts.size), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    first = starts[face]
    tris = np.stack([indices[first], indices[first + k + 1], indices[first + k + 2]], axis=1)
    if left_handed:
        tris = tris[:, ::-1]
    return np.ascontiguousarray(tris, dtype=np.int32)


def _mesh_geometry(mesh: UsdGeom.Mesh) -> tuple[np.ndarray, np.ndarray] | None:
    attr = mesh.GetPointsAttr()
    points = attr.Get(DEFAULT)
    if points is None:
        points = attr.Get(Usd.TimeCode.EarliestTime())
    counts, indices = mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()
    if points is None or counts is None or indices is None or len(points) == 0 or len(counts) == 0:
        return None
    faces = triangulate(np.array(counts), np.array(indices), np.array(mesh.GetHoleIndicesAttr().Get() or []),
                        left_handed=mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded)
    points = np.array(points, dtype=float)
    if faces.size == 0 or faces.max() >= len(points):
        return None
    return points, faces


def _display_color(mesh: UsdGeom.Mesh) -> np.ndarray:
    primvar = mesh.GetDisplayColorPrimvar()
    value = primvar.ComputeFlattened() if primvar and primvar.HasValue() else None
    if value is None or len(value) == 0:
        return np.full(3, np.nan)
    return np.array(value, dtype=float).mean(axis=0)


def _normals(mesh: UsdGeom.Mesh, n_points: int) -> np.ndarray | None:
    primvar = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if primvar and primvar.HasValue():
        values, interpolation = primvar.ComputeFlattened(), primvar.GetInterpolation()
    else:
        values, interpolation = mesh.GetNormalsAttr().Get(), mesh.GetNormalsInterpolation()
    if values is None or len(values) != n_points or interpolation not in (UsdGeom.Tokens.vertex,
                                                                          UsdGeom.Tokens.varying):
        return None
    return np.array(values, dtype=float)


def _drawable(prim: Usd.Prim) -> bool:
    image = UsdGeom.Imageable(prim)
    return image.ComputeVisibility() != UsdGeom.Tokens.invisible and image.ComputePurpose() != UsdGeom.Tokens.guide


def _influences(query: UsdSkel.SkinningQuery, joints: tuple[str, ...], n_points: int) -> tuple[np.ndarray, np.ndarray]:
    result = query.ComputeJointInfluences(DEFAULT)
    if not result:
        raise StageError(f"UsdSkel could not read the joint influences of {query.GetPrim().GetPath()}")
    k = int(query.GetNumInfluencesPerComponent())
    idx = np.array(result[0], dtype=np.int64).reshape(-1, k)
    w = np.array(result[1], dtype=float).reshape(-1, k)
    if query.GetInterpolation() == UsdGeom.Tokens.constant:
        idx, w = np.repeat(idx[:1], n_points, axis=0), np.repeat(w[:1], n_points, axis=0)
    order = query.GetJointOrder()
    if order:  # the mesh lists its own joints: map them to skeleton order (-1 when absent)
        lookup = {name: i for i, name in enumerate(joints)}
        remap = np.array([lookup.get(str(name), -1) for name in order], dtype=np.int64)
        idx = np.where((idx >= 0) & (idx < remap.size), remap[np.clip(idx, 0, remap.size - 1)], -1)
    idx = np.where((idx >= 0) & (idx < len(joints)), idx, -1)
    return idx.astype(np.int32), w


def _link_masses(stage: Usd.Stage, root: Usd.Prim, joints: tuple[str, ...]) -> tuple[np.ndarray | None, np.ndarray]:
    prims = [p for p in Usd.PrimRange(root) if "ModanLinkAPI" in p.GetAppliedSchemas()]
    com = np.zeros((len(joints), 3))
    if not prims:
        return None, com
    mass = np.zeros(len(joints))
    index = {j: i for i, j in enumerate(joints)}
    for prim in prims:
        i = index.get(str(prim.GetAttribute("modan:joint").Get() or ""))
        if i is not None:
            mass[i] = float(prim.GetAttribute("modan:mass").Get() or 0.0)
            value = prim.GetAttribute("modan:centerOfMass").Get()
            com[i] = np.array(value if value is not None else (0.0, 0.0, 0.0), dtype=float)
    return mass, com


def _pins(stage: Usd.Stage, root: Usd.Prim, joints: tuple[str, ...]) -> tuple[PinData, ...]:
    from modan_usd.usd.annotations_io import read_pins

    if not any(p.GetTypeName() == "ModanPin" for p in Usd.PrimRange(root)):
        return ()
    names = {j.rsplit("/", 1)[-1]: i for i, j in enumerate(joints)}
    out = []
    for pin in read_pins(stage, root):
        if pin.link not in names:
            continue
        target = np.full(3, np.nan) if pin.p_world_target_m is None else np.asarray(pin.p_world_target_m, float)
        out.append(PinData(pin.name, names[pin.link], pin.kind, np.asarray(pin.point_m, float), target,
                           float(pin.start_time), float(pin.end_time)))
    return tuple(out)


def _poses(stage: Usd.Stage, root: UsdSkel.Root, query: UsdSkel.SkeletonQuery, mpu: float,
           times: np.ndarray | None) -> SkeletonPoses:
    skeleton = query.GetSkeleton()
    joints = tuple(str(j) for j in query.GetJointOrder())
    if times is None:
        anim = query.GetAnimQuery()
        samples = list(anim.GetJointTransformTimeSamples()) if anim else []
        times = np.array(sorted(samples) or [float(stage.GetStartTimeCode())])
    times = np.atleast_1d(np.asarray(times, dtype=float))
    local, skel, skin = [], [], []
    has_bind = bool(query.HasBindPose())
    anim_query = query.GetAnimQuery()
    anim = UsdSkel.Animation(anim_query.GetPrim()) if anim_query and anim_query.GetPrim().IsA(UsdSkel.Animation) \
        else None
    for t in times:
        code = Usd.TimeCode(float(t))
        if anim is not None:
            check_sample_sizes(anim, float(t))
        local.append(to_numpy(query.ComputeJointLocalTransforms(code, False)))
        skel.append(to_numpy(query.ComputeJointSkelTransforms(code, False)))
        xf = query.ComputeSkinningTransforms(code) if has_bind else None
        skin.append(to_numpy(xf) if xf is not None else skel[-1])
    check_local_transforms(np.stack(local), times, joints, str(root.GetPath()))
    bind = skeleton.GetBindTransformsAttr().Get()
    T_bind = to_numpy(bind) if has_bind and bind is not None else np.tile(np.eye(4), (len(joints), 1, 1))
    mass, com = _link_masses(stage, root.GetPrim(), joints)
    return SkeletonPoses(
        path=str(skeleton.GetPath()), skel_root=str(root.GetPath()), joints=joints,
        parents=np.array(query.GetTopology().GetParentIndices(), dtype=int), times=times,
        T_local=np.stack(local), T_skel_joint=np.stack(skel), skinning=np.stack(skin), T_skel_bind=T_bind,
        M_world_skel=_world_m(skeleton.GetPrim(), mpu), has_bind_pose=has_bind,
        link_mass_kg=mass, link_com_m=com, pins=_pins(stage, root.GetPrim(), joints))


def _skinned_meshes(stage: Usd.Stage, mpu: float, times: np.ndarray | None
                    ) -> tuple[list[MeshData], list[SkeletonPoses], set[str]]:
    meshes, skeletons, bound = [], [], set()
    for root in _skel_roots(stage):
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.TraverseInstanceProxies())
        for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
            query = cache.GetSkelQuery(binding.GetSkeleton())
            if not query:
                continue
            targets = [q for q in binding.GetSkinningTargets()
                       if q.GetPrim().IsA(UsdGeom.Mesh) and q.HasJointInfluences() and _drawable(q.GetPrim())]
            if not targets:
                continue
            poses = _poses(stage, root, query, mpu, times)
            for q in targets:
                geometry = _mesh_geometry(UsdGeom.Mesh(q.GetPrim()))
                bound.add(str(q.GetPrim().GetPath()))
                if geometry is None:
                    continue
                points, faces = geometry
                idx, w = _influences(q, poses.joints, len(points))
                mesh = UsdGeom.Mesh(q.GetPrim())
                meshes.append(MeshData(
                    path=str(q.GetPrim().GetPath()), points=points, faces=faces, skeleton=len(skeletons),
                    joint_indices=idx, joint_weights=w, M_skel_geom=to_numpy(q.GetGeomBindTransform(DEFAULT)),
                    M_world_mesh=np.eye(4), color=_display_color(mesh), skinning_method=str(q.GetSkinningMethod()),
                    normals=_normals(mesh, len(points))))
            skeletons.append(poses)
    return meshes, skeletons, bound


def _static_meshes(stage: Usd.Stage, mpu: float, bound: set[str]) -> list[MeshData]:
    meshes = []
    prims = [p for p in stage.Traverse(Usd.TraverseInstanceProxies())
             if p.IsA(UsdGeom.Mesh) and str(p.GetPath()) not in bound and _drawable(p)]
    if any(UsdGeom.Imageable(p).ComputePurpose() == UsdGeom.Tokens.render for p in prims):
        prims = [p for p in prims if UsdGeom.Imageable(p).ComputePurpose() != UsdGeom.Tokens.proxy]
    for prim in prims:
        geometry = _mesh_geometry(UsdGeom.Mesh(prim))
        if geometry is None:
            continue
        points, faces = geometry
        n = len(points)
        meshes.append(MeshData(
            path=str(prim.GetPath()), points=points, faces=faces, skeleton=-1,
            joint_indices=np.full((n, 1), -1, dtype=np.int32), joint_weights=np.ones((n, 1)),
            M_skel_geom=np.eye(4), M_world_mesh=_world_m(prim, mpu), color=_display_color(UsdGeom.Mesh(prim)),
            skinning_method="none", normals=_normals(UsdGeom.Mesh(prim), n)))
    return meshes


def list_cameras(stage: Usd.Stage) -> tuple[str, ...]:
    """Paths of every ``UsdGeom.Camera`` prim on the stage."""
    return tuple(str(p.GetPath()) for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdGeom.Camera))


def read_render_data(stage: Usd.Stage, *, times: np.ndarray | None = None) -> RenderData:
    """Read everything drawable on a stage.

    Args:
        stage: The stage.
        times: Time codes at which to sample each skeleton; default: its
            animation's own samples (a renderer interpolates between them).

    Returns:
        Meshes, skeletons with poses, cameras and metadata, in metres.

    Raises:
        StageError: When the stage has no mesh to draw.
    """
    meta = read_stage_meta(stage)
    mpu = meta.meters_per_unit
    skinned, skeletons, bound = _skinned_meshes(stage, mpu, times)
    meshes = skinned + _static_meshes(stage, mpu, bound)
    if not meshes:
        raise StageError(f"'{meta.identifier}' has nothing to draw: no visible Mesh prim with points and faces "
                         "(skinned or static)")
    return RenderData(meta=meta, meshes=tuple(meshes), skeletons=tuple(skeletons), cameras=list_cameras(stage))


def read_camera(stage: Usd.Stage, path: str, times: np.ndarray) -> CameraData:
    """Sample a camera prim at the given time codes.

    Raises:
        InputError: When ``path`` is not a camera; the message lists the cameras.
    """
    prim = stage.GetPrimAtPath(path) if path.startswith("/") else Usd.Prim()
    if not prim or not prim.IsA(UsdGeom.Camera):
        raise unknown_name("camera", path, list_cameras(stage))
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    times = np.atleast_1d(np.asarray(times, dtype=float))
    rows = []
    for t in times:
        cam: Gf.Camera = UsdGeom.Camera(prim).GetCamera(Usd.TimeCode(float(t)))
        T = to_numpy(cam.transform)
        R = T[:3, :3] / np.linalg.norm(T[:3, :3], axis=0)
        T_rigid = np.eye(4)
        T_rigid[:3, :3], T_rigid[:3, 3] = R, T[:3, 3] * mpu
        clip = cam.clippingRange
        rows.append((T_rigid, cam.focalLength, (cam.horizontalAperture, cam.verticalAperture),
                     (cam.horizontalApertureOffset, cam.verticalApertureOffset), (clip.min * mpu, clip.max * mpu),
                     cam.projection))
    projection = "orthographic" if rows[0][5] == Gf.Camera.Orthographic else "perspective"
    focal = np.array([r[1] for r in rows], dtype=float)
    aperture = np.array([r[2] for r in rows], dtype=float)
    offset = np.array([r[3] for r in rows], dtype=float)
    lo, hi = offset - 0.5 * aperture, offset + 0.5 * aperture
    window = np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1)
    window = window * (Gf.Camera.APERTURE_UNIT * mpu) if projection == "orthographic" else window / focal[:, None]
    return CameraData(path=path, times=times, T_world_cam=np.stack([r[0] for r in rows]), projection=projection,
                      focal_length_mm=focal, aperture_mm=aperture, aperture_offset_mm=offset,
                      clipping_m=np.array([r[4] for r in rows], dtype=float), window=window)


def usd_camera_matrices(stage: Usd.Stage, path: str, time: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference view and projection matrices from ``Gf.Frustum`` (for tests; stage units).

    The frustum's window is conformed to ``aspect`` by growing it (the whole
    aperture stays visible), as ``CameraUtilConformWindow`` with ``Fit`` does.

    Returns:
        ``(view, projection)`` column-vector 4x4 (OpenGL clip-space conventions).
    """
    cam = UsdGeom.Camera(stage.GetPrimAtPath(path)).GetCamera(Usd.TimeCode(float(time)))
    frustum = cam.frustum
    window = frustum.GetWindow()
    size = window.GetSize()
    if size[0] / size[1] < aspect:
        grow = 0.5 * (size[1] * aspect - size[0])
        window = Gf.Range2d(window.GetMin() - Gf.Vec2d(grow, 0), window.GetMax() + Gf.Vec2d(grow, 0))
    else:
        grow = 0.5 * (size[0] / aspect - size[1])
        window = Gf.Range2d(window.GetMin() - Gf.Vec2d(0, grow), window.GetMax() + Gf.Vec2d(0, grow))
    frustum.SetWindow(window)
    return to_numpy(frustum.ComputeViewMatrix()), to_numpy(frustum.ComputeProjectionMatrix())


def usdskel_skinned_points(stage: Usd.Stage, mesh_path: str, time: float) -> np.ndarray:
    """UsdSkel's own skinned points of a mesh at a time, in world metres (the reference for tests).

    Uses ``SkeletonQuery.ComputeSkinningTransforms`` and
    ``SkinningQuery.ComputeSkinnedPoints`` (skeleton space), then the
    skeleton prim's world transform and the stage's ``metersPerUnit``.

    Raises:
        StageError: When ``mesh_path`` is not a skinned mesh.
    """
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    code = Usd.TimeCode(float(time))
    for root in _skel_roots(stage):
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.TraverseInstanceProxies())
        for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
            for q in binding.GetSkinningTargets():
                if str(q.GetPrim().GetPath()) != mesh_path:
                    continue
                skel_query = cache.GetSkelQuery(binding.GetSkeleton())
                xforms = skel_query.ComputeSkinningTransforms(code)
                points = UsdGeom.Mesh(q.GetPrim()).GetPointsAttr().Get(DEFAULT)
                if points is None:
                    points = UsdGeom.Mesh(q.GetPrim()).GetPointsAttr().Get(Usd.TimeCode.EarliestTime())
                if not q.ComputeSkinnedPoints(xforms, points, code):
                    raise StageError(f"UsdSkel could not skin {mesh_path} at time {time}")
                p = np.array(points, dtype=float)
                M = _world_m(binding.GetSkeleton().GetPrim(), mpu, code)
                return p @ M[:3, :3].T + M[:3, 3]
    raise StageError(f"'{mesh_path}' is not a mesh skinned by UsdSkel on this stage")
