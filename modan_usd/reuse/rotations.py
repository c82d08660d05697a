"""From world rotations of some joints to configurations, over many frames."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel


def twist_angle(quats: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(F,) angle of the twist about ``axis`` in a swing-twist split of x, y, z, w quaternions, rad."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    angle = 2.0 * np.arctan2(quats[:, :3] @ axis, quats[:, 3])
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def rotations_to_configuration(kin: KinematicModel, R_world: dict[int, np.ndarray], n_frames: int) -> np.ndarray:
    """Configurations whose joints have the given world rotations (others keep their rest rotation).

    A joint without a given world rotation keeps its rest rotation relative
    to its parent. A revolute joint takes the twist of its relative rotation
    about its axis. The free root's translation is left at zero.

    Args:
        kin: The kinematic model.
        R_world: Link index -> (F, 3, 3) world rotation of its joint frame.
        n_frames: F.

    Returns:
        (F, nq) configurations.
    """
    links = kin.character.links
    Q = np.tile(kin.neutral(), (n_frames, 1))
    world: list[np.ndarray] = []
    for i, link in enumerate(links):
        R0 = link.T_parent_joint[:3, :3]
        parent = np.eye(3) if link.parent < 0 else world[link.parent]
        if i not in R_world:
            world.append(np.broadcast_to(parent @ R0, (n_frames, 3, 3)))
            continue
        Rw = np.asarray(R_world[i])
        R_q = R0.T @ np.swapaxes(parent, -1, -2) @ Rw
        quats = Rotation.from_matrix(R_q).as_quat()
        iq = int(kin.idx_q[i])
        if link.joint_type == "free":
            Q[:, iq + 3:iq + 7] = quats
        elif link.joint_type == "spherical":
            Q[:, iq:iq + 4] = quats
        elif link.joint_type == "revolute":
            angle = twist_angle(quats, link.axis)
            Q[:, iq] = angle
            Rw = parent @ R0 @ Rotation.from_rotvec(angle[:, None] * link.axis).as_matrix()
        else:
            Rw = np.broadcast_to(parent @ R0, (n_frames, 3, 3))
        world.append(Rw)
    return Q
