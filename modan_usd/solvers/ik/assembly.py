r"""Stack the rows of one priority level: errors and weighted Jacobian ``A = J W^(-1/2)``.

Frame tasks (pins and drags) are batched: after
``pin.computeJointJacobians`` Pinocchio's ``data.J`` holds every joint's
motion in world axes (spatial velocity at the world origin); the
``LOCAL_WORLD_ALIGNED`` Jacobian of a point ``p`` is its rows masked to the
joint's support, with the linear rows shifted to the point:

.. math::

    J_p = M \odot (J_v - [p]_\times J_\omega), \qquad J_R = M \odot J_\omega ,

computed for all frame tasks of a level in a handful of array operations
(the task's own ``jacobian`` gives the same rows one by one and is what the
tests check against finite differences). Rows are laid out as every position
block, then every orientation block, then the other tasks' rows.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modan_usd.solvers.ik.tasks import FrameTask, Task

# p -> vec([p]x): (3, 9) so that (P @ _SKEW).reshape(3 T, 3) stacks the cross-product matrices of T points.
_SKEW = np.zeros((3, 9))
_SKEW[2, 1], _SKEW[1, 2], _SKEW[2, 3], _SKEW[0, 5], _SKEW[1, 6], _SKEW[0, 7] = -1, 1, 1, -1, -1, 1


def support_mask(model: pin.Model, joint_id: int) -> np.ndarray:
    """(nv,) 1 on the velocity coordinates of the joints between the root and ``joint_id``, else 0."""
    mask = np.zeros(model.nv)
    for j in model.supports[joint_id]:
        if j > 0:
            joint = model.joints[j]
            mask[joint.idx_v:joint.idx_v + joint.nv] = 1.0
    return mask


class LevelRows:
    """Buffers and the batched assembly of one level's rows.

    Attributes:
        tasks: The level's tasks.
        rows: Rows written by the last :meth:`update`.
    """

    def __init__(self, model: pin.Model, tasks: tuple[Task, ...], winv_sqrt: np.ndarray) -> None:
        frames = [t for t in tasks if isinstance(t, FrameTask)]
        self._others = [t for t in tasks if not isinstance(t, FrameTask)]
        self.tasks = tuple(frames + self._others)
        self._winv = winv_sqrt
        pos = [t for t in frames if t.position]
        rot = [t for t in frames if t.orientation]
        n_pos, n_rot = 3 * len(pos), 3 * len(rot)
        self._nf = nf = n_pos + n_rot
        n_rows = nf + sum(t.max_rows for t in self._others)
        self._e = np.zeros(max(n_rows, 1))
        self._J = np.zeros((max(n_rows, 1), model.nv))
        self._counts = [0] * len(self._others)
        self.rows = 0
        # per frame task: views of the error buffer for its position and orientation rows
        scratch = np.zeros(3)
        self._views: list[tuple[FrameTask, np.ndarray, np.ndarray]] = []
        for t in frames:
            e_pos = self._e[3 * pos.index(t):3 * pos.index(t) + 3] if t.position else scratch
            e_rot = self._e[n_pos + 3 * rot.index(t):n_pos + 3 * rot.index(t) + 3] if t.orientation else scratch
            self._views.append((t, e_pos, e_rot))
        self._pos_tasks = pos
        self._n_pos = n_pos
        self._src = np.array([0, 1, 2] * len(pos) + [3, 4, 5] * len(rot), dtype=int)
        scale = [support_mask(model, t.joint_id) * winv_sqrt * t.scale_position for t in pos for _ in range(3)]
        scale += [support_mask(model, t.joint_id) * winv_sqrt * t.scale_orientation for t in rot for _ in range(3)]
        self._scale = np.array(scale).reshape(nf, model.nv)
        self._joint_jacobians: tuple = (None, None, None)

    def update(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> float:
        """Write every task's error rows (after ``pin.computeJointJacobians``); return half their squared norm."""
        for task, e_pos, e_rot in self._views:
            task.update_split(data, e_pos, e_rot)
        row = self._nf
        if self._others:
            e = self._e
            for j, task in enumerate(self._others):
                self._counts[j] = n = task.update(model, data, q, e[row:])
                row += n
        self.rows = row
        if not row:
            return 0.0
        e = self._e[:row]
        return 0.5 * float(e.dot(e))

    def refresh(self, task: Task, model: pin.Model, data: pin.Data, q: np.ndarray) -> float | None:
        """Recompute one frame task's rows after its target moved (kinematics unchanged); the new level cost.

        Returns ``None`` when the task is not a frame task of this level (then use :meth:`update`).
        """
        for t, e_pos, e_rot in self._views:
            if t is task:
                t.update_split(data, e_pos, e_rot)
                e = self._e[:self.rows]
                return 0.5 * float(e.dot(e)) if self.rows else 0.0
        return None

    def error(self) -> np.ndarray:
        """The scaled error rows written by the last :meth:`update` (a view)."""
        return self._e[:self.rows]

    def matrices(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, e)`` after :meth:`update` at the same ``q``; ``None`` when the level wrote no rows."""
        if self.rows == 0:
            return None
        nf = self._nf
        if nf:
            J_joints = self._joint_jacobians
            if J_joints[0] is not data:  # data.J is a view of the workspace: kept per workspace
                J_joints = self._joint_jacobians = (data, data.J, data.J[3:])
            A_f = J_joints[1].take(self._src, axis=0)
            if self._n_pos:
                P = np.array([t.p_world_m for t in self._pos_tasks])
                A_f[:self._n_pos] -= P.dot(_SKEW).reshape(-1, 3).dot(J_joints[2])
            A_f *= self._scale
            if not self._others:
                return A_f, self._e[:nf]
            self._J[:nf] = A_f
        J = self._J
        row = nf
        for task, n in zip(self._others, self._counts, strict=True):
            if n:
                out = np.empty((n, model.nv))
                task.jacobian(model, data, q, out)
                np.multiply(out, self._winv, out=J[row:row + n])
                row += n
        return J[:row].copy(), self._e[:row]
