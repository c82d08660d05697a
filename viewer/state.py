"""The viewer's state without a window: camera maths, time, selection, pins.

:class:`ViewerState` is the one object every panel reads and writes
(``docs/viewer.md``). The document under edit is
:class:`~modan_usd_viewer.document.Document` and the drag-to-IK
:class:`~modan_usd_viewer.drag.PoseDrag`; both are re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modan_usd_viewer.camera import UP_VECTORS, Camera, frame_bounds, look_at, perspective_window, view_projection
from modan_usd_viewer.drag import PinPriority, PoseDrag  # noqa: F401  (PoseDrag re-exported: the state's API)

# --------------------------------------------------------------------------- camera


@dataclass
class OrbitCamera:
    """A turntable camera around a target point (world metres).

    Attributes:
        target: (3,) point looked at, m.
        distance_m: Distance from the target, m.
        azimuth_deg: Turn about the up axis (0: looking at the character's front).
        elevation_deg: Height above the horizon, degrees (clamped to +-89).
        fov_y_deg: Vertical field of view, degrees.
        up_axis: ``"Y"`` or ``"Z"``.
    """

    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    distance_m: float = 4.0
    azimuth_deg: float = 30.0
    elevation_deg: float = 12.0
    fov_y_deg: float = 30.0
    up_axis: str = "Y"

    def _basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        up = UP_VECTORS[self.up_axis]
        front = np.array([0.0, 0.0, 1.0]) if self.up_axis == "Y" else np.array([0.0, -1.0, 0.0])
        return up, front, np.cross(up, front)

    @property
    def back(self) -> np.ndarray:
        """Unit vector from the target towards the eye."""
        up, front, side = self._basis()
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return math.cos(el) * (math.cos(az) * front + math.sin(az) * side) + math.sin(el) * up

    @property
    def eye(self) -> np.ndarray:
        """Eye position, m."""
        return np.asarray(self.target, dtype=float) + self.distance_m * self.back

    def camera(self, aspect: float) -> Camera:
        """The :class:`~modan_usd_viewer.camera.Camera` for an image aspect ratio."""
        T = look_at(self.eye, self.target, UP_VECTORS[self.up_axis])
        near = max(0.01, 0.02 * self.distance_m)
        return Camera(T, perspective_window(math.radians(self.fov_y_deg), aspect), near_m=near,
                      far_m=max(100.0, 20.0 * self.distance_m))

    def orbit(self, dx_px: float, dy_px: float, *, deg_per_px: float = 0.4) -> None:
        """Turn by a mouse move (right: azimuth down, so the scene follows the mouse)."""
        self.azimuth_deg = (self.azimuth_deg - deg_per_px * dx_px) % 360.0
        self.elevation_deg = float(np.clip(self.elevation_deg + deg_per_px * dy_px, -89.0, 89.0))

    def pan(self, dx_px: float, dy_px: float, height_px: float) -> None:
        """Move the target in the view plane so the point under the mouse follows it."""
        T = look_at(self.eye, self.target, UP_VECTORS[self.up_axis])
        m_per_px = 2.0 * self.distance_m * math.tan(math.radians(self.fov_y_deg) / 2) / max(height_px, 1.0)
        self.target = np.asarray(self.target, dtype=float) + m_per_px * (-dx_px * T[:3, 0] + dy_px * T[:3, 1])

    def zoom(self, steps: float, *, factor: float = 1.15) -> None:
        """Move closer (positive steps, a wheel notch each) or farther."""
        self.distance_m = float(np.clip(self.distance_m / factor ** steps, 1e-3, 1e4))

    def frame(self, lo: np.ndarray, hi: np.ndarray, aspect: float) -> None:
        """Fit an axis-aligned box (same framing as ``modan render``), keeping the current angles."""
        cam = frame_bounds(lo, hi, up_axis=self.up_axis, aspect=aspect, fov_y_deg=self.fov_y_deg,
                           azimuth_deg=self.azimuth_deg, elevation_deg=self.elevation_deg)
        self.target = 0.5 * (np.asarray(lo, dtype=float) + np.asarray(hi, dtype=float))
        self.distance_m = float(np.linalg.norm(cam.eye_m - self.target))


def pixel_ray(camera: Camera, width: int, height: int, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
    """World ray through pixel ``(x, y)`` (from the top-left), for a camera conformed to the image.

    Returns:
        ``(origin, unit direction)``, m.
    """
    inv = np.linalg.inv(view_projection(camera))
    ndc = np.array([2.0 * x / width - 1.0, 1.0 - 2.0 * y / height])
    near = inv @ np.array([ndc[0], ndc[1], -1.0, 1.0])
    far = inv @ np.array([ndc[0], ndc[1], 1.0, 1.0])
    a, b = near[:3] / near[3], far[:3] / far[3]
    d = b - a
    return a, d / np.linalg.norm(d)


def point_on_view_plane(camera: Camera, width: int, height: int, x: float, y: float,
                        anchor: np.ndarray) -> np.ndarray:
    """Where the ray through a pixel meets the plane through ``anchor`` facing the camera, m."""
    origin, direction = pixel_ray(camera, width, height, x, y)
    normal = -np.asarray(camera.T_world_cam)[:3, 2]  # the viewing direction
    denom = float(direction @ normal)
    if abs(denom) < 1e-12:
        return np.asarray(anchor, dtype=float).copy()
    s = float((np.asarray(anchor) - origin) @ normal) / denom
    return origin + s * direction


# --------------------------------------------------------------------------- time


def advance_time(time: float, dt_s: float, fps: float, start: float, end: float, loop: bool) -> tuple[float, bool]:
    """Playback: the time after ``dt_s`` seconds at ``fps`` time codes per second.

    Returns:
        ``(time, still_playing)``; without ``loop`` playback stops at ``end``.
    """
    t = time + dt_s * fps
    if t <= end:
        return t, True
    if not loop or end <= start:
        return end, False
    return start + (t - start) % (end - start), True


def step_frame(time: float, steps: int, start: float, end: float) -> float:
    """The whole frame ``steps`` away from ``time`` (clamped to the range)."""
    base = math.floor(time + 1e-9) if steps > 0 else math.ceil(time - 1e-9)
    return float(np.clip(base + steps, start, end))


# --------------------------------------------------------------------------- state


@dataclass
class ViewerState:
    """Everything the panels show and change.

    Attributes:
        time: Current time code.
        playing: Playback running.
        loop: Wrap at the end of the range.
        start: First time code.
        end: Last time code.
        fps: Time codes per second of the stage.
        selection: Selected link name, or None.
        hover: Link under the mouse, or None.
        pins: Pinned link names.
        pin_priorities: Level and importance of pinned links (absent: level 0, importance 1).
        recording: Record on (drags while playing become time samples).
        camera: The viewport camera.
        status: One line shown in the status bar.
        frame: Frames drawn so far.
        show_joints: Draw joint markers over the character.
    """

    time: float = 0.0
    playing: bool = False
    loop: bool = True
    start: float = 0.0
    end: float = 0.0
    fps: float = 24.0
    selection: str | None = None
    hover: str | None = None
    pins: set[str] = field(default_factory=set)
    pin_priorities: dict[str, PinPriority] = field(default_factory=dict)
    recording: bool = False
    camera: OrbitCamera = field(default_factory=OrbitCamera)
    status: str = ""
    frame: int = 0
    show_joints: bool = False

    def toggle_pin(self, link: str | None) -> None:
        """Pin or unpin a link (None: nothing)."""
        if link is None:
            return
        self.pins.symmetric_difference_update({link})
        self.status = f"{'pinned' if link in self.pins else 'unpinned'} {link}"


# --------------------------------------------------------------------------- attribute rows


def link_attribute_rows(link: Any) -> list[tuple[str, str]]:
    """Label and value text of a link's MODAN attributes, with units (the attribute editor's rows)."""
    rows = [("joint", f"{link.joint_type} ({link.dof} DOF)"), ("mass", f"{link.mass_kg:.4g} kg"),
            ("centre of mass", " ".join(f"{v:+.3f}" for v in link.com_m) + " m"),
            ("stiffness weight", f"{link.stiffness_weight:.4g}"), ("importance", f"{link.importance:.4g}"),
            ("max torque", f"{link.max_torque_nm:.4g} N m")]
    axes = ("x", "y", "z") if len(link.limit_low_rad) == 3 else ("angle",)
    for name, lo, hi in zip(axes, link.limit_low_rad, link.limit_high_rad, strict=False):
        rows.append((f"limit {name}", f"{math.degrees(lo):+.1f} .. {math.degrees(hi):+.1f} deg"))
    if link.role:
        rows.append(("role", link.role))
    return rows


# the document lives in its own module; re-exported here, where the panels and tests have always found it
from modan_usd_viewer.document import Document, default_layer_path  # noqa: E402, F401
