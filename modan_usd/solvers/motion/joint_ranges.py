"""Joint ranges over whole motions: limit coordinates, violations and the projection onto the box.

Limit coordinates (:mod:`modan_usd.character.model`): a spherical joint's
rotation-vector components (axis times angle of its quaternion, principal
value, rad, rest frame), a revolute joint's angle. The range is a box on
them. Clamping a spherical joint replaces only the components outside the
box and rebuilds the quaternion from the clamped rotation vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.solvers.motion.layout import JointLayout
from modan_usd.solvers.motion.rotations import quat_to_rotvec, rotvec_to_quat

#: Tolerance of a range check, rad.
RANGE_TOLERANCE_RAD = 1e-6


@dataclass(frozen=True, eq=False)
class RangeReport:
    """Where a motion leaves its joint ranges.

    Attributes:
        count: Number of (frame, coordinate) pairs outside the range by more than the tolerance.
        worst_rad: Largest excess, rad (0 when none).
        frames: Sorted frame indices with at least one violation.
    """

    count: int
    worst_rad: float
    frames: tuple[int, ...]


def limit_coordinates(layout: JointLayout, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Limit coordinates of every frame.

    Args:
        layout: The model's joint layout.
        Q: (F, nq) configurations.

    Returns:
        ``(spherical (F, S, 3), revolute (F, R))`` in rad.
    """
    Q = np.atleast_2d(Q)
    cols = layout.sph_q[:, None] + np.arange(4)
    return quat_to_rotvec(Q[:, cols]), Q[:, layout.rev_q]


def range_excess(layout: JointLayout, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far each limit coordinate is outside its range (0 inside), rad: (F, S, 3) and (F, R)."""
    sph, rev = limit_coordinates(layout, Q)
    sph_x = np.maximum(layout.sph_low_rad - sph, 0.0) + np.maximum(sph - layout.sph_high_rad, 0.0)
    rev_x = np.maximum(layout.rev_low_rad - rev, 0.0) + np.maximum(rev - layout.rev_high_rad, 0.0)
    return sph_x, rev_x


def check_ranges(layout: JointLayout, Q: np.ndarray, tolerance_rad: float = RANGE_TOLERANCE_RAD) -> RangeReport:
    """Count range violations of a motion.

    Args:
        layout: The model's joint layout.
        Q: (F, nq) configurations.
        tolerance_rad: Excess allowed before a coordinate counts as outside, rad.

    Returns:
        The report.
    """
    sph_x, rev_x = range_excess(layout, Q)
    per_frame = (sph_x > tolerance_rad).reshape(sph_x.shape[0], -1).sum(axis=1) + (rev_x > tolerance_rad).sum(axis=1)
    worst = max(float(sph_x.max(initial=0.0)), float(rev_x.max(initial=0.0)))
    return RangeReport(int(per_frame.sum()), worst, tuple(int(i) for i in np.flatnonzero(per_frame)))


def clamp_to_ranges(layout: JointLayout, Q: np.ndarray, frames: np.ndarray | None = None, *,
                    with_mask: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Project configurations onto the joint-range box.

    Args:
        layout: The model's joint layout.
        Q: (F, nq) configurations.
        frames: (F,) mask of frames to clamp (default all).
        with_mask: Also return which velocity coordinates were clamped.

    Returns:
        (F, nq) clamped copy (coordinates inside their range are untouched bit for bit), and with
        ``with_mask`` an (F, nv) mask of the clamped joints' velocity coordinates (all three of a
        spherical joint with any component clamped).
    """
    Q = np.array(Q, dtype=float)
    mask = np.ones(Q.shape[0], dtype=bool) if frames is None else np.asarray(frames, dtype=bool)
    clamped = np.zeros((Q.shape[0], layout.nv), dtype=bool)
    if layout.sph_q.size:
        cols = layout.sph_q[:, None] + np.arange(4)
        rv = quat_to_rotvec(Q[:, cols])
        clipped = np.clip(rv, layout.sph_low_rad, layout.sph_high_rad)
        out = np.any(clipped != rv, axis=-1) & mask[:, None]
        if np.any(out):
            Q[:, cols] = np.where(out[..., None], rotvec_to_quat(clipped), Q[:, cols])
            clamped[:, layout.sph_v[:, None] + np.arange(3)] = out[..., None]
    if layout.rev_q.size:
        rev = Q[:, layout.rev_q]
        clipped = np.clip(rev, layout.rev_low_rad, layout.rev_high_rad)
        Q[:, layout.rev_q] = np.where(mask[:, None], clipped, rev)
        clamped[:, layout.rev_v] = (clipped != rev) & mask[:, None]
    return (Q, clamped) if with_mask else Q
