"""One sweep of Pinocchio over every frame: inverse dynamics, inverse inertia, contact Jacobians.

Per frame ``i`` (one reused ``pin.Data``; the only per-frame Python work is
the Pinocchio calls and copies into stacked arrays):

* ``g_i = RNEA(q_i, v_i, a_i) = M(q_i) a_i + b(q_i, v_i)``;
* ``M(q_i)`` (CRBA) and ``M(q_i)^-1`` (``computeMinverse``), for forward
  dynamics as ``a = M^-1 (tau - b)`` (the same accelerations as ABA) and the
  inertia-weighted corrections;
* the Jacobians (``LOCAL_WORLD_ALIGNED``) and placements of the links that
  carry contact points, the root placement and the centre of mass.

A frame whose ``q`` equals (bit for bit) the one last swept into the same
buffer slot, or into the other slot, keeps or copies its configuration-only
quantities (``M``, ``M^-1``, link Jacobians and placements) instead of
recomputing them: held key frames and the segments a line-search try leaves
unchanged then cost one RNEA each.

The free root's rows of ``g`` are the wrench at the root joint in the root's
own frame (force in N, then torque about the root origin in N m);
:func:`root_wrench_world` re-expresses such rows in world axes about the
centre of mass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.contacts import ContactPoint
from modan_usd.solvers.motion.rotations import skew
from modan_usd.solvers.motion.sweep_kernels import point_link_jacobians, quaternion_matrices
from modan_usd.solvers.se3_table import frame_table, homogeneous, joint_table


@dataclass(frozen=True, eq=False)
class Sweep:
    """Per-frame dynamics quantities, stacked over frames.

    Attributes:
        g: (F, nv) inverse-dynamics generalized forces ``M a + b``.
        M: (F, nv, nv) joint-space inertia, or None when not asked for.
        Minv: (F, nv, nv) its inverse, or None.
        J_points: (F, P, 3, nv) Jacobians of the contact points (world axes).
        p_points: (F, P, 3) world positions of the contact points, m.
        R_root: (F, 3, 3) root rotation in the world.
        p_root: (F, 3) root position, m.
        com: (F, 3) centre of mass, m.
    """

    g: np.ndarray
    M: np.ndarray | None
    Minv: np.ndarray | None
    J_points: np.ndarray
    p_points: np.ndarray
    R_root: np.ndarray
    p_root: np.ndarray
    com: np.ndarray


class _SlotBuffers:
    """One slot's reused arrays and the configurations (``Q_rad``, NaN = none) they were computed at.

    Link placements are kept as :func:`.frame_table` rows (R column-major, then t); ``J_joints`` holds
    each frame's joint Jacobians ``data.J`` (world axes at the origin), from which the links' follow.
    """

    PER_Q = ("M", "Minv", "J_points", "p_points", "R_root", "p_root", "com")  # what a frame's q alone gives

    def __init__(self, F: int, nq: int, nv: int, L: int, P: int) -> None:
        self.Q_rad = np.full((F, nq), np.nan)
        self.M, self.Minv = np.empty((F, nv, nv)), np.empty((F, nv, nv))
        self.J_joints, self.P_links = np.empty((F, 6, nv)), np.empty((F, L, 12))
        self.J_points, self.p_points = np.empty((F, P, 3, nv)), np.empty((F, P, 3))
        self.R_root, self.p_root, self.com = np.empty((F, 3, 3)), np.empty((F, 3)), np.empty((F, 3))


class DynamicsWorkspace:
    """Reusable Pinocchio workspace for sweeps of one model and one set of contact points."""

    def __init__(self, kin: KinematicModel, points: Sequence[ContactPoint]) -> None:
        """Prepare the workspace.

        Args:
            kin: The kinematic model.
            points: Contact points whose Jacobians each sweep returns.
        """
        self.kin = kin
        self.model = kin.model
        self.data = kin.create_data()
        self.points = tuple(points)
        links = sorted({kin.character.index(p.link) for p in self.points})
        self.link_frames = [int(kin.frame_ids[i]) for i in links]
        slot = {link: k for k, link in enumerate(links)}
        self.point_link = np.array([slot[kin.character.index(p.link)] for p in self.points], dtype=int)
        self.point_local = np.array([p.point_m for p in self.points], dtype=float).reshape(-1, 3)
        self.root_joint = int(kin.joint_ids[0])
        self._frame_rows = frame_table(self.model, self.data)
        self._link_frames = np.array(self.link_frames, dtype=int)
        # a link frame placed on its joint's frame (identity placement, as every moving link's is) has the
        # joint's placement, and its LOCAL_WORLD_ALIGNED Jacobian is the joint Jacobians' support columns
        # shifted to its origin: computed here for all fresh frames at once (bit for bit getFrameJacobian's)
        model = self.model
        link_joints = [int(model.frames[f].parentJoint) for f in self.link_frames]
        self._direct = all(np.array_equal(model.frames[f].placement.homogeneous, np.eye(4)) for f in self.link_frames)
        self._joint_rows = joint_table(model, self.data)
        self._link_joints = np.array(link_joints, dtype=int)
        self._J_data = self.data.J  # live (6, nv) view, filled by computeMinverse's forward pass
        support = np.zeros((len(link_joints), kin.nv), dtype=bool)
        for k, j in enumerate(link_joints):
            for s in model.supports[j]:
                if s > 0:
                    support[k, model.joints[s].idx_v:model.joints[s].idx_v + model.joints[s].nv] = True
        self._point_support = np.ascontiguousarray(support[self.point_link])
        self._slots: dict[tuple[int, int], _SlotBuffers] = {}

    def _buffers(self, slot: int, F: int) -> _SlotBuffers:
        # fresh (F, nv, nv) arrays cost page faults every call; reuse one set per slot
        key = (slot, F)
        if key not in self._slots:
            self._slots[key] = _SlotBuffers(F, self.kin.nq, self.kin.nv, len(self.link_frames), len(self.points))
        return self._slots[key]

    def forget(self, slot: int | None = None) -> None:
        """Drop what a slot (or every slot) remembers, so that its next sweep recomputes every frame."""
        for (s, _), buffers in self._slots.items():
            if slot is None or s == slot:
                buffers.Q_rad.fill(np.nan)

    def sweep(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, *, inertia: bool = True, slot: int = 0) -> Sweep:
        """Run the per-frame Pinocchio calls.

        With ``inertia``, the configuration-only quantities (``M``, ``M^-1``, link Jacobians and
        placements) of a frame whose ``q`` equals, bit for bit, the one last swept into this slot
        are kept, and those equal to the other slot's are copied from there: Pinocchio's results
        depend on ``q`` alone, so the sweep returns exactly what recomputing them would.

        Args:
            Q: (F, nq) configurations.
            V: (F, nv) velocities.
            A: (F, nv) accelerations.
            inertia: Also compute ``M`` and ``M^-1`` on every frame.
            slot: Which of the workspace's reused buffers to fill: with ``inertia``, every array of
                the sweep but ``g`` is a view of them and stays valid until the next sweep into
                the same slot (callers keep one evaluation per slot and never write into them).

        Returns:
            The stacked quantities.
        """
        model, data = self.model, self.data
        F, nv, L = Q.shape[0], self.kin.nv, len(self.link_frames)
        g = np.empty((F, nv))
        lwa = pin.LOCAL_WORLD_ALIGNED
        frames = self.link_frames
        if not inertia:
            J_links = np.empty((F, L, 6, nv))
            T_links = np.empty((F, L, 4, 4))
            com = np.empty((F, 3))
            for i in range(F):
                q = Q[i]
                g[i] = pin.rnea(model, data, q, V[i], A[i])
                pin.computeJointJacobians(model, data, q)
                for k, fid in enumerate(frames):
                    J_links[i, k] = pin.getFrameJacobian(model, data, fid, lwa)
                    T_links[i, k] = data.oMf[fid].homogeneous
                com[i] = pin.centerOfMass(model, data, pin.POSITION, False)
            R_root, p_root = self._root_placements(Q)
            J_points, p_points = self._points(J_links[:, self.point_link], T_links)
            return Sweep(g, None, None, J_points, p_points, R_root, p_root, com)
        buf = self._buffers(slot, F)
        M, Minv, J_joints, P_links = buf.M, buf.Minv, buf.J_joints, buf.P_links
        direct, J_data = self._direct, self._J_data
        table, link_frames = (self._joint_rows, self._link_joints) if direct else (self._frame_rows, self._link_frames)
        J_links = None if direct else np.empty((F, L, 6, nv))
        kept = (Q == buf.Q_rad).all(axis=1)
        other = self._slots.get((1 - slot, F))
        copied = ~kept & (Q == other.Q_rad).all(axis=1) if other is not None else np.zeros(F, dtype=bool)
        for i, (keep, copy) in enumerate(zip(kept.tolist(), copied.tolist(), strict=True)):
            q = Q[i]
            g[i] = pin.rnea(model, data, q, V[i], A[i])
            if keep or copy:
                continue
            M[i] = pin.crba(model, data, q)
            # computeMinverse's forward pass fills the joint Jacobians and placements (as
            # computeJointJacobians does, bit for bit), which the frame Jacobians read
            Minv[i] = pin.computeMinverse(model, data, q)
            if direct:
                J_joints[i] = J_data
            else:
                for k, fid in enumerate(frames):
                    J_links[i, k] = pin.getFrameJacobian(model, data, fid, lwa)  # also writes data.oMf[fid]
            P_links[i] = table[link_frames]
        fresh = np.flatnonzero(~kept & ~copied)
        if fresh.size:
            # the configuration-only quantities of the fresh frames (each frame's arithmetic is its own)
            R, p = self._root_placements(Q[fresh])
            buf.R_root[fresh], buf.p_root[fresh] = R, p
            buf.com[fresh] = p + (R @ self._com_in_root(M, fresh)[..., None])[..., 0]
            T_fresh = homogeneous(P_links[fresh])
            Jl = self._point_links(J_joints[fresh], T_fresh) if direct \
                else J_links[fresh[:, None], self.point_link[None, :]]
            buf.J_points[fresh], buf.p_points[fresh] = self._points(Jl, T_fresh)
        pulled = np.flatnonzero(copied)
        if pulled.size:
            for name in _SlotBuffers.PER_Q:
                getattr(buf, name)[pulled] = getattr(other, name)[pulled]
        buf.Q_rad[~kept] = Q[~kept]
        return Sweep(g, M, Minv, buf.J_points, buf.p_points, buf.R_root, buf.p_root, buf.com)

    def _point_links(self, J: np.ndarray, T_links: np.ndarray) -> np.ndarray:
        """(n, P, 6, nv) each contact point's link Jacobian (``LOCAL_WORLD_ALIGNED``) from (n, 6, nv) ``data.J``."""
        origins = np.ascontiguousarray(T_links[:, self.point_link][..., :3, 3])
        return point_link_jacobians(J, origins, self._point_support)

    def _points(self, Jl: np.ndarray, T_links: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact-point Jacobians (n, P, 3, nv) and positions (n, P, 3) from links' (n, P, 6, nv), (n, L, 4, 4)."""
        T_points = T_links[:, self.point_link]
        offsets = (T_points[..., :3, :3] @ self.point_local[None, :, :, None])[..., 0]
        p_points = offsets + T_points[..., :3, 3]
        return Jl[:, :, :3] - skew(offsets) @ Jl[:, :, 3:], p_points

    def _root_placements(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotation and position of the root joint frame, from ``q`` directly (free root) or FK."""
        link = self.kin.character.links[0]
        T_rest = link.T_parent_joint
        if link.joint_type == "free":
            R = T_rest[:3, :3] @ quaternion_matrices(np.ascontiguousarray(Q[:, 3:7]))
            return R, T_rest[:3, 3] + Q[:, 0:3] @ T_rest[:3, :3].T
        F = Q.shape[0]
        R, p = np.empty((F, 3, 3)), np.empty((F, 3))
        for i in range(F):
            pin.forwardKinematics(self.model, self.data, Q[i])
            placement = self.data.oMi[self.root_joint]
            R[i], p[i] = placement.rotation, placement.translation
        return R, p

    def _com_in_root(self, M: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """Centre of mass in the root frame of some frames from the root block of ``M``: ``M[3:6, 0:3] = m [c]x``."""
        r = int(self.kin.idx_v[0]) if self.kin.character.links[0].joint_type == "free" else -1
        if r < 0:
            return np.zeros((frames.size, 3))
        mass = M[frames, r, r]
        block = M[frames, r + 3:r + 6, r:r + 3]
        return np.stack([block[:, 2, 1], block[:, 0, 2], block[:, 1, 0]], axis=1) / mass[:, None]


def root_wrench_world(rows_local: np.ndarray, R_root: np.ndarray, p_root: np.ndarray,
                      com: np.ndarray) -> np.ndarray:
    """Root rows (local force, local torque about the root origin) as a world wrench about the centre of mass.

    Args:
        rows_local: (F, 6) the six root rows of a generalized force.
        R_root: (F, 3, 3) root rotations.
        p_root: (F, 3) root positions, m.
        com: (F, 3) centres of mass, m.

    Returns:
        (F, 6): force (N) then torque about the centre of mass (N m), world axes.
    """
    force = (R_root @ rows_local[:, :3, None])[..., 0]
    torque_root = (R_root @ rows_local[:, 3:6, None])[..., 0]
    return np.concatenate([force, torque_root + np.cross(p_root - com, force)], axis=1)
