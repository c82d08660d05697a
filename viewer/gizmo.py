"""The gizmo's logic without a window: ImGuizmo's matrices, targets from them, exact targets, the gizmo drag.

ImGuizmo (``imgui_bundle.imguizmo``) takes OpenGL-style column-major
matrices: :func:`column_major` / :func:`from_column_major` convert the
viewer's row-major numpy ones. :class:`GizmoController` turns the gizmo
(or a typed target) into the same drag IK as the mouse: a
:class:`~modan_usd_viewer.drag.PoseDrag` of the selected link, position
only (translate) or position and orientation (rotate), pins held at their
priorities; on release the pose is written at the current frame like a
mouse drag (one undoable span).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd_viewer.drag import PoseDrag

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

MODES = ("off", "translate", "rotate")
EXACT_MOVES = 12
"""Solver calls (of at most 20 iterations each) for a typed target, stopping once it holds within 1e-5 m."""


def column_major(M: np.ndarray) -> list[float]:
    """The 16 values of a 4x4 matrix, column by column (OpenGL's order, ImGuizmo's ``Matrix16``)."""
    return [float(v) for v in np.asarray(M, dtype=float).T.reshape(-1)]


def from_column_major(values: Any) -> np.ndarray:
    """Inverse of :func:`column_major`."""
    return np.asarray(list(values), dtype=float).reshape(4, 4).T


def target_of(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and orthonormal rotation (3, 3) of a gizmo matrix (scale and shear dropped)."""
    M = np.asarray(M, dtype=float)
    U, _, Vt = np.linalg.svd(M[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return M[:3, 3].copy(), R


def placement(p_m: np.ndarray, R: np.ndarray) -> np.ndarray:
    """A 4x4 rigid transform from a position and a rotation."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p_m
    return T


def euler_xyz_deg(R: np.ndarray) -> np.ndarray:
    """Extrinsic x-y-z angles of a rotation, degrees (the exact-target fields)."""
    return Rotation.from_matrix(R).as_euler("xyz", degrees=True)


def rotation_of_euler_deg(angles_deg: Any) -> np.ndarray:
    """Inverse of :func:`euler_xyz_deg`."""
    return Rotation.from_euler("xyz", np.asarray(angles_deg, dtype=float), degrees=True).as_matrix()


class GizmoController:
    """The gizmo on the selected link, and typed targets, feeding the app's drag IK.

    Attributes:
        mode: ``"off"``, ``"translate"`` or ``"rotate"``.
        matrix: (4, 4) the gizmo's placement while it is held (the drag's target), else None.
        snap: Whether the gizmo moves in steps (ImGuizmo's snap): ``snap_m`` along each axis when
            translating, ``snap_deg`` about the axis when rotating.
    """

    def __init__(self, app: App) -> None:
        self.app = app
        self.mode = "off"
        self.matrix: np.ndarray | None = None
        self.snap = False
        self.snap_m = 0.01
        self.snap_deg = 15.0

    def snap_step(self) -> list[float] | None:
        """ImGuizmo's snap values for the current mode (m per axis, or degrees), or None when not snapping."""
        if not self.snap or self.mode == "off":
            return None
        step = self.snap_m if self.mode == "translate" else self.snap_deg
        return [float(step)] * 3

    def set_snap(self, on: bool, step_m: float | None = None, step_deg: float | None = None) -> bool:
        """Switch snapping and set its steps (each a finite number > 0, else refused in the status line)."""
        for value, what in ((step_m, "translate step (m)"), (step_deg, "rotate step (deg)")):
            if value is not None and not (np.isfinite(value) and value > 0.0):
                self.app.state.status = f"refused: snap {what} must be a number > 0, not {value!r}"
                return False
        self.snap = bool(on)
        self.snap_m = self.snap_m if step_m is None else float(step_m)
        self.snap_deg = self.snap_deg if step_deg is None else float(step_deg)
        self.app.state.status = (f"gizmo snap {self.snap_m:g} m / {self.snap_deg:g} deg" if self.snap
                                 else "gizmo snap off")
        return True

    def set_mode(self, mode: str) -> None:
        """Choose the gizmo's mode.

        Raises:
            ValueError: Not one of :data:`MODES`.
        """
        if mode not in MODES:
            raise ValueError(f"gizmo mode '{mode}'; valid: {', '.join(MODES)}")
        self.mode = mode

    def handle_px(self, axis: str, along_px: float = 0.0) -> tuple[float, float]:
        """Window pixel on a translate handle of the gizmo: ``along_px`` along the axis from 60% of its length.

        For scripts (``{"mouse_to_gizmo": "x"}``); the axis length follows the gizmo's clip-space size.
        """
        from modan_usd_viewer.camera import project

        app = self.app
        w, h = app.viewport.size
        cam = app.state.camera.camera(w / h).conformed(w / h)
        T = self.matrix if self.matrix is not None else self.link_placement(str(app.state.selection))
        ends = project(cam, np.stack([T[:3, 3], T[:3, 3] + 0.01 * np.eye(3)["xyz".index(axis)]]), w, h)[:, :2]
        direction = (ends[1] - ends[0]) / max(float(np.linalg.norm(ends[1] - ends[0])), 1e-9)
        px = ends[0] + direction * (0.6 * self.axis_length_px(h) + along_px)
        return app.view_origin[0] + float(px[0]), app.view_origin[1] + float(px[1])

    def direction_px(self, axis: str) -> np.ndarray:
        """(2,) unit screen direction of a world axis at the gizmo."""
        x0, y0 = self.handle_px(axis, 0.0)
        x1, y1 = self.handle_px(axis, 1.0)
        return np.array([x1 - x0, y1 - y0])

    @staticmethod
    def axis_length_px(height_px: int, size_clip: float = 0.2) -> float:
        """About how long a gizmo axis is on screen, px (ImGuizmo scales it to ``size_clip`` in clip space)."""
        return 0.5 * size_clip * height_px

    def cycle(self) -> None:
        """Off -> translate -> rotate -> off (the ``T`` key)."""
        self.mode = MODES[(MODES.index(self.mode) + 1) % len(MODES)]
        self.app.state.status = f"gizmo: {self.mode}"

    def link_placement(self, link: str) -> np.ndarray:
        """(4, 4) the link's world placement in the pose shown now."""
        from modan_usd.character.pinocchio_model import link_placements

        app = self.app
        q = app.live_q if app.live_q is not None else app.doc.current_q(app.state.time)
        return link_placements(app.doc.kin, q)[app.doc.link_names.index(link)]

    def begin(self, link: str) -> bool:
        """Grab the link with the gizmo: a still-frame drag (pauses playback), orientation driven in rotate mode."""
        app = self.app
        if app.doc.kin is None or app.drag is not None:
            return False
        if app.jobs.busy:
            app.state.status = f"wait for {app.jobs.job.name} to finish"  # type: ignore[union-attr]
            return False
        s = app.state
        s.playing = False
        s.time = app.doc.recording.snap(s.time)
        q0 = app.doc.current_q(s.time)
        app.drag = PoseDrag(app.doc.kin, q0, link, s.pins, priorities=s.pin_priorities, orient=self.mode == "rotate",
                            stored=app.stage_pins, time=s.time)
        app.drag_source = "gizmo"
        app.recording_drag = False
        app.live_q = q0
        self.matrix = placement(app.drag.start_m, app.drag.start_R)
        s.status = f"gizmo {self.mode} of {link}"
        return True

    def move(self, M: np.ndarray) -> np.ndarray:
        """The gizmo moved: solve for its placement; returns the new pose."""
        app = self.app
        assert app.drag is not None
        self.matrix = np.asarray(M, dtype=float)
        p, R = target_of(self.matrix)
        app.live_q = app.drag.move(p, R)
        return app.live_q

    def end(self) -> None:
        """The gizmo released: the pose goes into the layer like a mouse drag's."""
        self.matrix = None
        self.app.end_drag()

    def move_link_to(self, link: str, p_m: Any, rotation_deg: Any = None) -> bool:
        """Exact target: drag ``link`` to ``p_m`` (and the orientation ``rotation_deg``, x-y-z degrees), then commit.

        Returns:
            Whether the drag ran (refused while busy or without a character).
        """
        app = self.app
        try:
            p = np.asarray(p_m, dtype=float).reshape(3)
            R = None if rotation_deg is None else rotation_of_euler_deg(np.asarray(rotation_deg).reshape(3))
        except (TypeError, ValueError):
            app.state.status = f"refused: a target is three numbers (m) and a rotation three angles (deg), not {p_m!r}"
            return False
        if not np.isfinite(p).all() or (R is not None and not np.isfinite(R).all()):
            app.state.status = "refused: the target must be finite"
            return False
        if link not in app.doc.link_names:
            app.state.status = f"refused: no link '{link}'"
            return False
        mode = self.mode
        self.mode = "rotate" if R is not None else "translate"
        try:
            if not self.begin(link):
                return False
            target = placement(p, R if R is not None else app.drag.start_R)  # type: ignore[union-attr]
            for _ in range(EXACT_MOVES):
                self.move(target)
                if np.linalg.norm(self.link_placement(link)[:3, 3] - p) < 1e-5:
                    break
            error_m = float(np.linalg.norm(self.link_placement(link)[:3, 3] - p))
            self.end()
        finally:
            self.mode = mode
        app.state.status += f" (target {error_m * 1000:.2f} mm away)"
        return True
