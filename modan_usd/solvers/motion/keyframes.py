"""Keyframes and motions: configurations on a time line, validated once.

A :class:`Keyframes` is what the animator gives: two or more key poses
``Q (K, nq)`` at strictly increasing times. A :class:`Motion` is every frame
of a uniform time grid (``fps`` frames per second) with a mask of the frames
that are keys; solvers take and return motions and never change one in
place (the arrays are read-only).

Configurations use the layout of :mod:`modan_usd.character.pinocchio_model`
(root position in m, unit quaternions x, y, z, w, revolute angles in rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError

#: How far a key time may sit from the frame grid, s.
MAX_FRAMES = 200_000  # a frame grid's largest size (about 30 min at 120 fps; each frame is posed and optimized)
GRID_TOLERANCE_S = 1e-6
#: How far from 1 a quaternion's norm may be before the input is refused.
QUATERNION_NORM_TOLERANCE = 1e-3


def _readonly(array: np.ndarray, dtype: type = float) -> np.ndarray:
    out = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


def _check_times(times_s: np.ndarray, what: str) -> None:
    if times_s.ndim != 1:
        raise InputError(f"{what} times must be a 1-D array; got shape {times_s.shape}")
    if times_s.size < 2:
        raise InputError(f"a motion needs at least 2 {what}s; got {times_s.size}")
    if not np.all(np.isfinite(times_s)):
        bad = int(np.flatnonzero(~np.isfinite(times_s))[0])
        raise InputError(f"{what} {bad} has a non-finite time ({times_s[bad]})")
    steps = np.diff(times_s)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        kind = "duplicated" if steps[i] == 0.0 else "out of order"
        raise InputError(f"{what} times must be strictly increasing; {what} {i + 1} at t={times_s[i + 1]:g} s "
                         f"is {kind} (previous at t={times_s[i]:g} s)")


def _check_configurations(Q: np.ndarray, n: int, what: str) -> None:
    if Q.ndim != 2 or Q.shape[0] != n:
        raise InputError(f"{what} configurations must have shape ({n}, nq); got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        row = int(np.flatnonzero(~np.all(np.isfinite(Q), axis=1))[0])
        raise InputError(f"{what} {row} has a non-finite configuration value")


@dataclass(frozen=True, eq=False)
class Keyframes:
    """Key poses on the time line.

    Attributes:
        times_s: (K,) strictly increasing key times, s.
        Q: (K, nq) key configurations.
    """

    times_s: np.ndarray
    Q: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=float)
        _check_times(times, "key")
        Q = np.asarray(self.Q, dtype=float)
        _check_configurations(Q, times.size, "key")
        object.__setattr__(self, "times_s", _readonly(times))
        object.__setattr__(self, "Q", _readonly(Q))

    @property
    def n_keys(self) -> int:
        """Number of keys."""
        return int(self.times_s.size)


@dataclass(frozen=True, eq=False)
class Motion:
    """Every frame of a motion on a uniform grid, with its keys marked.

    Attributes:
        times_s: (F,) frame times, s, spaced ``1 / fps`` apart.
        Q: (F, nq) configurations.
        key_mask: (F,) True where a frame is a key.
        fps: Frames per second, 1/s.
    """

    times_s: np.ndarray
    Q: np.ndarray
    key_mask: np.ndarray
    fps: float

    def __post_init__(self) -> None:
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0.0:
            raise InputError(f"fps {self.fps} must be a positive number")
        times = np.asarray(self.times_s, dtype=float)
        _check_times(times, "frame")
        steps = np.diff(times)
        if np.max(np.abs(steps - 1.0 / fps)) > GRID_TOLERANCE_S:
            i = int(np.argmax(np.abs(steps - 1.0 / fps)))
            raise InputError(f"frames must be 1/fps = {1.0 / fps:g} s apart; frames {i} and {i + 1} are "
                             f"{steps[i]:g} s apart")
        Q = np.asarray(self.Q, dtype=float)
        _check_configurations(Q, times.size, "frame")
        mask = np.asarray(self.key_mask, dtype=bool)
        if mask.shape != times.shape:
            raise InputError(f"key_mask must have shape {times.shape}; got {mask.shape}")
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "times_s", _readonly(times))
        object.__setattr__(self, "Q", _readonly(Q))
        object.__setattr__(self, "key_mask", _readonly(mask, bool))

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.times_s.size)

    @property
    def dt_s(self) -> float:
        """Time step ``1 / fps``, s."""
        return 1.0 / self.fps

    @property
    def key_indices(self) -> np.ndarray:
        """Frame indices of the keys."""
        return np.flatnonzero(self.key_mask)

    def keyframes(self) -> Keyframes:
        """The key frames as :class:`Keyframes` (needs at least 2 keys)."""
        idx = self.key_indices
        return Keyframes(self.times_s[idx], self.Q[idx])

    def with_Q(self, Q: np.ndarray) -> Motion:
        """A copy with other configurations on the same frames and keys."""
        return Motion(self.times_s, Q, self.key_mask, self.fps)


def frame_grid(keys: Keyframes, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times from the first to the last key, and where the keys fall.

    Args:
        keys: The keys.
        fps: Frames per second, 1/s.

    Returns:
        ``(times_s (F,), key_frames (K,))``: the grid and each key's frame index.

    Raises:
        InputError: If fps is not positive or a key does not fall on the grid.
    """
    if not np.isfinite(fps) or fps <= 0.0:
        raise InputError(f"fps {fps} must be a positive number")
    t0 = float(keys.times_s[0])
    steps = (keys.times_s - t0) * fps
    if steps[-1] + 1 > MAX_FRAMES:
        raise InputError(f"{fps:g} fps over the keys' {keys.times_s[-1] - t0:g} s would make {steps[-1] + 1:.3g} "
                         f"frames (at most {MAX_FRAMES}); choose a lower fps")
    key_frames = np.rint(steps).astype(int)
    off = np.abs(steps - key_frames) / fps
    if off.max() > GRID_TOLERANCE_S:
        i = int(np.argmax(off))
        raise InputError(f"key {i} at t={keys.times_s[i]:g} s is not on the {fps:g} fps frame grid "
                         f"starting at t={t0:g} s; choose an fps whose frames hit every key")
    times = t0 + np.arange(key_frames[-1] + 1) / fps
    times[key_frames] = keys.times_s
    return times, key_frames


