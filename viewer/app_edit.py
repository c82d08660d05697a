"""The viewer's editing actions (a mixin of :class:`~modan_usd_viewer.app.App`), no window needed.

The mouse drag (grab, move, release into a recorded span), undo, redo,
mute and keep of recorded spans (their USD layers: :mod:`span_layers`),
pin priorities and link attributes; each says what it did (or why not) in
the status line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modan_usd.errors import ModanError
from modan_usd_viewer import span_layers
from modan_usd_viewer.drag import PinPriority, PoseDrag
from modan_usd_viewer.state import point_on_view_plane


class EditActions:
    """Drags, spans, pins and attributes; mixed into the app (uses its ``doc``, ``state``, ``viewport``...)."""

    doc: Any
    state: Any
    jobs: Any
    viewport: Any
    drag: PoseDrag | None
    drag_source: str
    grab_m: np.ndarray
    live_q: np.ndarray | None
    recording_drag: bool
    optimize_after_recording: bool
    stage_pin_names: dict[str, str]
    stage_pins: dict[str, Any]
    run_span_optimize: Any  # the motion actions' method

    def _refresh(self) -> None:  # provided by the app
        raise NotImplementedError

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
        self.drag = PoseDrag(self.doc.kin, q0, link, s.pins, priorities=s.pin_priorities, stored=self.stage_pins,
                             time=s.time)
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
            self.live_q = self.drag.solve_over(self.doc.base_q(s.time), offset_m, s.time)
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
        self.state.status = (
            (f"kept {kept} span(s) in the layer" + (f", dropped {dropped} muted/undone" if dropped else ""))
            if kept or dropped
            else "no spans"
        )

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

    def keep_pin(self, link: str) -> bool:
        """Write a viewer pin into the layer as a stage pin (``ModanPin``), so that later tools and sessions see it."""
        try:
            if link not in self.state.pins:
                raise ModanError(f"'{link}' is not pinned; pinned: {', '.join(sorted(self.state.pins)) or 'none'}")
            if link in self.stage_pins:
                raise ModanError(f"'{link}' already has a stage pin ({self.stage_pins[link].name})")
            prio = self.state.pin_priorities.get(link, PinPriority())
            pin = self.doc.add_stage_pin(link, prio.level, prio.importance)
        except ModanError as exc:
            self.state.status = f"refused: {exc}"
            return False
        self.stage_pins[link] = pin
        self.stage_pin_names[link] = pin.name
        self.state.status = f"pin {link} kept in the layer as {pin.name}"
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
