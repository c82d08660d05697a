"""The scene: what to draw at any time, built from ``modan_usd.usd.render_io`` data (no GL, no pxr).

Meshes are merged into one :class:`MeshBatch` per skeleton (plus one for
static props) holding bind-space vertices and up to eight influences per
vertex; a pose is a skinning palette per skeleton. At an animation sample the
palette is UsdSkel's own ``ComputeSkinningTransforms``; between samples the
joint-local components are interpolated as UsdSkel interpolates them and
composed by forward kinematics (see :mod:`modan_usd_viewer.pose`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from modan_usd_viewer.overlays import Overlays
from modan_usd_viewer.pose import apply, decompose_trs, forward_kinematics, interpolate_locals, rigid_part, skin_points

if TYPE_CHECKING:  # types only: the viewer never imports pxr at run time through these
    from modan_usd.usd.render_io import MeshData, RenderData, SkeletonPoses, StageMeta

MAX_INFLUENCES = 8
DEFAULT_COLOR = np.array([0.55, 0.50, 0.45])
"""Linear clay colour of meshes without ``displayColor``."""


@dataclass(frozen=True, eq=False)
class MeshBatch:
    """Vertices of every mesh bound to one skeleton (or of all static props), ready for a GPU.

    Attributes:
        skeleton: Index of the skeleton track, -1 for static props (positions in world metres).
        positions: (V, 3) float32 bind-space positions (skeleton units).
        normals: (V, 3) float32 unit normals in the same space.
        joints: (V, 8) int32 palette indices; the palette's size means identity.
        weights: (V, 8) float32 weights.
        colors: (V, 3) float32 linear colours.
        indices: (3T,) uint32 triangle indices.
        paths: Prim paths of the merged meshes.
    """

    skeleton: int
    positions: np.ndarray
    normals: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    colors: np.ndarray
    indices: np.ndarray
    paths: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class SkeletonTrack:
    """A skeleton's samples in the form the scene interpolates.

    Attributes:
        poses: The ``render_io.SkeletonPoses`` it came from.
        t_local: (F, J, 3) joint-local translations.
        q_local: (F, J, 4) joint-local rotations (x, y, z, w).
        s_local: (F, J, 3) joint-local scales.
        T_bind_inv: (J, 4, 4) inverse bind transforms.
        names: Joint names (last path component).
    """

    poses: SkeletonPoses
    t_local: np.ndarray
    q_local: np.ndarray
    s_local: np.ndarray
    T_bind_inv: np.ndarray
    names: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class SkeletonPose:
    """One skeleton at one time.

    Attributes:
        palette: (J, 4, 4) skinning transforms in skeleton space.
        M_world_skel: 4x4 skeleton space to world metres.
        T_world_joint: (J, 4, 4) rigid joint frames in the world, m.
    """

    palette: np.ndarray
    M_world_skel: np.ndarray
    T_world_joint: np.ndarray


@dataclass(frozen=True, eq=False)
class ContactForces:
    """Contact forces to draw (from a dynamics solve), sampled at times.

    Attributes:
        times: (F,) time codes.
        points_m: (F, C, 3) application points, world m.
        forces_n: (F, C, 3) forces, N (zero rows are not drawn).
    """

    times: np.ndarray
    points_m: np.ndarray
    forces_n: np.ndarray


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals."""
    tri = points[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(points)
    for corner in range(3):
        np.add.at(normals, faces[:, corner], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0, normals / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 1.0]))


def _fit_influences(idx: np.ndarray, w: np.ndarray, identity: int) -> tuple[np.ndarray, np.ndarray]:
    """Pad or cut influences to MAX_INFLUENCES (the largest kept, their sum preserved)."""
    idx = np.where(idx < 0, identity, idx)
    k = idx.shape[1]
    if k > MAX_INFLUENCES:
        order = np.argsort(-w, axis=1)[:, :MAX_INFLUENCES]
        total = w.sum(axis=1, keepdims=True)
        idx, w = np.take_along_axis(idx, order, 1), np.take_along_axis(w, order, 1)
        kept = w.sum(axis=1, keepdims=True)
        w = w * np.where(kept > 0, total / np.where(kept > 0, kept, 1.0), 1.0)
    pad = MAX_INFLUENCES - idx.shape[1]
    idx = np.pad(idx, ((0, 0), (0, pad)), constant_values=identity)
    w = np.pad(w, ((0, 0), (0, pad)))
    return idx.astype(np.int32), w.astype(np.float32)


def build_batch(meshes: list[MeshData], skeleton: int, n_joints: int) -> MeshBatch:
    """Merge ``render_io.MeshData`` of one skeleton (or static props) into a batch."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("p", "n", "j", "w", "c", "i")}
    offset = 0
    for k, mesh in enumerate(meshes):
        M = mesh.M_skel_geom if skeleton >= 0 else mesh.M_world_mesh
        p = apply(M, mesh.points)
        j, w = _fit_influences(mesh.joint_indices, mesh.joint_weights, n_joints)
        color = mesh.color if np.isfinite(mesh.color).all() else DEFAULT_COLOR * (1.0 + 0.08 * (k % 2))
        parts["p"].append(p)
        if mesh.normals is not None:  # authored normals, carried like tangent-space covectors
            n = mesh.normals @ np.linalg.inv(M[:3, :3])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        else:
            n = vertex_normals(p, mesh.faces)
        parts["n"].append(n)
        parts["j"].append(j)
        parts["w"].append(w)
        parts["c"].append(np.tile(color, (len(p), 1)))
        parts["i"].append(mesh.faces.reshape(-1) + offset)
        offset += len(p)
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return MeshBatch(skeleton, cat["p"].astype(np.float32), cat["n"].astype(np.float32), cat["j"], cat["w"],
                     cat["c"].astype(np.float32), cat["i"].astype(np.uint32), tuple(m.path for m in meshes))


def build_track(poses: SkeletonPoses) -> SkeletonTrack:
    """Decompose a skeleton's sampled local transforms for interpolation."""
    t, q, s = decompose_trs(poses.T_local)
    return SkeletonTrack(poses, t, q, s, np.linalg.inv(poses.T_skel_bind),
                         tuple(j.rsplit("/", 1)[-1] for j in poses.joints))