def validate_configurations(kin: KinematicModel, Q: np.ndarray, what: str = "motion") -> np.ndarray:
    """Check configurations against a model and return them with unit quaternions.

    Args:
        kin: The kinematic model (gives ``nq`` and the quaternion slots).
        Q: (F, nq) configurations.
        what: Name used in error messages.

    Returns:
        (F, nq) float copy with every quaternion normalised.

    Raises:
        InputError: On a wrong size, non-finite values or a quaternion far from unit norm.
    """
    Q = np.array(Q, dtype=float, ndmin=2)
    if Q.ndim != 2 or Q.shape[1] != kin.nq:
        raise InputError(f"{what} configurations must have {kin.nq} columns (nq of '{kin.character.name}'); "
                         f"got shape {Q.shape}")
    if not np.all(np.isfinite(Q)):
        row = int(np.flatnonzero(~np.all(np.isfinite(Q), axis=1))[0])
        raise InputError(f"{what} frame {row} has a non-finite configuration value")
    for slot in quaternion_slots(kin):
        norms = np.linalg.norm(Q[:, slot:slot + 4], axis=1)
        bad = np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE
        if np.any(bad):
            row = int(np.flatnonzero(bad)[0])
            raise InputError(f"{what} frame {row}: the quaternion at q[{slot}:{slot + 4}] has norm {norms[row]:.4g}, "
                             "not 1")
        Q[:, slot:slot + 4] /= norms[:, None]
    return Q


def quaternion_slots(kin: KinematicModel) -> list[int]:
    """First index in ``q`` of every quaternion (the root's rotation and each spherical joint)."""
    slots = []
    for i, link in enumerate(kin.character.links):
        if link.joint_type == "free":
            slots.append(int(kin.idx_q[i]) + 3)
        elif link.joint_type == "spherical":
            slots.append(int(kin.idx_q[i]))
    return slots
