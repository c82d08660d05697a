"""One sweep of Pinocchio over every frame: inverse dynamics, inverse inertia, contact Jacobians.

Per frame ``i`` (one reused ``pin.Data``; the only per-frame Python work is
the Pinocchio calls and copies into stacked arrays):

* ``g_i = RNEA(q_i, v_i, a_i) = M(q_i) a_i + b(q_i, v_i)``;
* ``M(q_i)`` (CRBA, world convention: it also fills the joint placements and
  Jacobians), and on demand its tree-sparse factorization ``M = U D U^T``
  (:mod:`.inertia_factor`, Pinocchio's ``cholesky.decompose``) for the
  inertia-weighted corrections and forward dynamics (``a = M^-1 (tau - b)``,
  the same accelerations as ABA): only the motions a pass accepts need it
  (``M^-1`` itself, ``computeMinverse``, stays available on demand);
* the positions and Jacobians (world axes) of the contact points, from the
  joint Jacobians and placements in one compiled pass, the root placement
  and the centre of mass.

A frame whose ``q`` equals (bit for bit) the one last swept into the same
buffer slot, or into the other slot, keeps or copies its configuration-only
quantities (``M``, ``M^-1``, contact Jacobians and placements) instead of
recomputing them: held key frames and the segments a line-search try leaves
unchanged then cost one RNEA each. A copied frame's ``M``, factors and ``M^-1``
are copied when the sweep's inertia is first read (:mod:`.sweep_slots`): a
trial the line search rejects never needs them.

The free root's rows of ``g`` are the wrench at the root joint in the root's
own frame (force in N, then torque about the root origin in N m);
:func:`root_wrench_world` re-expresses such rows in world axes about the
centre of mass.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.contacts import ContactPoint
from modan_usd.solvers.motion.inertia_factor import InertiaFactor, decompose, tree_structure
from modan_usd.solvers.motion.rotations import skew
from modan_usd.solvers.motion.sweep_kernels import (
    contact_points,
    root_com,
    root_placements,
    root_wrench,
    rotated_quaternion_matrices,
)
from modan_usd.solvers.motion.sweep_result import Sweep
from modan_usd.solvers.motion.sweep_slots import SlotBuffers, missing_frames, pull_points, store_rows
from modan_usd.solvers.se3_table import frame_table, homogeneous, joint_table

__all__ = ["DynamicsWorkspace", "Sweep", "root_wrench_world"]


class DynamicsWorkspace:
    """Reusable Pinocchio workspace for sweeps of one model and one set of contact points."""

    def __init__(self, kin: KinematicModel, points: Sequence[ContactPoint]) -> None:
        """Prepare the workspace.

        Args:
            kin: The kinematic model.
            points: Contact points whose Jacobians each sweep returns.
        """
        self.kin = kin
        self.model = model = kin.model
        self.data = kin.create_data()
        self.points = tuple(points)
        links = sorted({kin.character.index(p.link) for p in self.points})
        self.link_frames = [int(kin.frame_ids[i]) for i in links]
        slot = {link: k for k, link in enumerate(links)}
        self.point_link = np.array([slot[kin.character.index(p.link)] for p in self.points], dtype=int)
        self.point_local = np.array([p.point_m for p in self.points], dtype=float).reshape(-1, 3)
        self.root_joint = int(kin.joint_ids[0])
        self._frame_rows = frame_table(model, self.data)
        # a link frame placed on its joint's frame (identity placement, as every moving link's is) has the
        # joint's placement: its points' Jacobians follow from the joint Jacobians (sweep_kernels.contact_points)
        link_joints = [int(model.frames[f].parentJoint) for f in self.link_frames]
        self._direct = all(np.array_equal(model.frames[f].placement.homogeneous, np.eye(4)) for f in self.link_frames)
        self._joint_rows = joint_table(model, self.data)
        self._point_joint = np.array(link_joints, dtype=np.int64)[self.point_link] if self.points \
            else np.zeros(0, dtype=np.int64)
        self._J_data = self.data.J  # live (6, nv) view, filled by crba (WORLD) and computeJointJacobians
        support = np.zeros((len(link_joints), kin.nv), dtype=bool)
        for k, j in enumerate(link_joints):
            for s in model.supports[j]:
                if s > 0:
                    support[k, model.joints[s].idx_v:model.joints[s].idx_v + model.joints[s].nv] = True
        self._point_support = np.ascontiguousarray(support[self.point_link])
        self._slots: dict[tuple[int, int], SlotBuffers] = {}
        self._subtree, self._parents = tree_structure(model)
        self._root_v = int(kin.idx_v[0]) if kin.character.links[0].joint_type == "free" else -1

    def _buffers(self, slot: int, F: int) -> SlotBuffers:
        # fresh (F, nv, nv) arrays cost page faults every call; reuse one set per slot
        key = (slot, F)
        if key not in self._slots:
            self._slots[key] = SlotBuffers(F, self.kin.nq, self.kin.nv, self.model.njoints, len(self.points))
        return self._slots[key]

    def forget(self, slot: int | None = None) -> None:
        """Drop what a slot (or every slot) remembers, so that its next sweep recomputes every frame."""
        for (s, _), buffers in self._slots.items():
            if slot is None or s == slot:  # M stays (an earlier sweep's may still be read), owed or not
                buffers.Q_rad.fill(np.nan)
                buffers.drop_inverse(slice(None))

    def forget_inverse(self, slot: int, frames: np.ndarray) -> None:
        """Drop the ``M^-1`` and the factors of some frames (mask) of a slot, so that their next use recomputes them."""
        for (s, _), buffers in self._slots.items():
            if s == slot:
                buffers.drop_inverse(frames)

    def sweep(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, *, inertia: bool = True, slot: int = 0,
              g_from: tuple[np.ndarray, np.ndarray] | None = None, forces: bool = True) -> Sweep:
        """Run the per-frame Pinocchio calls.

        With ``inertia``, the configuration-only quantities (``M``, ``M^-1``, contact-point Jacobians
        and placements) of a frame whose ``q`` equals, bit for bit, the one last swept into this slot
        are kept, and those equal to the other slot's are copied from there: Pinocchio's results
        depend on ``q`` alone, so the sweep returns exactly what recomputing them would. ``M^-1`` is
        computed only when the sweep's :attr:`Sweep.Minv` is first read.

        Args:
            Q: (F, nq) configurations.
            V: (F, nv) velocities.
            A: (F, nv) accelerations.
            inertia: Also compute ``M`` (and, on demand, ``M^-1``) on every frame.
            slot: Which of the workspace's reused buffers to fill: with ``inertia``, every array of
                the sweep but ``g`` is a view of them and stays valid until the next sweep into
                the same slot (callers keep one evaluation per slot and never write into them).
            g_from: ``(same (F,), g (F, nv))``: frames whose ``q, v, a`` equal those ``g`` was computed at
                (RNEA's only inputs), which take their ``g`` from there instead of calling RNEA.
            forces: Compute ``g`` by RNEA; False (with ``inertia``) leaves the sweep's ``g`` None, for
                callers that read only the configuration's quantities (the contact polish).

        Returns:
            The stacked quantities.
        """
        model, data = self.model, self.data
        F, nv = Q.shape[0], self.kin.nv
        g = np.empty((F, nv))
        if not inertia:
            buf = SlotBuffers(F, self.kin.nq, nv, self.model.njoints, len(self.points), inertia=False)
            for i in range(F):
                g[i] = pin.rnea(model, data, Q[i], V[i], A[i])
                pin.computeJointJacobians(model, data, Q[i])
                buf.com[i] = pin.centerOfMass(model, data, pin.POSITION, False)
                self._keep_placements(buf, i)
            self._fill_points(buf, Q, np.arange(F))
            return Sweep(g, None, buf.J_points, buf.p_points, buf.R_root, buf.p_root, buf.com)
        buf = self._buffers(slot, F)
        M = buf.M
        other = self._slots.get((1 - slot, F))
        if other is not None:
            other.settle()  # what the other slot still owes is in this one's arrays, about to be overwritten
        fresh, pulled = buf.plan(Q, other)
        world = pin.Convention.WORLD
        rnea, crba = pin.rnea, pin.crba
        rows_q = list(Q)  # row views, made in one call
        if not forces:
            g = None
        elif g_from is None:
            if F:  # pin.rnea returns a new array each call: stacked in one go
                g = np.array([rnea(model, data, q, v, a) for q, v, a in zip(rows_q, list(V), list(A), strict=True)])
        else:
            same = g_from[0]
            g[same] = g_from[1][same]
            for i in np.flatnonzero(~same).tolist():
                g[i] = rnea(model, data, rows_q[i], V[i], A[i])
        # crba in world convention also computes the joint placements and Jacobians
        # (bit for bit computeJointJacobians'), which the contact points' read
        if self._direct:
            J_joints, P_joints, J_data, rows = buf.J_joints, buf.P_joints, self._J_data, self._joint_rows
            for i in fresh.tolist():
                M[i] = crba(model, data, rows_q[i], world)
                J_joints[i] = J_data
                P_joints[i] = rows
        else:
            for i in fresh.tolist():
                M[i] = crba(model, data, rows_q[i], world)
                self._keep_placements(buf, i)
        if fresh.size:
            self._fill_points(buf, Q, fresh)
            r = self._root_v
            if r >= 0:
                root_com(M, buf.R_root, buf.p_root, r, fresh, buf.com)
            else:  # no free root: the centre of mass is not read off M; the root origin stands for it
                buf.com[fresh] = buf.p_root[fresh]
        if pulled.size:  # what a trial reads at once; M, its factors and inverse when first read (buf.settle)
            pull_points(pulled, other.J_points, other.p_points, other.R_root, other.p_root, other.com,
                        buf.J_points, buf.p_points, buf.R_root, buf.p_root, buf.com)
        store_rows(Q, buf.Q_rad, fresh, pulled)
        return Sweep(g, M, buf.J_points, buf.p_points, buf.R_root, buf.p_root, buf.com,
                     inverse=lambda: self._inverse(buf, Q), factorize=lambda: self._factor(buf, Q),
                     settle=buf.settle)

    def _keep_placements(self, buf: SlotBuffers, i: int) -> None:
        """Store frame ``i``'s joint Jacobians and placements (or, off the joints, its link Jacobians)."""
        if self._direct:
            buf.J_joints[i] = self._J_data
            buf.P_joints[i] = self._joint_rows
            return
        if not hasattr(buf, "J_links"):
            F, L = buf.Q_rad.shape[0], len(self.link_frames)
            buf.J_links, buf.P_links = np.empty((F, L, 6, self.kin.nv)), np.empty((F, L, 12))
        for k, fid in enumerate(self.link_frames):
            buf.J_links[i, k] = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        buf.P_links[i] = self._frame_rows[self.link_frames]  # getFrameJacobian also wrote data.oMf

    def _fill_points(self, buf: SlotBuffers, Q: np.ndarray, frames: np.ndarray) -> None:
        """Contact points, root placements of some frames into the buffers."""
        link = self.kin.character.links[0]
        if link.joint_type == "free":
            T_rest = link.T_parent_joint
            root_placements(np.ascontiguousarray(T_rest[:3, :3]), np.ascontiguousarray(T_rest[:3, 3]), Q, frames,
                            buf.R_root, buf.p_root)
        else:
            buf.R_root[frames], buf.p_root[frames] = self._root_placements(Q[frames])
        if self._direct:
            contact_points(buf.J_joints, buf.P_joints, self._point_joint, self.point_local, self._point_support,
                           frames, buf.J_points, buf.p_points)
            return
        T = homogeneous(buf.P_links[frames][:, self.point_link])
        Jl = buf.J_links[frames][:, self.point_link]
        offsets = (T[..., :3, :3] @ self.point_local[None, :, :, None])[..., 0]
        buf.p_points[frames] = offsets + T[..., :3, 3]
        buf.J_points[frames] = Jl[:, :, :3] - skew(offsets) @ Jl[:, :, 3:]

    def _inverse(self, buf: SlotBuffers, Q: np.ndarray) -> np.ndarray:
        """``buf.Minv``, computing the frames not yet inverted (``buf`` must still hold ``Q``)."""
        n = missing_frames(Q, buf.Q_rad, buf.inverted, buf.todo)
        if n < 0:
            raise RuntimeError("this sweep's slot was swept again since: its M^-1 is gone")
        buf.settle()
        model, data = self.model, self.data
        for i in buf.todo[:n].tolist():
            buf.Minv[i] = pin.computeMinverse(model, data, Q[i])
        buf.inverted[:] = True
        return buf.Minv

    def _factor(self, buf: SlotBuffers, Q: np.ndarray) -> InertiaFactor:
        """The factors of ``buf.M``, factoring the frames not yet factored (``buf`` must still hold ``Q``)."""
        n = missing_frames(Q, buf.Q_rad, buf.factored, buf.todo)
        if n < 0:
            raise RuntimeError("this sweep's slot was swept again since: its factors are gone")
        buf.settle()
        if n:
            decompose(buf.M, self._subtree, self._parents, buf.todo[:n], buf.U, buf.D)
            buf.factored[:] = True
        return InertiaFactor(buf.U, buf.D, self._subtree, self._parents)

    def _root_placements(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotation and position of the root joint frame, from ``q`` directly (free root) or FK."""
        link = self.kin.character.links[0]
        T_rest = link.T_parent_joint
        if link.joint_type == "free":
            R = rotated_quaternion_matrices(np.ascontiguousarray(T_rest[:3, :3]), np.ascontiguousarray(Q[:, 3:7]))
            return R, T_rest[:3, 3] + Q[:, 0:3] @ T_rest[:3, :3].T
        F = Q.shape[0]
        R, p = np.empty((F, 3, 3)), np.empty((F, 3))
        for i in range(F):
            pin.forwardKinematics(self.model, self.data, Q[i])
            placement = self.data.oMi[self.root_joint]
            R[i], p[i] = placement.rotation, placement.translation
        return R, p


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
    out = np.empty((rows_local.shape[0], 6))
    root_wrench(rows_local, R_root, p_root, com, out)  # the NumPy products' arithmetic in one pass
    return out

