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

from modan_usd.errors import ModanError
from modan_usd_viewer import backdrop, edit_panels, gizmo_panel, panels, picking, plots, script, span_layers
from modan_usd_viewer.gizmo import GizmoController
from modan_usd_viewer.jobs import JobRunner, MotionOutcome, apply_outcome, interpolate_job, optimize_job
from modan_usd_viewer.state import Document, PinPriority, PoseDrag, ViewerState, advance_time, point_on_view_plane
from modan_usd_viewer.viewport import EditableScene, Viewport, local_transforms_of_q, skeleton_of

SIDE_WIDTH = 330
TIMELINE_HEIGHT = 92
FIXED_DT_S = 1.0 / 30.0
AUTOSAVE_S = 30.0


class App:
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
        for pin in doc.posing_pins():
            if pin.link not in self.stage_pin_names:
                self.stage_pin_names[pin.link] = pin.name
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

    # ------------------------------------------------------------------ autosave offered on start

    def restore_autosave(self) -> None:
        """Take the autosave's edits into the layer (unsaved until Save) and show them."""
        self.autosave_offer = False
        try:
            path = self.doc.restore_autosave()
        except ModanError as exc:
            self.state.status = f"could not restore the autosave: {exc}"
            return
        s = self.state
        s.start, s.end, s.fps = self.doc.start, self.doc.end, self.doc.fps
        s.time = min(max(s.time, s.start), s.end)
        self.live_q = None
        self._refresh()
        s.status = f"restored the unsaved edits of {path.name}; Save writes them into {self.doc.layer_path.name}"
        self.messages.append(f"restored the autosave {path}")

    def discard_autosave(self) -> None:
        """Delete the autosave and go on with the layer as saved."""
        self.autosave_offer = False
        try:
            path = self.doc.discard_autosave()
        except OSError as exc:
            self.state.status = f"could not delete the autosave: {exc.strerror or exc}"
            return
        self.state.status = f"discarded {path.name}"
        self.messages.append(f"discarded the autosave {path}")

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

    def begin_drag(self, link: str, camera: Any, x: float, y: float) -> None:
        """Grab a link at the mouse: start the IK drag (and a recording span while recording and playing)."""
        if self.doc.kin is None:
            return
        if self.jobs.busy:
            self.state.status = f"wait for {self.jobs.job.name} to finish"  # type: ignore[union-attr]
            return
        s, rec = self.state, self.doc.recording
        self.recording_drag = s.recording and s.playing
        if not self.recording_drag:
            s.playing = False
            s.time = rec.snap(s.time)
        q0 = self.doc.current_q(s.time)
        self.drag = PoseDrag(self.doc.kin, q0, link, s.pins, priorities=s.pin_priorities)
        self.drag_source = "mouse"
        w, h = self.viewport.size
        self.grab_m = point_on_view_plane(camera, w, h, x, y, self.drag.start_m)
        self.live_q = q0
        if self.recording_drag:
            rec.begin(label=link)
        s.status = f"dragging {link}" + (" (recording)" if self.recording_drag else "")

    def drag_to(self, offset_m: np.ndarray, *, moved: bool) -> None:
        """Mouse held: solve for the new target (every frame while recording, else when the mouse moved)."""
        assert self.drag is not None
        s, rec = self.state, self.doc.recording
        if self.recording_drag and s.playing:
            self.live_q = self.drag.solve_over(self.doc.base_q(s.time), offset_m)
            rec.add(s.time, self.live_q)
        elif moved and not self.recording_drag:
            self.live_q = self.drag.move(self.drag.start_m + offset_m)

    def end_drag(self) -> None:
        """Release: commit the recorded span (or the still pose) into the edit layer."""
        drag, rec = self.drag, self.doc.recording
        self.drag = None
        if drag is None:
            return
        if not self.recording_drag:
            rec.begin(label=drag.link)
            if self.live_q is not None:
                rec.add(self.state.time, self.live_q)
        span = rec.end()
        recorded = self.recording_drag
        self.live_q, self.recording_drag = None, False
        if span is None:
            self.state.status = "nothing recorded"
            return
        span_layers.commit(self.doc, span)
        self._refresh()
        first, last = span.times[0], span.times[-1]
        self.state.status = f"{drag.link}: {len(span.poses)} frame(s) {first:g}..{last:g} into the layer"
        if recorded and self.optimize_after_recording:
            self.run_span_optimize(len(rec.spans) - 1)

    def _refresh(self) -> None:
        self.keys = self.doc.key_times()
        self.plot_cache = None
        if self.doc.render_data is None:
            return
        self.doc.reread_render_data()
        overlays = self.scene.overlays
        self._build_scene()
        self.scene.overlays = overlays

    def undo(self) -> None:
        """Undo the last recorded span (its frames get the poses under it back)."""
        if self.jobs.busy:
            self.state.status = "busy: wait for the running job"
            return
        span = span_layers.undo(self.doc)
        if span is None:
            self.state.status = "nothing to undo"
            return
        self._refresh()
        self.state.status = f"undid {span.label} ({len(span.poses)} frames)"

    def redo(self) -> None:
        """Redo the last undone span."""
        if self.jobs.busy:
            self.state.status = "busy: wait for the running job"
            return
        span = span_layers.redo(self.doc)
        if span is None:
            self.state.status = "nothing to redo"
            return
        self._refresh()
        self.state.status = f"redid {span.label}"

    def mute_span(self, index: int = -1, muted: bool | None = None) -> None:
        """Mute (hide) or unmute a recorded span with USD layer muting (default: toggle the last span)."""
        if self.jobs.busy or self.drag is not None:
            self.state.status = "busy: wait for the running job or drag"
            return
        spans = self.doc.recording.spans
        if not spans:
            self.state.status = "no recorded span to mute"
            return
        i = index % len(spans) if -len(spans) <= index < len(spans) else index
        try:
            span = span_layers.set_muted(self.doc, i, (not spans[i].muted) if muted is None else muted)
        except IndexError as exc:
            self.state.status = str(exc)
            return
        self._refresh()
        self.state.status = f"span {i + 1} ({span.label}) {'muted' if span.muted else 'unmuted'}"

    def keep_spans(self) -> None:
        """Keep the recorded spans: merge the shown motion into the recording layer (no more undo)."""
        if self.jobs.busy or self.drag is not None:
            self.state.status = "busy: wait for the running job or drag"
            return
        kept, dropped = span_layers.keep(self.doc)
        self._refresh()
        self.state.status = (f"kept {kept} span(s) in the layer" + (f", dropped {dropped} muted/undone" if dropped
                                                                    else "")) if kept or dropped else "no spans"

    def set_pin_priority(self, link: str, level: object, importance: object) -> bool:
        """Set a pinned link's level and importance for the drag IK (a stage pin's also into the layer)."""
        from modan_usd.usd.pin_edit import check_priority

        try:
            if link not in self.state.pins:
                raise ModanError(f"'{link}' is not pinned; pinned: {', '.join(sorted(self.state.pins)) or 'none'}")
            lvl, imp = check_priority(level, importance)
            name = self.stage_pin_names.get(link)
            if name is not None:
                self.doc.set_pin_priority(name, lvl, imp)
        except ModanError as exc:
            self.state.status = f"refused: {exc}"
            return False
        self.state.pin_priorities[link] = PinPriority(lvl, imp)
        where = f" (pin {name} in the layer)" if name is not None else ""
        self.state.status = f"pin {link}: level {lvl}, importance {imp:g}{where}"
        return True

    def set_attribute(self, link: str, attr: str, value: Any) -> bool:
        """Write a link attribute into the edit layer (a refused value is said in the status line)."""
        try:
            self.doc.set_attribute(link, attr, value)
        except ModanError as exc:
            self.state.status = f"refused: {exc}"
            return False
        self.state.status = f"{link} {attr} = {value} (in the layer)"
        return True

    def revert_attribute(self, link: str, attr: str) -> bool:
        """Clear the edit layer's value of a link attribute (the weaker opinion shows)."""
        try:
            cleared = self.doc.revert_attribute(link, attr)
        except ModanError as exc:
            self.state.status = f"revert failed: {exc}"
            return False
        self.state.status = f"{link} {attr} reverted" if cleared else f"{link} {attr}: no override to revert"
        return cleared

    # ------------------------------------------------------------------ keys and motion jobs

    def add_key(self) -> None:
        """Key the shown pose at the current frame (written into the layer)."""
        if not self._motion_editable():
            return
        span_layers.keep(self.doc)  # a key is written into the recording layer: pending spans are kept first
        t = self.doc.add_key(self.state.time)
        self.state.time, self.state.playing = t, False
        self._refresh()
        self.state.status = f"key at {t:g}"

    def delete_key(self) -> None:
        """Unmark the key at the current frame."""
        if not self._motion_editable():
            return
        t = self.doc.delete_key(self.state.time)
        if t is None:
            self.state.status = f"no key at {self.doc.recording.snap(self.state.time):g}"
            return
        self._refresh()
        self.state.status = f"deleted the key at {t:g}"

    def grab_key(self) -> None:
        """Start moving the key at the current frame (:meth:`drop_key` puts it at the frame then shown)."""
        if not self._motion_editable():
            return
        t = self.doc.recording.snap(self.state.time)
        if not (self.keys.size and np.isclose(self.keys, t, atol=1e-6).any()):
            self.state.status = f"no key at {t:g} to move"
            return
        self.key_grab = t
        self.state.status = f"moving the key at {t:g}: scrub to its new frame and drop it (G), Esc cancels"

    def drop_key(self) -> None:
        """Put the grabbed key at the current frame."""
        if self.key_grab is None:
            return
        self.move_key(self.key_grab, self.state.time)
        self.key_grab = None

    def move_key(self, from_time: float, to_time: float) -> bool:
        """Move a key (sample and ``modan:keyTimes`` entry) into the layer; pending spans are kept first."""
        if not self._motion_editable():
            return False
        span_layers.keep(self.doc)
        try:
            t0, t1 = self.doc.move_key(from_time, to_time)
        except ModanError as exc:
            self.state.status = f"refused: {exc}"
            return False
        self.state.time, self.state.playing = t1, False
        self.live_q = None
        self._refresh()
        self.state.status = f"moved the key at {t0:g} to {t1:g}"
        return True

    def run_interpolate(self) -> None:
        """Interpolate the keys in the background (``modan interpolate``'s solver)."""
        self._start_job("interpolate", lambda: interpolate_job(self.doc.edit_stage, self.doc.character))

    def run_optimize(self) -> None:
        """Optimize the motion's dynamics in the background (``modan optimize``'s solver)."""
        self._start_job("optimize", lambda: optimize_job(self.doc.edit_stage, self.doc.character,
                                                         max_iter=self.optimize_iterations))

    def run_span_optimize(self, index: int = -1) -> None:
        """Optimize the dynamics over one recorded span (default: the last) in the background; playback goes on."""
        from modan_usd_viewer.span_optimize import span_optimize_job

        i = index + len(self.doc.recording.spans) if index < 0 else index
        self._start_job("optimize span", lambda: span_optimize_job(self.doc, i, max_iter=self.span_optimize_iterations),
                        pause=False)

    def _motion_editable(self) -> bool:
        if self.doc.kin is None:
            self.state.status = self.doc.problem or "no character"
            return False
        if self.jobs.busy or self.drag is not None:
            self.state.status = "busy: wait for the running job or drag"
            return False
        return True

    def _start_job(self, name: str, prepare: Any, *, pause: bool = True) -> None:
        if not self._motion_editable():
            return
        try:
            work = prepare()  # reads the stage here, on the main thread
        except ModanError as exc:
            self.job_report = f"{name}: {exc}"
            self.state.status = f"{name} refused: {exc}"
            return
        if pause:
            self.state.playing = False
        self.jobs.start(name, work)
        self.job_report = f"{name} running"
        self.state.status = f"{name} running in the background"

    def poll_jobs(self, *, wait_s: float = 0.0) -> None:
        """Take a finished job's result: write it into the layer, reload the motion, show the metrics."""
        if wait_s and self.jobs.busy:
            self.jobs.job.wait(wait_s)  # type: ignore[union-attr]
        job = self.jobs.poll()
        if job is None:
            return
        if not job.ok:
            self.job_report = f"{job.name} failed: {job.error} (the motion is unchanged)"
            self.state.status = self.job_report
            return
        outcome: MotionOutcome = job.result
        if outcome.kind == "optimize_span":
            self._take_span_outcome(job.name, outcome, job.elapsed_s)
            return
        if outcome.write:
            span_layers.keep(self.doc)  # the result replaces the whole motion: pending spans are kept first
        try:
            wrote = apply_outcome(self.doc.edit_stage, self.doc.kin, outcome)
        except ModanError as exc:
            self.job_report = f"{job.name}: could not write the result: {exc}"
            self.state.status = self.job_report
            return
        self.outcome = outcome
        if wrote:
            self.doc.dirty = True
            self.doc.reload_motion()
            self.live_q = None
            self._refresh()
        self.job_report = f"{outcome.message} ({job.elapsed_s:.1f} s)" + ("" if wrote else "; not written")
        self.state.status = f"{job.name}: {self.job_report}"

    def _take_span_outcome(self, name: str, outcome: MotionOutcome, elapsed_s: float) -> None:
        from modan_usd_viewer.span_optimize import apply_span_outcome

        self.outcome = outcome
        if apply_span_outcome(self.doc, outcome):
            self._refresh()
            self.job_report = f"{outcome.message} ({elapsed_s:.1f} s)"
        else:
            self.job_report = f"{outcome.message}; not written (the motion is unchanged)"
        self.state.status = f"{name}: {self.job_report}"

    def save(self) -> None:
        """Save the edit layer atomically; a read-only layer (or a failing save) asks for another path."""
        try:
            self.state.status = f"saved {self.doc.save()}"
        except Exception as exc:  # a read-only layer, a full disk: say so, keep the edits, offer another path
            self.state.status = f"save failed: {exc}"
            self.save_as_error = str(exc)
            if not self.save_as_path:
                from modan_usd_viewer.layer_access import suggest_path

                self.save_as_path = str(suggest_path(self.doc.layer_path))
            self.save_as_open = True

    def save_as(self, path: str) -> bool:
        """Save the edit layer to another path (the layer from now on); a bad path keeps the modal open."""
        self.save_as_path = str(path)
        try:
            written = self.doc.save_as(path)
        except (ModanError, OSError) as exc:
            self.save_as_error = str(exc)
            self.state.status = f"save failed: {exc}"
            return False
        self.save_as_open, self.save_as_error = False, ""
        self.state.status = f"saved {written} (the layer from now on)"
        return True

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
        panels.timeline_panel(self)
        panels.status_line(self)
        edit_panels.autosave_modal(self)
        edit_panels.save_as_modal(self)
        s.frame += 1
        if self.frames is not None and s.frame >= self.frames:
            hello_imgui.get_runner_params().app_shall_exit = True

    def before_exit(self) -> None:
        """Unsaved edits are never lost silently: write the autosave and say where it is."""
        if self.doc.dirty and self.doc.kin is not None:
            try:
                path = self.doc.autosave()
                self.messages.append(f"unsaved edits were written to {path}; save them with Save (Ctrl+S) "
                                     f"or copy that file over {self.doc.layer_path}")
            except Exception as exc:
                self.messages.append(f"unsaved edits could not be autosaved: {exc}")

    def _autosave_tick(self) -> None:
        now = time.monotonic()
        if self.doc.dirty and now - self._last_autosave >= AUTOSAVE_S and self.drag is None:
            self._last_autosave = now
            try:
                self.doc.autosave()
            except Exception as exc:
                self.state.status = f"autosave failed: {exc}"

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
