"""Resample configurations in time on the manifold (translations and angles linearly, rotations by slerp)."""

from __future__ import annotations

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.keyframes import MAX_FRAMES


def _slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Row-wise slerp of x, y, z, w quaternions (shortest arc)."""
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    sin = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / sin)
    w1 = np.where(small, alpha, np.sin(alpha * theta) / sin)
    out = w0[:, None] * q0 + w1[:, None] * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def resample(kin: KinematicModel, times_s: np.ndarray, Q: np.ndarray, new_times_s: np.ndarray) -> np.ndarray:
    """Configurations at other times (clamped to the motion's span).

    Args:
        kin: The kinematic model (gives the layout of ``q``).
        times_s: (F,) increasing times, s.
        Q: (F, nq) configurations.
        new_times_s: (G,) times to evaluate, s.

    Returns:
        (G, nq) configurations.
    """
    times_s = np.asarray(times_s, dtype=float)
    Q = np.asarray(Q, dtype=float)
    t = np.clip(np.asarray(new_times_s, dtype=float), times_s[0], times_s[-1])
    if len(times_s) == 1:
        return np.repeat(Q, len(t), axis=0)
    k = np.clip(np.searchsorted(times_s, t, side="right") - 1, 0, len(times_s) - 2)
    alpha = (t - times_s[k]) / (times_s[k + 1] - times_s[k])
    Q0, Q1 = Q[k], Q[k + 1]
    out = Q0 + alpha[:, None] * (Q1 - Q0)
    for i, link in enumerate(kin.character.links):
        iq = int(kin.idx_q[i])
        if link.joint_type == "spherical":
            out[:, iq:iq + 4] = _slerp(Q0[:, iq:iq + 4], Q1[:, iq:iq + 4], alpha)
        elif link.joint_type == "free":
            out[:, iq + 3:iq + 7] = _slerp(Q0[:, iq + 3:iq + 7], Q1[:, iq + 3:iq + 7], alpha)
    return out


def uniform_times(duration_s: float, fps: float) -> np.ndarray:
    """``0, 1/fps, ...`` up to the last whole frame within ``duration_s`` (at least one frame), s.

    Raises:
        InputError: When that would be more than ``MAX_FRAMES`` frames (before any array is made).
    """
    frames = np.floor(duration_s * fps + 1e-6) + 1
    if frames > MAX_FRAMES:
        raise InputError(f"{fps:g} fps over {duration_s:g} s would make {frames:.3g} frames (at most {MAX_FRAMES}); "
                         "choose a lower fps")
    return np.arange(int(frames)) / fps
