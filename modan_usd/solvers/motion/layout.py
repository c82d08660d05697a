"""Where each kind of joint sits in ``q`` and ``v``, as index arrays for vectorized code.

Built once per kinematic model; every array is read-only. Limits follow
:mod:`modan_usd.character.model`: a spherical joint bounds the rotation-vector
components of its quaternion (rad, rest frame), a revolute joint its angle;
torque limits are Pinocchio's ``effortLimit`` per velocity component (N m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel


def _ro(values: list | np.ndarray, dtype: type = int) -> np.ndarray:
    out = np.array(values, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class JointLayout:
    """Index maps of one model.

    Attributes:
        nq: Size of ``q``.
        nv: Size of ``v``.
        root_q: First ``q`` index of the free root, or -1 when the root is not free.
        root_v: First ``v`` index of the free root, or -1.
        sph_links: (S,) link index of each spherical joint.
        sph_q: (S,) first ``q`` index (a quaternion x, y, z, w).
        sph_v: (S,) first ``v`` index (3 local angular rates).
        sph_low_rad: (S, 3) lower rotation-vector limits, rad.
        sph_high_rad: (S, 3) upper rotation-vector limits, rad.
        rev_links: (R,) link index of each revolute joint.
        rev_q: (R,) ``q`` index of each angle.
        rev_v: (R,) ``v`` index of each rate.
        rev_low_rad: (R,) lower angle limits, rad.
        rev_high_rad: (R,) upper angle limits, rad.
        actuated_v: (nv - 6 or nv,) ``v`` indices of the actuated coordinates.
        torque_limit_nm: (nv,) torque limit per ``v`` component (inf on the root rows), N m.
    """

    nq: int
    nv: int
    root_q: int
    root_v: int
    sph_links: np.ndarray
    sph_q: np.ndarray
    sph_v: np.ndarray
    sph_low_rad: np.ndarray
    sph_high_rad: np.ndarray
    rev_links: np.ndarray
    rev_q: np.ndarray
    rev_v: np.ndarray
    rev_low_rad: np.ndarray
    rev_high_rad: np.ndarray
    actuated_v: np.ndarray
    torque_limit_nm: np.ndarray

    @property
    def has_free_root(self) -> bool:
        """True when the first six velocity rows are the unactuated free root."""
        return self.root_v >= 0

    @property
    def quat_q(self) -> np.ndarray:
        """(S + 1 or S,) first ``q`` index of every quaternion (root first)."""
        slots = ([self.root_q + 3] if self.has_free_root else []) + list(self.sph_q)
        return _ro(slots)


def joint_layout(kin: KinematicModel) -> JointLayout:
    """Build the index maps of a kinematic model.

    Args:
        kin: The kinematic model.

    Returns:
        The layout.
    """
    root_q = root_v = -1
    sph: list[tuple[int, int, int, np.ndarray, np.ndarray]] = []
    rev: list[tuple[int, int, int, float, float]] = []
    for i, link in enumerate(kin.character.links):
        iq, iv = int(kin.idx_q[i]), int(kin.idx_v[i])
        if link.joint_type == "free" and link.parent < 0:
            root_q, root_v = iq, iv
        elif link.joint_type == "spherical":
            sph.append((i, iq, iv, link.limit_low_rad, link.limit_high_rad))
        elif link.joint_type == "revolute":
            rev.append((i, iq, iv, float(link.limit_low_rad[0]), float(link.limit_high_rad[0])))
    nv = kin.nv
    limit = np.asarray(kin.model.effortLimit, dtype=float).copy()
    actuated = np.ones(nv, dtype=bool)
    if root_v >= 0:
        limit[root_v:root_v + 6] = np.inf
        actuated[root_v:root_v + 6] = False
    return JointLayout(
        nq=kin.nq, nv=nv, root_q=root_q, root_v=root_v,
        sph_links=_ro([s[0] for s in sph]), sph_q=_ro([s[1] for s in sph]), sph_v=_ro([s[2] for s in sph]),
        sph_low_rad=_ro(np.reshape([s[3] for s in sph], (-1, 3)), float),
        sph_high_rad=_ro(np.reshape([s[4] for s in sph], (-1, 3)), float),
        rev_links=_ro([r[0] for r in rev]), rev_q=_ro([r[1] for r in rev]), rev_v=_ro([r[2] for r in rev]),
        rev_low_rad=_ro([r[3] for r in rev], float), rev_high_rad=_ro([r[4] for r in rev], float),
        actuated_v=_ro(np.flatnonzero(actuated)), torque_limit_nm=_ro(limit, float),
    )
