"""Geometric interpolation of link poses between keys (paper 3.4.2), and joint values from link poses.

The paper places the key poses (link positions and orientation matrices) on
the time line and fills each gap by interpolating every link's pose between
the two neighbouring keys, by time. Here, vectorized over links and frames:

* ``linear``: ``p(t) = (1 - u) p_s + u p_{s+1}`` and ``R(t) = slerp(R_s, R_{s+1}, u)``
  with ``u = (t - t_s) / (t_{s+1} - t_s)``;
* ``spline``: a C1 Catmull-Rom (cubic Hermite) curve on positions and a C2
  rotation spline on orientations (:class:`scipy.spatial.transform.RotationSpline`).

Interpolated link poses generally disagree with any configuration (a lerped
hand does not stay at arm's length). :func:`configurations_from_link_poses`
turns them into joint values from the orientations alone (exact for the
root and spherical joints, the projection onto the axis for a revolute one)
with the root's position taken as given; the posing IK can then enforce the
positions of chosen links (see :mod:`modan_usd.solvers.motion.dynamic_interpolation`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.configuration import (
    check_method,
    hermite_curve,
    rotation_curve,
    segment_parameters,
)
from modan_usd.solvers.motion.keyframes import Keyframes, Motion, frame_grid, validate_configurations
from modan_usd.solvers.motion.rotations import quat_slerp, quat_to_matrix


def link_poses(kin: KinematicModel, Q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """World transforms of every link for many configurations.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations.
        data: Optional workspace to reuse.

    Returns:
        (F, n_links, 4, 4) ``T_world_link``, translations in m.
    """
    data = kin.create_data() if data is None else data
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    out = np.empty((Q.shape[0], len(kin.frame_ids), 4, 4))
    frames = [int(f) for f in kin.frame_ids]
    for f, q in enumerate(Q):
        pin.framesForwardKinematics(kin.model, data, q)
        for i, fid in enumerate(frames):
            out[f, i] = data.oMf[fid].homogeneous
    return out


def interpolate_link_poses(key_times_s: np.ndarray, T_keys: np.ndarray, times_s: np.ndarray,
                           method: str = "linear") -> np.ndarray:
    """Interpolate link poses between neighbouring keys.

    Args:
        key_times_s: (K,) strictly increasing key times, s.
        T_keys: (K, n, 4, 4) link poses at the keys.
        times_s: (F,) query times, s.
        method: ``"linear"`` or ``"spline"``.

    Returns:
        (F, n, 4, 4) interpolated link poses.
    """
    check_method(method)
    K, n = T_keys.shape[:2]
    F = times_s.size
    quats = Rotation.from_matrix(T_keys[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(K, n, 4)
    positions = T_keys[..., :3, 3]
    out = np.zeros((F, n, 4, 4))
    out[..., 3, 3] = 1.0
    if method == "linear":
        seg, u = segment_parameters(key_times_s, times_s)
        w = u[:, None, None]
        out[..., :3, 3] = (1.0 - w) * positions[seg] + w * positions[seg + 1]
        out[..., :3, :3] = quat_to_matrix(quat_slerp(quats[seg], quats[seg + 1], u[:, None]))
    else:
        out[..., :3, 3] = hermite_curve(key_times_s, positions.reshape(K, -1), times_s).reshape(F, n, 3)
        for i in range(n):
            out[:, i, :3, :3] = Rotation.from_quat(rotation_curve(key_times_s, quats[:, i], times_s)).as_matrix()
    return out


def configurations_from_link_poses(kin: KinematicModel, T_world_link: np.ndarray) -> np.ndarray:
    """Joint values whose link orientations match the given ones (root pose matched exactly).

    With ``R_i`` a link's world rotation and ``R_rest_i`` its joint's rest
    rotation in the parent frame, the joint rotation is
    ``R_q = R_rest_i^T R_parent^T R_i``; a revolute joint keeps the component
    of its rotation vector along its axis.

    Args:
        kin: The kinematic model.
        T_world_link: (F, n_links, 4, 4) link poses.

    Returns:
        (F, nq) configurations.
    """
    character = kin.character
    F = T_world_link.shape[0]
    R = T_world_link[..., :3, :3]
    Q = np.tile(kin.neutral(), (F, 1))
    for i, link in enumerate(character.links):
        iq = int(kin.idx_q[i])
        R_rest = link.T_parent_joint[:3, :3]
        R_local = R[:, i] if link.parent < 0 else R[:, link.parent].transpose(0, 2, 1) @ R[:, i]
        R_q = R_rest.T @ R_local
        if link.joint_type == "free":
            # the root's world position p = t_rest + R_rest q_pos
            Q[:, iq:iq + 3] = (T_world_link[:, i, :3, 3] - link.T_parent_joint[:3, 3]) @ R_rest
            Q[:, iq + 3:iq + 7] = Rotation.from_matrix(R_q).as_quat()
        elif link.joint_type == "spherical":
            Q[:, iq:iq + 4] = Rotation.from_matrix(R_q).as_quat()
        elif link.joint_type == "revolute":
            Q[:, iq] = Rotation.from_matrix(R_q).as_rotvec() @ link.axis
    return Q


def interpolate_geometric(kin: KinematicModel, keys: Keyframes, fps: float, method: str = "linear") -> Motion:
    """Keys to a motion through link-pose interpolation (paper 3.4.2, steps 1 and 2 without pins).

    Args:
        kin: The kinematic model.
        keys: The keys; their times must fall on the ``fps`` grid.
        fps: Frames per second, 1/s.
        method: ``"linear"`` or ``"spline"``.

    Returns:
        The motion; key frames reproduce the keys exactly.
    """
    times, T, Q, mask = interpolate_link_frames(kin, keys, fps, method)
    del T
    return Motion(times, Q, mask, fps)


def interpolate_link_frames(kin: KinematicModel, keys: Keyframes, fps: float, method: str = "linear"
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The shared first step of geometric and dynamic interpolation.

    Returns:
        ``(times_s, T_world_link, Q, key_mask)``: the frame grid, the interpolated link poses
        (F, n, 4, 4), configurations made from them (keys reproduced exactly) and the key mask.
    """
    check_method(method)
    Qk = validate_configurations(kin, keys.Q, "key")
    times, key_frames = frame_grid(keys, fps)
    T = interpolate_link_poses(keys.times_s, link_poses(kin, Qk), times, method)
    Q = configurations_from_link_poses(kin, T)
    Q[key_frames] = Qk
    mask = np.zeros(times.size, dtype=bool)
    mask[key_frames] = True
    return times, T, Q, mask
