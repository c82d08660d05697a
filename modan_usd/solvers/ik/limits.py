"""Joint ranges as a box on limit coordinates, held exactly.

Limit coordinates ``c`` (see :mod:`modan_usd.character.model`): for a
spherical joint the three components of the rotation vector of its
quaternion (``pin.log3``, principal value, rad, in the joint's rest frame);
for a revolute joint its angle. The free root has none. All of them are the
matching entries of ``pin.difference(model, q_rest, q)``, one C++ call for the
whole body; and ``pin.integrate(model, q_rest, v)`` maps them back (exp).

Linearisation: a joint step ``dq`` (Pinocchio tangent; for a spherical joint
the local angular velocity, ``R' = R exp(omega)``) changes them by
``dc = L(q) dq`` where ``L`` is 1 for a revolute joint and
``Jlog3(R) = Jr^-1(c)`` (the inverse right Jacobian of SO(3)) for a
spherical one.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.ik.kernels import count_outside


def rotvec_jacobian(rotvec: np.ndarray) -> np.ndarray:
    """``d log(exp(r) exp(omega)) / d omega`` at ``omega = 0`` (3x3; ``pin.Jlog3``).

    Args:
        rotvec: (3,) rotation vector ``r`` of the joint, rad.
    """
    return pin.Jlog3(pin.exp3(np.asarray(rotvec, dtype=float)))


class JointLimits:
    """The box ``low <= c(q) <= high`` over every limited joint of a model.

    Attributes:
        low: (n_c,) lower bounds, rad, in the order of ``names``.
        high: (n_c,) upper bounds, rad.
        names: (n_c,) ``"Link.rotX"`` / ``"Link.angle"`` names.
        v_index: (n_c,) velocity coordinate of each limit coordinate.
    """

    def __init__(self, kin: KinematicModel) -> None:
        self.model = kin.model
        self.q_rest = kin.neutral()
        low: list[float] = []
        high: list[float] = []
        names: list[str] = []
        v_index: list[int] = []
        q_index: list[int] = []
        self._kind: list[tuple[int, int]] = []  # (first v index of the joint, 3 or 1)
        for i, link in enumerate(kin.character.links):
            if link.joint_type not in ("spherical", "revolute"):
                continue
            iv, iq = int(kin.idx_v[i]), int(kin.idx_q[i])
            n = 3 if link.joint_type == "spherical" else 1
            low += list(link.limit_low_rad)
            high += list(link.limit_high_rad)
            names += [f"{link.name}.{axis}" for axis in link.limit_names]
            v_index += list(range(iv, iv + n))
            q_index += list(range(iq, iq + (4 if n == 3 else 1)))
            self._kind += [(iv, n)] * n
        self.low = np.array(low)
        self.high = np.array(high)
        self.names = tuple(names)
        self.v_index = np.array(v_index, dtype=int)
        # plain-Python copies for per-coordinate lookups in the solver's inner loop
        self.low_list, self.high_list, self.v_list = list(low), list(high), list(v_index)
        self.first_list = [first for first, _ in self._kind]
        self.size_list = [size for _, size in self._kind]
        self._q_index = np.array(q_index, dtype=int)
        first_v = v_index[0] if v_index else 0
        contiguous = v_index == list(range(first_v, first_v + len(v_index)))
        self._v_slice = slice(first_v, first_v + len(v_index)) if v_index and contiguous else None
        for a in (self.low, self.high, self.v_index):
            a.setflags(write=False)

    @property
    def size(self) -> int:
        """Number of limit coordinates."""
        return int(self.low.shape[0])

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Limit coordinates ``c(q)``, rad: (n_c,)."""
        if self._v_slice is not None:  # the usual layout: one contiguous block (a view, no gather)
            return pin.difference(self.model, self.q_rest, q)[self._v_slice]
        return pin.difference(self.model, self.q_rest, q)[self.v_index]

    def violations(self, c: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
        """Indices of the coordinates outside ``[low - tol, high + tol]``."""
        return np.flatnonzero((c < self.low - tolerance) | (c > self.high + tolerance))

    def project(self, q: np.ndarray, c: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """Move a configuration into the box exactly: log, clip, exp (a rotation stays a rotation).

        Args:
            q: (nq,) configuration; not modified.
            c: Its limit coordinates, if already known.

        Returns:
            ``(q_inside, c_inside, changed)``.
        """
        c = self.coordinates(q) if c is None else c
        if not count_outside(c, self.low, self.high):
            return q, c, False
        clipped = np.minimum(np.maximum(c, self.low), self.high)
        v = pin.difference(self.model, self.q_rest, q)
        v[self.v_index] = clipped
        q_inside = np.array(q, dtype=float)
        q_inside[self._q_index] = pin.integrate(self.model, self.q_rest, v)[self._q_index]
        return q_inside, clipped, True

    def rows(self, c: np.ndarray, indices: np.ndarray, nv: int) -> np.ndarray:
        """Rows ``L_i`` of the linearisation ``dc = L dq`` for some coordinates.

        Args:
            c: (n_c,) current limit coordinates (from :meth:`coordinates`).
            indices: Coordinate indices.
            nv: Size of a velocity vector.

        Returns:
            (len(indices), nv) rows.
        """
        out = np.zeros((len(indices), nv))
        cache: dict[int, np.ndarray] = {}
        for row, index in enumerate(indices):
            first, n = self._kind[int(index)]
            if n == 1:
                out[row, first] = 1.0
                continue
            start = int(index) - (int(self.v_index[int(index)]) - first)
            if first not in cache:
                cache[first] = rotvec_jacobian(c[start:start + 3])
            out[row, first:first + 3] = cache[first][int(self.v_index[int(index)]) - first]
        return out
