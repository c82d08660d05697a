"""Foot plants: when a foot or toe link stands on the ground, found from its height and speed.

A link is planted on a frame when both hold:

* its height is within ``height_fraction`` of the leg length above its
  *floor level* (the 10th percentile of its height over the motion: mocap
  ankles and toes never reach the ground itself, they stand a few
  centimetres above it);
* its speed (positions smoothed over ``smooth_s``) is below
  ``speed_fraction * sqrt(g L)`` (Froude-scaled, so one setting serves a
  0.6 m and a 5 m character: 0.29 m/s for a 0.85 m leg).

Runs are then cleaned: gaps shorter than ``max_gap_s`` are filled, runs
shorter than ``min_duration_s`` dropped, and each run keeps only the frames
within ``trim_fraction`` of the leg length of its lowest frame and of the
link's planted height (an ankle that rises in heel-off leaves its plant
while the toe stays). The planted height of a link (its
*clearance*) is the median of its height over its planted frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.errors import InputError

FOOT_ROLES: tuple[str, ...] = ("foot_l", "toe_l", "foot_r", "toe_r")
G_MPS2 = 9.80665


@dataclass(frozen=True)
class PlantSettings:
    """Thresholds of plant detection (module doc).

    Attributes:
        height_fraction: Height above the floor level, as a fraction of the leg length.
        speed_fraction: Speed, as a fraction of ``sqrt(g L)``.
        smooth_s: Width of the moving average applied to positions before differencing, s.
        min_duration_s: Shortest plant kept, s.
        max_gap_s: Longest gap filled inside a plant, s.
        trim_fraction: Within a plant, frames more than this fraction of the leg length above the
            plant's lowest frame are dropped (an ankle rising in heel-off is no longer planted).
    """

    height_fraction: float = 0.03
    speed_fraction: float = 0.1
    smooth_s: float = 0.04
    min_duration_s: float = 0.1
    max_gap_s: float = 0.06
    trim_fraction: float = 0.01

    def __post_init__(self) -> None:
        for name in ("height_fraction", "speed_fraction", "smooth_s", "min_duration_s", "max_gap_s",
                     "trim_fraction"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise InputError(f"plant detection setting {name}={value} must be a number >= 0")


@dataclass(frozen=True, eq=False)
class Plant:
    """One link held on the ground for a span of frames.

    Attributes:
        link: Name of the held link.
        start: First frame held.
        stop: One past the last frame held.
        p_world_m: (3,) where the link's origin is held, world frame, m.
        path_m: Optional (stop - start, 3) target of every frame instead (a plant that keeps
            whatever small motion the input had, as exaggeration does), m.
    """

    link: str
    start: int
    stop: int
    p_world_m: np.ndarray
    path_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = np.array(self.p_world_m, dtype=float).reshape(3)
        p.setflags(write=False)
        object.__setattr__(self, "p_world_m", p)
        if self.path_m is not None:
            path = np.array(self.path_m, dtype=float).reshape(self.stop - self.start, 3)
            path.setflags(write=False)
            object.__setattr__(self, "path_m", path)

    def target(self, frame: int) -> np.ndarray:
        """Where the link is held on a frame of the plant (clamped to its span), m."""
        if self.path_m is None:
            return self.p_world_m
        return self.path_m[min(max(frame - self.start, 0), self.stop - self.start - 1)]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` spans where a boolean mask is true."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def clean_mask(mask: np.ndarray, min_frames: int, max_gap_frames: int) -> np.ndarray:
    """Fill short gaps, then drop short runs."""
    out = np.asarray(mask, dtype=bool).copy()
    spans = runs(out)
    for (_, b), (c, _) in zip(spans[:-1], spans[1:], strict=True):
        if c - b <= max_gap_frames:
            out[b:c] = True
    for a, b in runs(out):
        if b - a < min_frames:
            out[a:b] = False
    return out


def _smooth(P: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average along the first axis (edges padded by repetition)."""
    if width <= 1:
        return P
    pad = width // 2
    padded = np.concatenate([np.repeat(P[:1], pad, axis=0), P, np.repeat(P[-1:], pad, axis=0)])
    c = np.cumsum(padded, axis=0)
    c = np.concatenate([np.zeros_like(c[:1]), c])
    return (c[width:] - c[:-width])[: len(P)] / width


def detect_plants(P: np.ndarray, fps: float, up: np.ndarray, leg_length_m: float,
                  settings: PlantSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which frames each link is planted on, and the links' planted heights.

    Args:
        P: (F, k, 3) world positions of k links, m.
        fps: Frames per second.
        up: World up vector.
        leg_length_m: Hip-knee-ankle length of the character, m.
        settings: Thresholds.

    Returns:
        ``(mask, clearance)``: (F, k) booleans and (k,) planted heights along up, m
        (the floor level for a link that is never planted).
    """
    settings = settings or PlantSettings()
    P = np.asarray(P, dtype=float)
    F = P.shape[0]
    h = P @ up
    floor = np.percentile(h, 10, axis=0)
    width = max(1, int(round(settings.smooth_s * fps)) | 1)
    V = np.gradient(_smooth(P, width), axis=0) * fps if F > 1 else np.zeros_like(P)
    speed = np.linalg.norm(V, axis=-1)
    low = h <= floor + settings.height_fraction * leg_length_m
    slow = speed <= settings.speed_fraction * np.sqrt(G_MPS2 * leg_length_m)
    min_frames = max(1, int(round(settings.min_duration_s * fps)))
    gap = int(round(settings.max_gap_s * fps))
    mask = np.stack([clean_mask(low[:, j] & slow[:, j], min_frames, gap) for j in range(P.shape[1])], axis=1)
    trim = settings.trim_fraction * leg_length_m
    for j in range(P.shape[1]):  # within each run, only the frames near its lowest: no heel-off in an ankle plant
        for a, b in runs(mask[:, j]):
            mask[a:b, j] &= h[a:b, j] <= h[a:b, j].min() + trim
        mask[:, j] = clean_mask(mask[:, j], min_frames, 0)
    clearance = _clearance(h, mask, floor)
    for j in range(P.shape[1]):  # a run standing well above the usual planted height is not a plant of this link
        mask[:, j] = clean_mask(mask[:, j] & (h[:, j] <= clearance[j] + trim), min_frames, 0)
    return mask, _clearance(h, mask, floor)


def _clearance(h: np.ndarray, mask: np.ndarray, floor: np.ndarray) -> np.ndarray:
    return np.array([np.median(h[mask[:, j], j]) if mask[:, j].any() else floor[j] for j in range(h.shape[1])])