@dataclass(eq=False)
class Scene:
    """Everything to draw, and the settings of what is shown.

    Attributes:
        meta: ``render_io.StageMeta`` (up axis, units, frame range).
        batches: Mesh batches.
        tracks: Skeleton tracks (indexed by ``MeshBatch.skeleton``).
        overlays: Which overlays are shown.
        contact_forces: Optional contact forces to draw.
        cameras: Camera prim paths of the stage.
    """

    meta: StageMeta
    batches: tuple[MeshBatch, ...]
    tracks: tuple[SkeletonTrack, ...]
    overlays: Overlays = field(default_factory=Overlays)
    contact_forces: ContactForces | None = None
    cameras: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self._pose_cache = lru_cache(maxsize=256)(self._pose_uncached)
        self._size_m: float | None = None

    @classmethod
    def from_render_data(cls, data: RenderData, *, overlays: Overlays | None = None) -> Scene:
        """Build a scene from ``modan_usd.usd.render_io.read_render_data``."""
        tracks = tuple(build_track(p) for p in data.skeletons)
        batches = []
        for s, track in enumerate(tracks):
            meshes = [m for m in data.meshes if m.skeleton == s]
            if meshes:
                batches.append(build_batch(meshes, s, len(track.names)))
        static = [m for m in data.meshes if m.skeleton < 0]
        if static:
            batches.append(build_batch(static, -1, 0))
        return cls(data.meta, tuple(batches), tracks, overlays or Overlays(), cameras=tuple(data.cameras))

    @property
    def up_axis(self) -> str:
        """``"Y"`` or ``"Z"``."""
        return self.meta.up_axis

    @property
    def up_vector(self) -> np.ndarray:
        """Unit up vector of the world."""
        return np.array([0.0, 0.0, 1.0]) if self.up_axis == "Z" else np.array([0.0, 1.0, 0.0])

    def pose_at(self, time: float) -> tuple[SkeletonPose, ...]:
        """Every skeleton's pose at a time code (held before the first and after the last sample)."""
        return self._pose_cache(float(time))

    def _pose_uncached(self, time: float) -> tuple[SkeletonPose, ...]:
        out = []
        for track in self.tracks:
            p = track.poses
            hit = np.flatnonzero(np.abs(p.times - time) < 1e-9)
            if hit.size:
                palette, K = p.skinning[hit[0]], p.T_skel_joint[hit[0]]
            else:
                K = forward_kinematics(p.parents, interpolate_locals(p.times, track.t_local, track.q_local,
                                                                     track.s_local, time))
                palette = K @ track.T_bind_inv if p.has_bind_pose else K
            out.append(SkeletonPose(palette, p.M_world_skel, rigid_part(p.M_world_skel @ K)))
        return tuple(out)

    def world_points(self, batch: MeshBatch, time: float) -> np.ndarray:
        """A batch's vertices at a time in world metres, skinned with numpy (the GPU does the same)."""
        if batch.skeleton < 0:
            return batch.positions.astype(float)
        pose = self.pose_at(time)[batch.skeleton]
        p = skin_points(batch.positions.astype(float), batch.joints, batch.weights.astype(float), pose.palette)
        return apply(pose.M_world_skel, p)

    def bounds(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box of every vertex over some times (at most 64 of them are used), m."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if times.size > 64:
            times = times[np.linspace(0, times.size - 1, 64).round().astype(int)]
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for t in times:
            for batch in self.batches:
                p = self.world_points(batch, t)
                lo, hi = np.minimum(lo, p.min(0)), np.maximum(hi, p.max(0))
        return lo, hi

    def size_m(self) -> float:
        """Height of the drawn geometry at the first frame (along the up axis), m (computed once)."""
        if self._size_m is None:
            lo, hi = self.bounds(np.array([self.meta.start_time]))
            self._size_m = float(max((hi - lo) @ self.up_vector, 1e-3))
        return self._size_m

    def joint_positions(self, time: float) -> list[np.ndarray]:
        """(J, 3) world joint positions of every skeleton, m."""
        return [pose.T_world_joint[:, :3, 3] for pose in self.pose_at(time)]

    def center_of_mass(self, time: float) -> list[np.ndarray | None]:
        """Centre of mass of each skeleton from its MODAN link masses (None without), world m."""
        out: list[np.ndarray | None] = []
        for track, pose in zip(self.tracks, self.pose_at(time), strict=True):
            mass = track.poses.link_mass_kg
            if mass is None or mass.sum() <= 0:
                out.append(None)
                continue
            T = pose.T_world_joint
            com = np.einsum("jab,jb->ja", T[:, :3, :3], track.poses.link_com_m) + T[:, :3, 3]
            out.append(mass @ com / mass.sum())
        return out

    def has_masses(self) -> bool:
        """Whether any skeleton carries MODAN link masses."""
        return any(t.poses.link_mass_kg is not None for t in self.tracks)

    def leaf_joints(self, skeleton: int) -> tuple[int, ...]:
        """Joints without children (the default trail joints)."""
        parents = self.tracks[skeleton].poses.parents
        return tuple(int(j) for j in range(len(parents)) if j not in set(parents.tolist()))
