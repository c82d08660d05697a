"""``modan view``: the interactive window (imgui-bundle's immapp with moderngl in the same GL context).

:class:`App` wires the :class:`~modan_usd_viewer.state.Document` and
:class:`~modan_usd_viewer.state.ViewerState` to the panels of
:mod:`modan_usd_viewer.panels` and the :class:`~modan_usd_viewer.viewport.Viewport`.
``moderngl.create_context()`` runs in hello_imgui's ``post_init`` (the GL
context exists then); screenshots are read from the window framebuffer in
``before_swap`` (after which ``ctx.error`` is cleared, see DESIGN.md).
With ``frames`` set the app runs that many frames with a fixed time step and
no ini file, then writes the screenshot and exits (tests, headless checks).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import moderngl
import numpy as np
from imgui_bundle import hello_imgui, imgui, immapp

from modan_usd_viewer import backdrop, edit_panels, gizmo_panel, panels, picking, plots, script, timeline
from modan_usd_viewer.app_edit import EditActions
from modan_usd_viewer.app_motion import MotionActions
from modan_usd_viewer.app_saving import AUTOSAVE_S, SavingActions  # noqa: F401  (AUTOSAVE_S: the app's API)
from modan_usd_viewer.gizmo import GizmoController
from modan_usd_viewer.jobs import JobRunner, MotionOutcome
from modan_usd_viewer.state import Document, PinPriority, PoseDrag, ViewerState, advance_time
from modan_usd_viewer.viewport import EditableScene, Viewport, local_transforms_of_q, skeleton_of

SIDE_WIDTH = 330
TIMELINE_HEIGHT = 92
FIXED_DT_S = 1.0 / 30.0


class App(EditActions, MotionActions, SavingActions):
    """The running viewer.

    Args:
        doc: The document to edit.
        frames: Run this many frames, then exit (None: until the window closes).
        screenshot: PNG written from the last frame (with ``frames``).
        size: Window size, px.
        play: Start playing.
        script: Input events to replay (see :meth:`replay`).
        autosave: What to do with an autosave newer than the layer: ``"ask"`` (a modal offers it),
            ``"restore"`` or ``"discard"``.
    """

    def __init__(self, doc: Document, *, frames: int | None = None, screenshot: str | os.PathLike[str] | None = None,
                 size: tuple[int, int] = (1280, 720), play: bool = False,
                 script: list[dict[str, Any]] | None = None, autosave: str = "ask") -> None:
        self.doc = doc
        self.script = sorted(script or [], key=lambda e: int(e.get("at", 0)))
        self.view_origin = (0.0, 0.0)
        self._mouse = (0.0, 0.0)
        self.frames, self.size = frames, size
        self.screenshot = Path(screenshot) if screenshot else None
        self.state = ViewerState(time=doc.start, start=doc.start, end=doc.end, fps=doc.fps, playing=play)
        self.state.status = doc.problem or f"{doc.stage_path.name}: {len(doc.link_names)} links"
        self.ctx: Any = None
        self.viewport: Any = None
        self.drag: PoseDrag | None = None
        self.drag_source = "mouse"  # or "gizmo": who moves the drag's target
        self.grab_m = np.zeros(3)
        self.mouse_mode: str | None = None
        self.live_q: np.ndarray | None = None
        self._shown_q: np.ndarray | None = None
        self.recording_drag = False
        self.error: str | None = None
        self.messages: list[str] = []
        self.attr_pending: dict[tuple[str, str], Any] = {}
        self.jobs = JobRunner()
        self.outcome: MotionOutcome | None = None
        self.job_report = ""
        self.optimize_iterations = 100
        self.optimize_after_recording = False
        self.span_optimize_iterations = 30
        self.keys = doc.key_times()
        self.key_grab: float | None = None
        self.plot_cache: Any = None
        self.widget_rects: dict[str, tuple[float, float, float, float]] = {}
        self._last_autosave = time.monotonic()
        self.stage_pin_names: dict[str, str] = {}  # link -> ModanPin prim name, for the stage's own pins
        self.stage_pins: dict[str, Any] = {}  # link -> its StoredPin (the first one on the stage per link)
        for pin in doc.posing_pins():
            if pin.link not in self.stage_pin_names:
                self.stage_pin_names[pin.link] = pin.name
                self.stage_pins[pin.link] = pin
                self.state.pins.add(pin.link)
                self.state.pin_priorities[pin.link] = PinPriority(pin.level, pin.importance)
        self._build_scene()
        self.gizmo = GizmoController(self)
        self.save_as_open, self.save_as_error = False, ""
        self.save_as_path = ""
        if doc.read_only:
            from modan_usd_viewer.layer_access import suggest_path

            self.save_as_path = str(suggest_path(doc.layer_path))
            self.state.status = f"{doc.read_only}: Save will ask for another path"
        self.autosave_offer = False
        if doc.autosave_pending():
            if autosave == "restore":
                self.restore_autosave()
            elif autosave == "discard":
                self.discard_autosave()
            else:
                self.autosave_offer = True
                self.state.status = f"unsaved edits from an earlier session: {doc.autosave_path().name}"

    # ------------------------------------------------------------------ scene

    def _build_scene(self) -> None:
        if self.doc.render_data is None:
            from modan_usd.usd.render_io import read_stage_meta

            self.scene = EditableScene(read_stage_meta(self.doc.edit_stage), (), ())
            self.skeleton, self.joint_of_link, self._link_of_joint = -1, {}, {}
            return
        self.scene = EditableScene.from_render_data(self.doc.render_data)
        self.skeleton, self.joint_of_link, self._link_of_joint = -1, {}, {}
        if self.doc.kin is None:
            return
        try:
            self.skeleton, link_joint = skeleton_of(self.scene, tuple(lk.joint_path for lk in self.doc.character.links))
        except LookupError as exc:
            self.doc.problem, self.doc.kin = str(exc), None
            return
        self.link_joint = link_joint
        self.joint_of_link = {n: int(j) for n, j in zip(self.doc.link_names, link_joint, strict=True)}
        self._link_of_joint = {j: n for n, j in self.joint_of_link.items()}

    def link_of_id(self, link_id: int) -> str | None:
        """The link name of a picking id (None: background, props, or another skeleton)."""
        hit = picking.decode(link_id)
        if hit is None or hit[0] != self.skeleton:
            return None
        return self._link_of_joint.get(hit[1])

    def update_live_pose(self) -> None:
        """Show the dragged pose (if any) instead of the stage's."""
        if self.live_q is None or self.doc.kin is None:
            if self.scene.live is not None:
                self.scene.live = None
        elif self.live_q is not self._shown_q:
            self._shown_q = self.live_q
            self.scene.live = (self.skeleton, local_transforms_of_q(self.doc.kin, self.scene, self.skeleton,
                                                                    self.link_joint, self.live_q))

    def frame_all(self) -> None:
        """Fit the camera to the character over the whole range."""
        lo, hi = self.scene.bounds(np.array([self.doc.start, self.doc.end]))
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            lo, hi = -np.ones(3), np.ones(3)
        w, h = self.viewport.size if self.viewport is not None else self.size
        self.state.camera.up_axis = self.scene.up_axis
        self.state.camera.frame(lo, hi, w / max(h, 1))

    # ------------------------------------------------------------------ actions

    def toggle_play(self) -> None:
        """Play or pause (playing from the end restarts at the start)."""
        s = self.state
        if not s.playing and s.time >= s.end and not s.loop:
            s.time = s.start
        s.playing = not s.playing

    def _refresh(self) -> None:
        self.keys = self.doc.key_times()
        self.plot_cache = None
        if self.doc.render_data is None:
            return
        self.doc.reread_render_data()
        overlays = self.scene.overlays
        self._build_scene()
        self.scene.overlays = overlays

    # ------------------------------------------------------------------ scripted input

    def link_pixel(self, link: str) -> tuple[float, float]:
        """Window coordinates of a visible pixel of a link (see :func:`modan_usd_viewer.script.link_pixel`)."""
        return script.link_pixel(self, link)

    def replay(self) -> None:
        """Feed this frame's scripted events to ImGui's io (see :func:`modan_usd_viewer.script.replay`)."""
        script.replay(self)

    # ------------------------------------------------------------------ callbacks

    def post_init(self) -> None:
        """Make the moderngl context on hello_imgui's GL context."""
        self.ctx = moderngl.create_context()
        w, h = self.size
        self.viewport = Viewport(self.ctx, w - SIDE_WIDTH - 24, h - TIMELINE_HEIGHT - 24)
        self.frame_all()

    def gui(self) -> None:
        """One frame of every panel."""
        s = self.state
        if s.frame == 0:
            backdrop.make_windows_see_through()  # hello_imgui applies its theme after post_init
        dt = FIXED_DT_S if self.frames is not None else imgui.get_io().delta_time
        if s.playing:
            s.time, s.playing = advance_time(s.time, dt, s.fps, s.start, s.end, s.loop)
        last = self.frames is not None and s.frame + 1 >= self.frames
        self.poll_jobs(wait_s=300.0 if last else 0.0)  # test mode: the last frame waits for a running job
        panels.handle_keys(self)
        gizmo_panel.begin_frame()
        self._autosave_tick()
        avail = imgui.get_content_region_avail()
        view_w, view_h = avail.x - SIDE_WIDTH - 8, avail.y - TIMELINE_HEIGHT
        imgui.begin_child("viewport", imgui.ImVec2(view_w, view_h), imgui.ChildFlags_.none,
                          imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse)
        inner = imgui.get_content_region_avail()
        panels.viewport_panel(self, inner.x, inner.y)
        imgui.end_child()
        imgui.same_line()
        imgui.begin_child("side", imgui.ImVec2(SIDE_WIDTH, view_h))
        if imgui.collapsing_header("Recording", imgui.TreeNodeFlags_.default_open):
            panels.recording_panel(self)
        if imgui.collapsing_header("Pins", imgui.TreeNodeFlags_.default_open):
            edit_panels.pins_panel(self)
        if imgui.collapsing_header("Gizmo"):
            gizmo_panel.controls(self)
        if imgui.collapsing_header("Attributes", imgui.TreeNodeFlags_.default_open):
            panels.attribute_panel(self)
        if imgui.collapsing_header("Motion", imgui.TreeNodeFlags_.default_open):
            panels.motion_panel(self)
        if imgui.collapsing_header("Plots", imgui.TreeNodeFlags_.default_open):
            plots.plot_panel(self)
        imgui.end_child()
        timeline.timeline_panel(self)
        panels.status_line(self)
        edit_panels.autosave_modal(self)
        edit_panels.save_as_modal(self)
        s.frame += 1
        if self.frames is not None and s.frame >= self.frames:
            hello_imgui.get_runner_params().app_shall_exit = True

    def before_swap(self) -> None:
        """Write the screenshot of the last frame."""
        if self.screenshot is None or self.frames is None or self.state.frame < self.frames:
            return
        try:
            from modan_usd_viewer.images import write_image

            _, _, w, h = self.ctx.screen.viewport
            data = self.ctx.screen.read(viewport=(0, 0, w, h), components=3)
            pixels = np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()
            write_image(self.screenshot, pixels)
        except Exception as exc:  # reported as the command's error after the window closes
            self.error = f"could not write the screenshot '{self.screenshot}': {exc}"
        finally:
            _ = self.ctx.error  # reading the window framebuffer leaves GL_INVALID_OPERATION set
        self.screenshot = None

    def _pre_new_frame(self) -> None:
        try:
            self.replay()
        except Exception as exc:  # a bad script ends the run with its message
            self.error = f"--script: {exc}"
            self.script = []
            hello_imgui.get_runner_params().app_shall_exit = True

    def run(self) -> None:
        """Open the window and run until closed (or ``frames`` frames)."""
        rp = hello_imgui.RunnerParams()
        rp.app_window_params.window_title = f"modan view - {self.doc.stage_path.name}"
        rp.app_window_params.window_geometry.size = self.size
        rp.app_window_params.restore_previous_geometry = False
        rp.imgui_window_params.default_imgui_window_type = (
            hello_imgui.DefaultImGuiWindowType.provide_full_screen_window)
        rp.ini_disable = True
        rp.fps_idling.enable_idling = False
        rp.renderer_backend_options.open_gl_options.anti_aliasing_samples = 0
        rp.callbacks.post_init = self.post_init
        rp.callbacks.show_gui = self.gui
        rp.callbacks.before_swap = self.before_swap
        rp.callbacks.custom_background = backdrop.clear
        rp.callbacks.before_exit = self.before_exit
        if self.script:
            rp.callbacks.pre_new_frame = self._pre_new_frame
        immapp.run(rp, immapp.AddOnsParams(with_implot=True))


def run(stage: str | os.PathLike[str], *, layer: str | os.PathLike[str] | None = None, frames: int | None = None,
        screenshot: str | os.PathLike[str] | None = None, size: tuple[int, int] = (1280, 720),
        play: bool = False, script: list[dict[str, Any]] | None = None, autosave: str = "ask") -> App:
    """Open the viewer on a stage (what ``modan view`` does) and return the app after the window closes."""
    app = App(Document(stage, layer), frames=frames, screenshot=screenshot, size=size, play=play, script=script,
              autosave=autosave)
    app.run()
    return app
