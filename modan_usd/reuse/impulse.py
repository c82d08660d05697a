"""Impacts: an external impulse on a link of a moving character, the constrained velocity jump.

An impulse ``J`` (N s, world axes) at a point ``p`` of link ``L`` at one frame
changes the generalized velocity by the impact equations (``docs/impulse.md``)::

    [ M   Jc^T ] [ dv     ]   [ Jp^T J ]
    [ Jc  0    ] [ lambda ] = [ 0      ]

``M`` the joint-space inertia (``pin.crba``), ``Jp`` the 3 x nv Jacobian of the
hit point (``LOCAL_WORLD_ALIGNED``), ``Jc`` the stacked point Jacobians of the
planted contact points (so planted feet do not slide: ``Jc dv = 0``) and
``lambda`` their impulses. Rows of ``Jc`` may be redundant (five points on one
rigid foot): the Schur complement is solved by a pseudo-inverse. The hit
point's velocity jump is ``Jp dv = Lambda^-1 J`` with the (constrained)
inverse operational inertia ``Lambda^-1 = Jp (M^-1 - M^-1 Jc^T S^+ Jc M^-1) Jp^T``;
along the impulse direction ``n`` it is ``|J| / m_eff``,
``m_eff = 1 / (n^T Lambda^-1 n)``.

The response over the following frames is :mod:`modan_usd.reuse.impulse_response`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_factor, cho_solve

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.contacts import ContactPoint

# relative cut-off of the pseudo-inverse of the contact Schur complement (redundant point rows)
PINV_RCOND = 1e-10
#: Largest velocity jump of the hit point the rigid-body impact model is used for, m/s: a boxer's punch
#: lands at about 10 m/s and moves a head by a few; far above it the body would break, not swing.
MAX_POINT_SPEED_MPS = 50.0


@dataclass(frozen=True)
class ImpulseJump:
    """The velocity jump of one impulse.

    Attributes:
        dv: (nv,) generalized velocity jump (Pinocchio's tangent convention).
        point_velocity_jump_mps: (3,) the hit point's velocity jump, world axes, m/s.
        effective_mass_kg: ``m_eff = 1 / (n^T Lambda^-1 n)`` along the impulse direction
            (``inf`` for a zero impulse direction that no motion can follow).
        contact_impulses_Ns: (3 P,) impulses of the planted points (the minimum-norm solution).
        point_world_m: (3,) the hit point in the world, m.
    """

    dv: np.ndarray
    point_velocity_jump_mps: np.ndarray
    effective_mass_kg: float
    contact_impulses_Ns: np.ndarray
    point_world_m: np.ndarray


def point_jacobian(kin: KinematicModel, data: pin.Data, link: int, point_local: np.ndarray) -> tuple[np.ndarray,
                                                                                                       np.ndarray]:
    """World position and 3 x nv Jacobian (LOCAL_WORLD_ALIGNED) of a point fixed in a link frame.

    Assumes ``pin.computeJointJacobians`` and ``pin.updateFramePlacements`` have run on ``data``.

    Args:
        kin: The kinematic model.
        data: Workspace holding the kinematics of the configuration.
        link: Link index.
        point_local: (3,) point in the link's joint frame, m.

    Returns:
        ``(p_world (3,), J (3, nv))``.
    """
    fid = int(kin.frame_ids[link])
    T = data.oMf[fid]
    r = T.rotation @ np.asarray(point_local, dtype=float)
    J6 = pin.getFrameJacobian(kin.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    # v_point = v_origin + w x r = J_lin v - [r]x J_ang v
    rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return T.translation + r, J6[:3] - rx @ J6[3:]


def points_jacobian(kin: KinematicModel, data: pin.Data, points: Sequence[ContactPoint]) -> tuple[np.ndarray,
                                                                                                   np.ndarray]:
    """Stacked positions (P, 3) and Jacobians (3 P, nv) of contact points (kinematics already computed)."""
    if not points:
        return np.zeros((0, 3)), np.zeros((0, kin.nv))
    pos, rows = [], []
    for point in points:
        p, J = point_jacobian(kin, data, kin.character.index(point.link), point.point_m)
        pos.append(p)
        rows.append(J)
    return np.array(pos), np.vstack(rows)


def constrained_solve(A_factor: tuple, Jc: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray,
                                                                                              np.ndarray]:
    """Solve ``[A Jc^T; Jc 0] [x; lam] = [b; c]`` for SPD ``A`` (Cholesky factor given), redundant rows allowed.

    Args:
        A_factor: ``scipy.linalg.cho_factor`` of A.
        Jc: (m, n) constraint rows (may be rank deficient).
        b: (n,) right-hand side.
        c: (m,) constraint values.

    Returns:
        ``(x, lam)``; ``lam`` is the minimum-norm multiplier.
    """
    x_free = cho_solve(A_factor, b)
    if Jc.shape[0] == 0:
        return x_free, np.zeros(0)
    X = cho_solve(A_factor, Jc.T)
    S = Jc @ X
    lam = np.linalg.pinv(S, rcond=PINV_RCOND, hermitian=True) @ (Jc @ x_free - c)
    return x_free - X @ lam, lam


def impulse_jump(kin: KinematicModel, q: np.ndarray, link: str, impulse_Ns: np.ndarray,
                 point_local_m: np.ndarray | None = None, planted: Sequence[ContactPoint] = (),
                 data: pin.Data | None = None) -> ImpulseJump:
    """The generalized velocity jump of an impulse on a link, with planted points held still.

    Args:
        kin: The kinematic model.
        q: (nq,) configuration at the impact.
        link: Name of the hit link.
        impulse_Ns: (3,) impulse in world axes, N s.
        point_local_m: (3,) hit point in the link's joint frame, m; default the link's centre of mass.
        planted: Contact points that stay still through the impact.
        data: Optional workspace.

    Returns:
        The jump.

    Raises:
        InputError: For an unknown link, a non-finite impulse or point, or an impulse that would make
            the hit point jump by more than ``MAX_POINT_SPEED_MPS``.
    """
    index = kin.character.index(link)
    J = np.asarray(impulse_Ns, dtype=float).reshape(3)
    point = kin.character.links[index].com_m if point_local_m is None else point_local_m
    point = np.asarray(point, dtype=float).reshape(3)
    if not (np.isfinite(J).all() and np.isfinite(point).all()):
        raise InputError("the impulse and its point must be finite numbers")
    data = kin.create_data() if data is None else data
    q = np.asarray(q, dtype=float)
    M = _mass_matrix(kin, data, q)
    p_world, Jp = point_jacobian(kin, data, index, point)
    _, Jc = points_jacobian(kin, data, planted)
    factor = cho_factor(M)
    dv, lam = constrained_solve(factor, Jc, Jp.T @ J, np.zeros(Jc.shape[0]))
    norm = float(np.linalg.norm(J))
    n = J / norm if norm > 0.0 else np.array([1.0, 0.0, 0.0])
    # Lambda^-1 n by the same solve with a unit impulse along n
    dv_n, _ = constrained_solve(factor, Jc, Jp.T @ n, np.zeros(Jc.shape[0]))
    inv_m = float(n @ (Jp @ dv_n))
    m_eff = 1.0 / inv_m if inv_m > 1e-15 else float("inf")
    speed = float(np.linalg.norm(Jp @ dv))
    if speed > MAX_POINT_SPEED_MPS:
        raise InputError(f"an impulse of {norm:g} N s on '{link}' makes the hit point jump by {speed:.4g} m/s; "
                         f"the response is made for at most {MAX_POINT_SPEED_MPS:g} m/s (a hard punch moves "
                         f"a head by a few m/s): choose a smaller impulse")
    return ImpulseJump(dv=dv, point_velocity_jump_mps=Jp @ dv, effective_mass_kg=m_eff,
                       contact_impulses_Ns=lam, point_world_m=p_world)


def _mass_matrix(kin: KinematicModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Symmetric ``M(q)`` with the joint Jacobians and frame placements of ``q`` in ``data``."""
    M = np.array(pin.crba(kin.model, data, q))
    pin.computeJointJacobians(kin.model, data, q)
    pin.updateFramePlacements(kin.model, data)
    return np.triu(M) + np.triu(M, 1).T
