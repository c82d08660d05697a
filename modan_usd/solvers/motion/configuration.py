"""Interpolation in configuration space: keys to joint values directly (the fast path).

Each coordinate block is interpolated on its own manifold between the two
neighbouring keys, by time:

* ``linear``: root position and revolute angles by linear interpolation,
  every quaternion (root orientation, spherical joints) by slerp. On each
  joint this is Pinocchio's ``interpolate`` for SO(3) and R^n (the root is
  treated as R^3 x SO(3), not SE(3), so its path is not a screw motion).
* ``spline``: C1 cubic Hermite (Catmull-Rom) curves for the scalars and a
  C2 rotation spline (:class:`scipy.spatial.transform.RotationSpline`) for
  every quaternion.

Catmull-Rom tangents on non-uniform key times are ``m_i = (p_{i+1} -
p_{i-1}) / (t_{i+1} - t_{i-1})``, one-sided at the first and last key.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial.transform import Rotation, RotationSpline

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.keyframes import Keyframes, Motion, frame_grid, validate_configurations
from modan_usd.solvers.motion.layout import joint_layout
from modan_usd.solvers.motion.rotations import quat_slerp

METHODS: tuple[str, ...] = ("linear", "spline")


def check_method(method: str) -> None:
    """Raise :class:`InputError` unless ``method`` is one of :data:`METHODS`."""
    if method not in METHODS:
        raise InputError(f"interpolation method '{method}' does not exist; methods are: {', '.join(METHODS)}")


def segment_parameters(key_times_s: np.ndarray, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each time, the key segment it falls in and the fraction through it.

    Args:
        key_times_s: (K,) strictly increasing key times, s.
        times_s: (F,) query times, s (clamped to the key range).

    Returns:
        ``(segment (F,), u (F,))`` with ``times_s = t[s] + u (t[s+1] - t[s])``, ``0 <= u <= 1``.
    """
    seg = np.clip(np.searchsorted(key_times_s, times_s, side="right") - 1, 0, key_times_s.size - 2)
    t0, t1 = key_times_s[seg], key_times_s[seg + 1]
    return seg, np.clip((times_s - t0) / (t1 - t0), 0.0, 1.0)


def catmull_rom_tangents(times_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Catmull-Rom tangents of (K, d) values at (K,) times; one-sided at the ends."""
    tangents = np.empty_like(values)
    tangents[1:-1] = (values[2:] - values[:-2]) / (times_s[2:] - times_s[:-2])[:, None]
    tangents[0] = (values[1] - values[0]) / (times_s[1] - times_s[0])
    tangents[-1] = (values[-1] - values[-2]) / (times_s[-1] - times_s[-2])
    return tangents


def hermite_curve(key_times_s: np.ndarray, values: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """C1 Catmull-Rom curve through (K, d) key values, sampled at (F,) times."""
    spline = CubicHermiteSpline(key_times_s, values, catmull_rom_tangents(key_times_s, values), axis=0)
    return spline(times_s)


def rotation_curve(key_times_s: np.ndarray, quats: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """C2 rotation spline through (K, 4) key quaternions, sampled at (F,) times as (F, 4)."""
    return RotationSpline(key_times_s, Rotation.from_quat(quats))(times_s).as_quat()


def interpolate_configurations(kin: KinematicModel, keys: Keyframes, fps: float,
                               method: str = "linear") -> Motion:
    """Fill the frames between keys in configuration space.

    Args:
        kin: The kinematic model (gives the layout of ``q``).
        keys: The keys; their times must fall on the ``fps`` grid.
        fps: Frames per second of the result, 1/s.
        method: ``"linear"`` (lerp + slerp) or ``"spline"`` (C1 Hermite + rotation spline).

    Returns:
        The motion from the first to the last key, keys marked and reproduced exactly.

    Raises:
        InputError: For an unknown method, keys off the frame grid or bad configurations.
    """
    check_method(method)
    Qk = validate_configurations(kin, keys.Q, "key")
    times, key_frames = frame_grid(keys, fps)
    layout = joint_layout(kin)
    quat_slots = layout.quat_q
    quat_cols = (quat_slots[:, None] + np.arange(4)).ravel()
    scalar_cols = np.setdiff1d(np.arange(kin.nq), quat_cols)
    Q = np.empty((times.size, kin.nq))
    tk = keys.times_s
    if method == "linear":
        seg, u = segment_parameters(tk, times)
        Q[:, scalar_cols] = (1.0 - u[:, None]) * Qk[seg][:, scalar_cols] + u[:, None] * Qk[seg + 1][:, scalar_cols]
        if quat_slots.size:
            q0 = Qk[seg][:, quat_cols].reshape(times.size, -1, 4)
            q1 = Qk[seg + 1][:, quat_cols].reshape(times.size, -1, 4)
            Q[:, quat_cols] = quat_slerp(q0, q1, u[:, None]).reshape(times.size, -1)
    else:
        Q[:, scalar_cols] = hermite_curve(tk, Qk[:, scalar_cols], times)
        for slot in quat_slots:
            Q[:, slot:slot + 4] = rotation_curve(tk, Qk[:, slot:slot + 4], times)
    Q[key_frames] = Qk
    mask = np.zeros(times.size, dtype=bool)
    mask[key_frames] = True
    return Motion(times, Q, mask, fps)
