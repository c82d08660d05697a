"""Overlays as plain geometry (no GL): joints and bones, pins, contacts and forces, centre of mass, trails.

:func:`build_overlays` turns a scene at a time into spheres, cylinders,
cones and line segments in world metres; the renderer draws them over the
meshes, and the interactive viewer reuses both. Sizes scale with the
character's height so any unit or asset size looks the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from modan_usd.errors import InputError

if TYPE_CHECKING:
    from modan_usd_viewer.scene import Scene

OVERLAY_NAMES: tuple[str, ...] = ("joints", "com", "contacts", "pins", "trails", "ghosts")
STANDARD_GRAVITY = 9.80665

COLORS = {
    "joint": (1.0, 0.55, 0.08, 1.0), "bone": (0.25, 0.55, 0.95, 1.0), "com": (0.95, 0.1, 0.55, 1.0),
    "pin": (0.95, 0.12, 0.1, 1.0), "target": (0.2, 0.85, 0.3, 1.0), "contact": (0.1, 0.85, 0.35, 1.0),
    "force": (1.0, 0.45, 0.0, 1.0),
}
TRAIL_COLORS = ((0.95, 0.3, 0.3), (0.3, 0.6, 1.0), (0.35, 0.9, 0.4), (0.95, 0.8, 0.25), (0.8, 0.4, 0.95),
                (0.3, 0.9, 0.9))


@dataclass(frozen=True)
class Overlays:
    """Which overlays to draw and how.

    Attributes:
        joints: Joints as spheres and bones as cylinders.
        com: Centre of mass (needs MODAN link masses) and its ground projection.
        contacts: Contacts (``ModanPin`` of kind contact) and contact forces.
        pins: Pins, their targets and the offset between them.
        trails: Paths of ``trail_joints`` over the last ``trail_window`` time codes.
        ghosts: The character at ``ghost_offsets`` time codes from now, translucent.
        trail_joints: Joint names to trail; empty: every leaf joint.
        trail_window: Trail length in time codes.
        ghost_offsets: Time-code offsets of the ghosts.
        force_scale_n_per_m: Newtons per metre of arrow; 0: body weight per character height.
    """

    joints: bool = False
    com: bool = False
    contacts: bool = False
    pins: bool = False
    trails: bool = False
    ghosts: bool = False
    trail_joints: tuple[str, ...] = ()
    trail_window: float = 24.0
    ghost_offsets: tuple[float, ...] = (-8.0, -4.0, 4.0, 8.0)
    force_scale_n_per_m: float = 0.0

    @classmethod
    def parse(cls, text: str | None, **options: object) -> Overlays:
        """Parse ``"joints,com,..."`` (``""`` or ``"none"``: nothing).

        Raises:
            InputError: For an unknown name; the message lists the valid ones.
        """
        names = [n.strip() for n in (text or "").split(",") if n.strip() and n.strip() != "none"]
        for name in names:
            if name not in OVERLAY_NAMES:
                raise InputError(f"overlay '{name}' does not exist; overlays are: {', '.join(OVERLAY_NAMES)}")
        return replace(cls(**options), **{n: True for n in names})

    @property
    def names(self) -> tuple[str, ...]:
        """The overlays switched on."""
        return tuple(n for n in OVERLAY_NAMES if getattr(self, n))


@dataclass
class OverlayGeometry:
    """Primitives in world metres, colours as linear RGBA.

    Attributes:
        spheres: (N, 4) centre and radius.
        sphere_colors: (N, 4).
        cylinders: (N, 7) start, end and radius.
        cylinder_colors: (N, 4).
        cones: (N, 7) base centre, tip and base radius.
        cone_colors: (N, 4).
        lines: (N, 2, 3) segments.
        line_colors: (N, 4).
    """

    spheres: list = field(default_factory=list)
    sphere_colors: list = field(default_factory=list)
    cylinders: list = field(default_factory=list)
    cylinder_colors: list = field(default_factory=list)
    cones: list = field(default_factory=list)
    cone_colors: list = field(default_factory=list)
    lines: list = field(default_factory=list)
    line_colors: list = field(default_factory=list)

    def sphere(self, centre: np.ndarray, radius: float, color: tuple) -> None:
        """Add a sphere."""
        self.spheres.append([*centre, radius])
        self.sphere_colors.append(color)

    def cylinder(self, a: np.ndarray, b: np.ndarray, radius: float, color: tuple) -> None:
        """Add a cylinder from ``a`` to ``b`` (skipped when degenerate)."""
        if np.linalg.norm(np.asarray(b) - np.asarray(a)) > 1e-9:
            self.cylinders.append([*a, *b, radius])
            self.cylinder_colors.append(color)

    def arrow(self, a: np.ndarray, b: np.ndarray, radius: float, color: tuple) -> None:
        """Add an arrow from ``a`` to ``b``: a shaft and a cone of 3x the radius."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            return
        head = min(0.3 * length, 8.0 * radius)
        base = b - (b - a) / length * head
        self.cylinder(a, base, radius, color)
        self.cones.append([*base, *b, 3.0 * radius])
        self.cone_colors.append(color)

    def line(self, a: np.ndarray, b: np.ndarray, color: tuple) -> None:
        """Add a line segment."""
        self.lines.append([a, b])
        self.line_colors.append(color)

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything as float32 arrays (empty ones shaped for their kind)."""
        widths = {"spheres": 4, "cylinders": 7, "cones": 7}
        out = {}
        for name, value in self.__dict__.items():
            if name == "lines":
                out[name] = np.array(value, dtype=np.float32).reshape(-1, 2, 3)
            elif name.endswith("colors"):
                out[name] = np.array(value, dtype=np.float32).reshape(-1, 4)
            else:
                out[name] = np.array(value, dtype=np.float32).reshape(-1, widths[name])
        return out


def _ground(p: np.ndarray, up: np.ndarray) -> np.ndarray:
    return p - (p @ up) * up


def _skeletons(geo: OverlayGeometry, scene: Scene, time: float, h: float) -> None:
    for track, pose in zip(scene.tracks, scene.pose_at(time), strict=True):
        p = pose.T_world_joint[:, :3, 3]
        for j, parent in enumerate(track.poses.parents):
            geo.sphere(p[j], 0.012 * h, COLORS["joint"])
            if parent >= 0:
                geo.cylinder(p[parent], p[j], 0.005 * h, COLORS["bone"])


def _com(geo: OverlayGeometry, scene: Scene, time: float, h: float) -> None:
    up = scene.up_vector
    for com in scene.center_of_mass(time):
        if com is None:
            continue
        ground = _ground(com, up)
        geo.sphere(com, 0.025 * h, COLORS["com"])
        geo.cylinder(ground, com, 0.003 * h, COLORS["com"])
        side = np.roll(up, 1) * 0.05 * h
        other = np.cross(up, side)
        geo.cylinder(ground - side, ground + side, 0.004 * h, COLORS["com"])
        geo.cylinder(ground - other, ground + other, 0.004 * h, COLORS["com"])


def _pins(geo: OverlayGeometry, scene: Scene, time: float, h: float, kind: str) -> None:
    up = scene.up_vector
    for track, pose in zip(scene.tracks, scene.pose_at(time), strict=True):
        for pin in track.poses.pins:
            if pin.kind != kind or not pin.start_time <= time <= pin.end_time:
                continue
            T = pose.T_world_joint[pin.joint]
            p = T[:3, :3] @ pin.point_m + T[:3, 3]
            if kind == "contact":
                g = _ground(p, up)
                geo.cylinder(g, g + 0.004 * h * up, 0.045 * h, COLORS["contact"])
                geo.sphere(p, 0.015 * h, COLORS["contact"])
                continue
            geo.sphere(p, 0.02 * h, COLORS["pin"])
            if np.isfinite(pin.p_world_target_m).all():
                geo.sphere(pin.p_world_target_m, 0.012 * h, COLORS["target"])
                geo.line(p, pin.p_world_target_m, COLORS["target"])


def _forces(geo: OverlayGeometry, scene: Scene, time: float, h: float) -> None:
    forces = scene.contact_forces
    if forces is None or len(forces.times) == 0:
        return
    f = int(np.argmin(np.abs(np.asarray(forces.times) - time)))
    scale = scene.overlays.force_scale_n_per_m
    if scale <= 0:
        masses = [t.poses.link_mass_kg.sum() for t in scene.tracks if t.poses.link_mass_kg is not None]
        scale = (sum(masses) if masses else 100.0) * STANDARD_GRAVITY / h
    for p, force in zip(forces.points_m[f], forces.forces_n[f], strict=True):
        if np.linalg.norm(force) > 1e-9:
            geo.arrow(p, p + force / scale, 0.006 * h, COLORS["force"])


def trail_times(time: float, window: float) -> np.ndarray:
    """Times of a trail: every time code over the window behind ``time``, and ``time`` itself."""
    start = time - window
    whole = np.arange(np.ceil(start), np.floor(time) + 1.0)
    return np.unique(np.concatenate([[start], whole, [time]]))


def _trails(geo: OverlayGeometry, scene: Scene, time: float) -> None:
    o = scene.overlays
    times = trail_times(time, o.trail_window)
    paths = np.stack([np.concatenate(scene.joint_positions(t)) for t in times])  # (T, all joints, 3)
    offsets = np.cumsum([0] + [len(t.names) for t in scene.tracks])
    chosen: list[int] = []
    for s, track in enumerate(scene.tracks):
        names = o.trail_joints or tuple(track.names[j] for j in scene.leaf_joints(s))
        chosen += [int(offsets[s]) + track.names.index(n) for n in names if n in track.names]
    for c, j in enumerate(chosen):
        rgb = TRAIL_COLORS[c % len(TRAIL_COLORS)]
        for k in range(len(times) - 1):
            age = (time - times[k]) / max(o.trail_window, 1e-9)
            geo.line(paths[k, j], paths[k + 1, j], (*rgb, float(1.0 - 0.85 * age)))


def ghost_times(scene: Scene, time: float) -> tuple[float, ...]:
    """Times at which ghosts are drawn (empty when ghosts are off)."""
    return tuple(time + dt for dt in scene.overlays.ghost_offsets) if scene.overlays.ghosts else ()


def build_overlays(scene: Scene, time: float) -> OverlayGeometry:
    """The overlay primitives of a scene at a time, per ``scene.overlays``."""
    o = scene.overlays
    geo = OverlayGeometry()
    if not scene.tracks:
        return geo
    h = scene.size_m()
    if o.joints:
        _skeletons(geo, scene, time, h)
    if o.com:
        _com(geo, scene, time, h)
    if o.pins:
        _pins(geo, scene, time, h, "pin")
    if o.contacts:
        _pins(geo, scene, time, h, "contact")
        _forces(geo, scene, time, h)
    if o.trails:
        _trails(geo, scene, time)
    return geo
