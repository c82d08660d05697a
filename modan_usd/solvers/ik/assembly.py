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

from modan_usd.solvers.ik import kernels
from modan_usd.solvers.ik.tasks import FrameTask, Task
from modan_usd.solvers.se3_table import joint_table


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
        frames: The level's frame tasks, in the order of ``state``'s rows.
        state: (n_frames, 5) their residuals after the last update (position m, orientation rad) and world point
            (m); each frame task's own state is a view of its row.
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
        # the frame tasks' batched buffers (bound into the tasks) and the kernels' index arrays
        nt = len(frames)
        self.frames = frames
        self.state = np.zeros((nt, 5))
        self._target_p = np.zeros((nt, 3))
        self._target_R = np.zeros((nt, 3, 3))
        for k, t in enumerate(frames):
            t.bind(self.state[k], self._target_p[k], self._target_R[k])
        self._joint = np.array([t.joint_id for t in frames], dtype=np.intp)
        self._p_joint = np.array([t._p_joint for t in frames]).reshape(nt, 3)
        self._R_jf = np.array([t._R_joint_frame for t in frames]).reshape(nt, 3, 3)
        self._pos_row = np.array([3 * pos.index(t) if t.position else -1 for t in frames], dtype=np.intp)
        self._rot_row = np.array([n_pos + 3 * rot.index(t) if t.orientation else -1 for t in frames], dtype=np.intp)
        self._s_pos = np.array([t.scale_position for t in frames])
        self._s_rot = np.array([t.scale_orientation for t in frames])
        self._pos_task = np.array([frames.index(t) for t in pos], dtype=np.intp)
        self._src = np.array([0, 1, 2] * len(pos) + [3, 4, 5] * len(rot), dtype=np.intp)
        scale = [support_mask(model, t.joint_id) * winv_sqrt * t.scale_position for t in pos for _ in range(3)]
        scale += [support_mask(model, t.joint_id) * winv_sqrt * t.scale_orientation for t in rot for _ in range(3)]
        self._scale = np.array(scale).reshape(nf, model.nv)
        self._A_f = np.zeros((nf, model.nv))
        self._max_errors = (0.0, 0.0)
        self._workspace: tuple = (None, None, None)  # (data, placement table, data.J), kept per workspace

    def _tables(self, model: pin.Model, data: pin.Data) -> tuple:
        ws = self._workspace
        if ws[0] is not data:  # data.J and the placement table are views of the workspace
            ws = self._workspace = (data, joint_table(model, data), data.J)
        return ws

    def _frame_rows(self, model: pin.Model, data: pin.Data) -> float:
        """The frame tasks' rows; returns their squared norm."""
        max_p, max_r, sq = kernels.frame_rows(
            self._tables(model, data)[1], self._joint, self._p_joint, self._R_jf, self._target_p, self._target_R,
            self._pos_row, self._rot_row, self._s_pos, self._s_rot, self._e, self.state)
        self._max_errors = (max_p, max_r)
        return sq

    def max_errors(self) -> tuple[float, float]:
        """Largest position (m) and orientation (rad) residual of the level's frame tasks after :meth:`update`."""
        return self._max_errors

    def update(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> float:
        """Write every task's error rows (after forward kinematics); return half their squared norm."""
        sq = self._frame_rows(model, data) if self.frames else 0.0
        if not self._others:
            self.rows = self._nf
            return 0.5 * sq
        row = self._nf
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
        if task not in self.frames:
            return None
        sq = self._frame_rows(model, data)
        if not self._others:
            return 0.5 * sq
        e = self._e[:self.rows]
        return 0.5 * float(e.dot(e)) if self.rows else 0.0

    def error(self) -> np.ndarray:
        """The scaled error rows written by the last :meth:`update` (a view)."""
        return self._e[:self.rows]

    def matrices(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, e)`` after :meth:`update` at the same ``q``; ``None`` when the level wrote no rows."""
        if self.rows == 0:
            return None
        nf = self._nf
        if nf:
            A_f = self._A_f if self._others else np.empty((nf, model.nv))
            kernels.frame_jacobian(self._tables(model, data)[2], self._src, self.state, self._pos_task, self._scale,
                                   A_f)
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
