"""Link placements over many frames at once (numpy, vectorized over frames).

The same kinematics as the Pinocchio model of
:mod:`modan_usd.character.pinocchio_model` (tests hold them equal): a link's
world transform is its parent's times its rest transform ``T_parent_joint``
times the joint's motion (free: translation ``q[0:3]`` then rotation
``q[3:7]``; spherical: the quaternion; revolute: the angle about ``axis``;
fixed: none). Used where every frame of a long motion is needed; single
poses go through Pinocchio.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel


def joint_motions(kin: KinematicModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's motion relative to its rest transform.

    Returns:
        ``(R, t)``: (F, n, 3, 3) rotations and (F, n, 3) translations (non-zero for the free root), m.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    F, n = len(Q), len(kin.character.links)
    R = np.tile(np.eye(3), (F, n, 1, 1))
    t = np.zeros((F, n, 3))
    for i, link in enumerate(kin.character.links):
        iq = int(kin.idx_q[i])
        if link.joint_type == "free":
            t[:, i] = Q[:, iq:iq + 3]
            R[:, i] = Rotation.from_quat(Q[:, iq + 3:iq + 7]).as_matrix()
        elif link.joint_type == "spherical":
            R[:, i] = Rotation.from_quat(Q[:, iq:iq + 4]).as_matrix()
        elif link.joint_type == "revolute":
            R[:, i] = Rotation.from_rotvec(Q[:, iq, None] * link.axis).as_matrix()
    return R, t


def link_poses(kin: KinematicModel, Q: np.ndarray) -> np.ndarray:
    """World transforms of every link's joint frame in every frame.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations.

    Returns:
        (F, n_links, 4, 4) ``T_world_link``, translations in m.
    """
    R_q, t_q = joint_motions(kin, Q)
    F = R_q.shape[0]
    out = np.zeros((F, R_q.shape[1], 4, 4))
    out[..., 3, 3] = 1.0
    for i, link in enumerate(kin.character.links):
        R0, p0 = link.T_parent_joint[:3, :3], link.T_parent_joint[:3, 3]
        if link.parent < 0:
            R_parent, p_parent = np.eye(3), np.zeros(3)
        else:
            R_parent, p_parent = out[:, link.parent, :3, :3], out[:, link.parent, :3, 3]
        R_rest = R_parent @ R0
        out[:, i, :3, :3] = R_rest @ R_q[:, i]
        out[:, i, :3, 3] = p_parent + (R_parent @ p0) + (R_rest @ t_q[:, i, :, None])[..., 0]
    return out


def link_positions(kin: KinematicModel, Q: np.ndarray, links: list[int] | np.ndarray) -> np.ndarray:
    """(F, len(links), 3) world positions of some links' joint origins, m."""
    return link_poses(kin, Q)[:, np.asarray(links, dtype=int)][..., :3, 3]
