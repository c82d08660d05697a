"""Joint ranges over whole motions: limit coordinates, clamping, and how far a motion is outside.

Limit coordinates are those of the posing solver (:mod:`modan_usd.solvers.ik.limits`):
a spherical joint's rotation vector (principal value, rad, in its rest frame),
a revolute joint's angle; the free root has none.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel


def limit_coordinates(kin: KinematicModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Limit coordinates of every frame and their bounds.

    Returns:
        ``(C, low, high)``: (F, n_c) coordinates and (n_c,) bounds, rad.
    """
    Q = np.atleast_2d(Q)
    cols, low, high = [], [], []
    for i, link in enumerate(kin.character.links):
        iq = int(kin.idx_q[i])
        if link.joint_type == "spherical":
            cols.append(Rotation.from_quat(Q[:, iq:iq + 4]).as_rotvec())
        elif link.joint_type == "revolute":
            cols.append(Q[:, iq:iq + 1])
        else:
            continue
        low += list(link.limit_low_rad)
        high += list(link.limit_high_rad)
    C = np.concatenate(cols, axis=1) if cols else np.zeros((len(Q), 0))
    return C, np.array(low), np.array(high)


def range_excess_rad(kin: KinematicModel, Q: np.ndarray) -> float:
    """Largest amount by which any frame leaves any joint range, rad (0 when all hold)."""
    C, low, high = limit_coordinates(kin, Q)
    if C.size == 0:
        return 0.0
    return float(max(0.0, np.max(np.maximum(low - C, C - high))))


def clamp_to_ranges(kin: KinematicModel, Q: np.ndarray, margin_rad: float = 1e-9) -> np.ndarray:
    """Every joint moved into its range (rotation-vector box, angle interval), frame by frame.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations.
        margin_rad: How far inside the bounds clamped values land, rad.

    Returns:
        (F, nq) configurations inside the ranges.
    """
    Q = np.array(np.atleast_2d(Q), dtype=float)
    for i, link in enumerate(kin.character.links):
        iq = int(kin.idx_q[i])
        lo, hi = link.limit_low_rad + margin_rad, link.limit_high_rad - margin_rad
        if link.joint_type == "spherical":
            rotvec = Rotation.from_quat(Q[:, iq:iq + 4]).as_rotvec()
            clipped = np.clip(rotvec, lo, np.maximum(lo, hi))
            moved = np.any(clipped != rotvec, axis=1)
            if moved.any():
                Q[moved, iq:iq + 4] = Rotation.from_rotvec(clipped[moved]).as_quat()
        elif link.joint_type == "revolute":
            Q[:, iq] = np.clip(Q[:, iq], lo[0], max(lo[0], hi[0]))
    return Q
