"""Posture task: joints follow a reference pose (the paper's target angles), each with its own weight."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


class PostureTask:
    """Rows ``sqrt(importance * w_j) * (q_ref (-) q)_j`` over the selected velocity coordinates.

    ``q_ref (-) q`` is ``pin.difference(model, q, q_ref)`` (a rotation vector
    for a spherical joint, rad); the Jacobian is the selection of those
    coordinates (the first-order Jacobian of the difference).

    Attributes:
        label: ``"posture"``.
        level: Priority level.
        importance: Importance of the whole posture.
        q_reference: (nq,) reference configuration.
        err_pos_m: Always 0.
        err_rot_rad: Weighted RMS deviation after the last ``update``, rad.
    """

    hard = False

    def __init__(self, nv: int, *, q_reference: np.ndarray, dof_weights: np.ndarray, importance: float,
                 level: int) -> None:
        self.label = "posture"
        self.link_index = -1
        self.level = int(level)
        self.importance = float(importance)
        self.q_reference = np.array(q_reference, dtype=float)
        self._rows = np.flatnonzero(dof_weights > 0.0)
        self._scale = np.sqrt(self.importance * dof_weights[self._rows])
        self._J = np.zeros((len(self._rows), nv))
        self._J[np.arange(len(self._rows)), self._rows] = self._scale
        self._weight_sum = float(np.sum(dof_weights[self._rows])) or 1.0
        self._w = dof_weights[self._rows]
        self.max_rows = len(self._rows)
        self.err_pos_m = 0.0
        self.err_rot_rad = 0.0

    def update(self, model: pin.Model, data: pin.Data, q: np.ndarray, e_out: np.ndarray) -> int:
        """Write the scaled error rows; return the number of rows."""
        d = pin.difference(model, q, self.q_reference)[self._rows]
        np.multiply(d, self._scale, out=e_out[: self.max_rows])
        self.err_rot_rad = math.sqrt(float(self._w @ (d * d)) / self._weight_sum)
        return self.max_rows

    def jacobian(self, model: pin.Model, data: pin.Data, q: np.ndarray, J_out: np.ndarray) -> None:
        """Write the scaled Jacobian rows (a constant selection)."""
        J_out[: self.max_rows] = self._J
