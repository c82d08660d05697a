"""Jacobians of points on links, from Pinocchio's frame Jacobians.

A point ``x`` fixed on link ``i`` moves with ``J_x = J_v - [x - o_i]_x J_w``,
where ``J_v`` and ``J_w`` are the linear and angular rows of the link
frame's Jacobian in ``LOCAL_WORLD_ALIGNED`` (world axes, origin at the
frame) and ``o_i`` is the frame origin.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices of (..., 3) vectors."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def point_jacobians(kin: KinematicModel, q: np.ndarray, links: np.ndarray, points_world_m: np.ndarray,
                    data: pin.Data | None = None) -> np.ndarray:
    """Jacobians of world points attached to links.

    Args:
        kin: The kinematic model.
        q: (nq,) configuration.
        links: (K,) link index of each point.
        points_world_m: (K, 3) the points in the world at ``q``, m.
        data: Optional Pinocchio workspace.

    Returns:
        (K, 3, nv) with ``dx/dt = J v``.
    """
    data = kin.create_data() if data is None else data
    pin.computeJointJacobians(kin.model, data, np.asarray(q, dtype=float))
    pin.updateFramePlacements(kin.model, data)
    links = np.asarray(links, dtype=int)
    out = np.empty((links.size, 3, kin.nv))
    for link in np.unique(links):
        fid = int(kin.frame_ids[link])
        J = pin.getFrameJacobian(kin.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rows = np.flatnonzero(links == link)
        r = points_world_m[rows] - data.oMf[fid].translation
        out[rows] = J[:3][None] - skew(r) @ J[3:][None]
    return out


def generalized_forces(kin: KinematicModel, q: np.ndarray, links: np.ndarray, points_world_m: np.ndarray,
                       forces_n: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """Generalized force ``sum_k J_k^T f_k`` of world forces applied at points on links.

    Args:
        kin: The kinematic model.
        q: (nq,) configuration.
        links: (K,) link of each point.
        points_world_m: (K, 3) application points, m.
        forces_n: (K, 3) world forces on the links, N.
        data: Optional Pinocchio workspace.

    Returns:
        (nv,) generalized force (the root's 6 entries in Pinocchio's local free-flyer frame).
    """
    if len(links) == 0:
        return np.zeros(kin.nv)
    J = point_jacobians(kin, q, links, points_world_m, data)
    return np.einsum("kin,ki->n", J, np.asarray(forces_n, dtype=float))
