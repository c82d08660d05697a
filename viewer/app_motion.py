"""The viewer's key and motion-job actions (a mixin of :class:`~modan_usd_viewer.app.App`), no window needed.

Keys are added, deleted and moved in the layer (pending recorded spans are
kept first, since the motion is rewritten); Interpolate, Optimize and the
optimize-after-recording of a span run as background jobs
(:mod:`modan_usd_viewer.jobs`), whose results are taken on the main thread
by :meth:`MotionActions.poll_jobs`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modan_usd.errors import ModanError
from modan_usd_viewer import span_layers
from modan_usd_viewer.jobs import MotionOutcome, apply_outcome, interpolate_job, optimize_job


class MotionActions:
    """Keys and motion jobs; mixed into the app (uses its ``doc``, ``state``, ``jobs``, ``keys``...)."""

    doc: Any
    state: Any
    jobs: Any
    keys: np.ndarray
    drag: Any
    live_q: Any
    outcome: Any
    job_report: str
    key_grab: float | None
    optimize_iterations: int
    span_optimize_iterations: int

    def _refresh(self) -> None:  # provided by the app
        raise NotImplementedError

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
        self._start_job(
            "optimize", lambda: optimize_job(self.doc.edit_stage, self.doc.character, max_iter=self.optimize_iterations)
        )

    def run_span_optimize(self, index: int = -1) -> None:
        """Optimize the dynamics over one recorded span (default: the last) in the background; playback goes on."""
        from modan_usd_viewer.span_optimize import span_optimize_job

        i = index + len(self.doc.recording.spans) if index < 0 else index
        self._start_job(
            "optimize span", lambda: span_optimize_job(self.doc, i, max_iter=self.span_optimize_iterations), pause=False
        )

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
