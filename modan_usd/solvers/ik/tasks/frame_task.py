"""Frame task: a point of a link held at (pin) or moved to (drag) a world position and/or orientation."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def skew(v: np.ndarray) -> np.ndarray:
    """3x3 cross-product matrix ``[v]x`` with ``[v]x w = v x w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FrameTask:
    """Rows ``[p_target - p(q); L * log3(R_target R(q)^T)]`` with Jacobian ``[J_p; L * J_omega]``.

    ``p`` is the world position of a point on the link (m), ``R`` the link's
    world orientation; the Jacobian is Pinocchio's frame Jacobian in
    ``LOCAL_WORLD_ALIGNED`` (linear velocity of the point and angular
    velocity, both in world axes) shifted from the joint origin to the
    point. ``L`` (``rotation_length_m``) converts rad into m.

    Attributes:
        label: e.g. ``"pin LeftFoot"``.
        link_index: Index of the link in the character.
        level: Priority level.
        importance: Effective importance.
        position, orientation: Which components are held.
        p_world_target_m: (3,) position target of the point, m (mutable for drags).
        R_world_target: (3, 3) orientation target.
        err_pos_m, err_rot_rad: Residuals after the last ``update``.
        p_world_m: World position of the point after the last ``update``, m.
        scale_position, scale_orientation: Row scales ``sqrt(importance)`` and ``sqrt(importance) L``.
    """

    hard = True

    def __init__(self, model: pin.Model, frame_id: int, *, label: str, link_index: int, point_m: np.ndarray,
                 position: bool, orientation: bool, p_world_target_m: np.ndarray, R_world_target: np.ndarray,
                 importance: float, level: int, rotation_length_m: float) -> None:
        frame = model.frames[frame_id]
        self.label = label
        self.link_index = link_index
        self.joint_id = int(frame.parentJoint)
        self.level = int(level)
        self.importance = float(importance)
        self.position = bool(position)
        self.orientation = bool(orientation)
        self.point_m = np.array(point_m, dtype=float)
        jMf = frame.placement
        self._R_joint_frame = np.array(jMf.rotation)
        self._frame_is_joint = bool(jMf.isIdentity(0.0))
        self._p_joint = np.array(jMf.act(self.point_m))
        self._at_origin = not self._p_joint.any()
        # residuals and world point (err_pos_m, err_rot_rad, p_world (3)) and the targets: own arrays until a
        # level binds them to rows of its batched buffers (see bind)
        self._state = np.zeros(5)
        self._target_p = np.array(p_world_target_m, dtype=float)
        self._target_R = np.array(R_world_target, dtype=float)
        self.max_rows = 3 * (self.position + self.orientation)
        self.scale_position = self._s_pos = math.sqrt(self.importance)
        self.scale_orientation = self._s_rot = math.sqrt(self.importance) * float(rotation_length_m)
        # (workspace, views of its oMi[joint] translation and rotation), see update_split
        self._views: tuple = (None, None, None, None)

    # -- state: views of the level's batched buffers once bound --------------------------------------------------
    @property
    def err_pos_m(self) -> float:
        """Position residual after the last update, m."""
        return float(self._state[0])

    @property
    def err_rot_rad(self) -> float:
        """Orientation residual after the last update, rad."""
        return float(self._state[1])

    @property
    def p_world_m(self) -> np.ndarray:
        """(3,) world position of the point after the last update, m (a view)."""
        return self._state[2:5]

    @property
    def p_world_target_m(self) -> np.ndarray:
        """(3,) position target of the point, m (a view; move it with :meth:`set_target`)."""
        return self._target_p

    @property
    def R_world_target(self) -> np.ndarray:
        """(3, 3) orientation target (a view; move it with :meth:`set_target`)."""
        return self._target_R

    def bind(self, state: np.ndarray, target_p: np.ndarray, target_R: np.ndarray) -> None:
        """Keep the residuals and targets in rows of a level's buffers (5,), (3,), (3, 3), copying them in."""
        state[:] = self._state
        target_p[:] = self._target_p
        target_R[:] = self._target_R
        self._state, self._target_p, self._target_R = state, target_p, target_R

    def set_target(self, p_world_target_m: np.ndarray | None = None, R_world_target: np.ndarray | None = None) -> None:
        """Move the target (a drag step)."""
        if p_world_target_m is not None:
            self._target_p[:] = p_world_target_m
        if R_world_target is not None:
            self._target_R[:] = R_world_target

    def placement(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        """World position of the point (m) and world orientation of the link frame, after FK."""
        M = data.oMi[self.joint_id]
        R = M.rotation
        p = M.translation if self._at_origin else M.translation + R @ self._p_joint
        return p, (R if self._frame_is_joint else R @ self._R_joint_frame)

    def compute_jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """(6, nv) Jacobian of the point's linear velocity and the link's angular velocity, world axes.

        Needs ``pin.computeJointJacobians`` at the current configuration.
        """
        J = pin.getJointJacobian(model, data, self.joint_id, _LWA)
        if not self._at_origin:
            M = data.oMi[self.joint_id]
            J[:3] -= skew(M.rotation @ self._p_joint) @ J[3:]
        return J

    def update(self, model: pin.Model, data: pin.Data, q: np.ndarray, e_out: np.ndarray) -> int:
        """Write the scaled error rows (after kinematics at ``q``); return the number of rows."""
        self.update_split(data, e_out[:3], e_out[3 * self.position:3 * self.position + 3])
        return self.max_rows

    def update_split(self, data: pin.Data, e_pos: np.ndarray, e_rot: np.ndarray) -> None:
        """:meth:`update` writing the position rows to ``e_pos`` (3) and the orientation rows to ``e_rot`` (3)."""
        # hot path (every evaluation of every frame task): few NumPy calls, norms on Python floats.
        # ``translation`` / ``rotation`` of an element of ``data.oMi`` are views of the workspace, kept per workspace
        views = self._views
        if views[0] is not data:
            M = data.oMi[self.joint_id]
            R = M.rotation
            views = self._views = (data, M.translation, R, R.T)
        _, t_world, R_joint, R_joint_T = views
        state = self._state
        if self.position:
            if self._at_origin:
                p = t_world
            else:
                p = t_world + R_joint.dot(self._p_joint)
            state[2:5] = p
            if self._s_pos == 1.0:
                np.subtract(self._target_p, p, out=e_pos)
                x, y, z = e_pos.tolist()
            else:
                d = self._target_p - p
                np.multiply(d, self._s_pos, out=e_pos)
                x, y, z = d.tolist()
            state[0] = math.sqrt(x * x + y * y + z * z)
        if self.orientation:
            R_T = R_joint_T if self._frame_is_joint else R_joint.dot(self._R_joint_frame).T
            w = pin.log3(self._target_R.dot(R_T))
            if self._s_rot == 1.0:
                e_rot[:] = w
            else:
                np.multiply(w, self._s_rot, out=e_rot)
            x, y, z = w.tolist()
            state[1] = math.sqrt(x * x + y * y + z * z)

    def jacobian(self, model: pin.Model, data: pin.Data, q: np.ndarray, J_out: np.ndarray) -> None:
        """Write the scaled Jacobian rows (after :meth:`update` and ``pin.computeJointJacobians``)."""
        J = pin.getJointJacobian(model, data, self.joint_id, _LWA)
        row = 0
        if self.position:
            if self._at_origin:
                np.multiply(J[:3], self._s_pos, out=J_out[:3])
            else:
                arm = data.oMi[self.joint_id].rotation.dot(self._p_joint)
                np.multiply(J[:3] - skew(arm) @ J[3:], self._s_pos, out=J_out[:3])
            row = 3
        if self.orientation:
            np.multiply(J[3:], self._s_rot, out=J_out[row:row + 3])
