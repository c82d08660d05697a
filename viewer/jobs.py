"""Background jobs without a window: a tiny runner with progress and a result, and the motion solvers as jobs.

:class:`JobRunner` runs one :class:`Job` at a time in a daemon thread; the
window polls it every frame (:meth:`JobRunner.poll`) and stays responsive.
The motion jobs split the work so USD is only touched on the main thread:

1. :func:`interpolate_job` / :func:`optimize_job` read what the solver needs
   from the edit stage (keys, samples, contact intervals) on the calling
   (main) thread and return the work function;
2. the work function runs the solver in the thread on its own kinematic
   model (``build_model(character)``: no Pinocchio data is shared with the
   window) and returns a :class:`MotionOutcome`;
3. :func:`apply_outcome` writes the outcome into the edit layer on the main
   thread (``write_poses`` and, after an optimization, ``write_results``).

A failing job keeps its message in :attr:`Job.error` and writes nothing.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modan_usd.errors import InputError, ModanError


class JobCancelledError(Exception):
    """Raised inside a job's work by :meth:`Job.report` after :meth:`Job.cancel`."""


@dataclass
class Job:
    """One background task.

    Attributes:
        name: What runs (``"interpolate"``, ``"optimize"``...).
        progress: Fraction done, 0..1 (as reported by the work).
        message: The last progress text.
        result: The work's return value once done.
        error: One-line failure text (None: none).
        done: The work has returned or raised.
        started: ``time.monotonic()`` at the start.
        elapsed_s: Run time once done.
    """

    name: str
    progress: float = 0.0
    message: str = ""
    result: Any = None
    error: str | None = None
    done: bool = False
    started: float = field(default_factory=time.monotonic)
    elapsed_s: float = 0.0
    _cancel: threading.Event = field(default_factory=threading.Event, repr=False)
    _finished: threading.Event = field(default_factory=threading.Event, repr=False)

    def report(self, fraction: float, message: str = "") -> None:
        """Called by the work: progress so far (raises :class:`JobCancelledError` after a cancel)."""
        self.progress = float(min(max(fraction, 0.0), 1.0))
        if message:
            self.message = message
        if self._cancel.is_set():
            raise JobCancelledError(f"{self.name} cancelled")

    def cancel(self) -> None:
        """Ask the work to stop at its next :meth:`report`."""
        self._cancel.set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until done (tests, the deterministic mode); returns whether it finished."""
        return self._finished.wait(timeout_s)

    @property
    def ok(self) -> bool:
        """Done without an error."""
        return self.done and self.error is None


class JobRunner:
    """Runs one job at a time in a daemon thread; the window polls it."""

    def __init__(self) -> None:
        self.job: Job | None = None
        self._delivered = True

    @property
    def busy(self) -> bool:
        """A job is running."""
        return self.job is not None and not self.job.done

    def start(self, name: str, work: Callable[[Job], Any]) -> Job:
        """Start ``work(job)`` in the background and return at once.

        Raises:
            RuntimeError: While another job runs.
        """
        if self.busy:
            raise RuntimeError(f"'{self.job.name}' is still running")  # type: ignore[union-attr]
        job = Job(name)
        self.job, self._delivered = job, False

        def run() -> None:
            try:
                job.result = work(job)
                job.progress = 1.0
            except JobCancelledError as exc:
                job.error = str(exc)
            except ModanError as exc:
                job.error = str(exc)
            except Exception as exc:  # a bug: keep the last frame of the traceback in the message
                where = traceback.extract_tb(exc.__traceback__)[-1]
                job.error = f"{type(exc).__name__}: {exc} ({where.filename.rsplit('/', 1)[-1]}:{where.lineno})"
            finally:
                job.elapsed_s = time.monotonic() - job.started
                job.done = True
                job._finished.set()

        threading.Thread(target=run, name=f"modan-view-{name}", daemon=True).start()
        return job

    def poll(self) -> Job | None:
        """The job that has just finished (each finished job is returned once), else None."""
        if self.job is not None and self.job.done and not self._delivered:
            self._delivered = True
            return self.job
        return None


# --------------------------------------------------------------------------- motion jobs


@dataclass
class MotionOutcome:
    """What a motion job produced (written by :func:`apply_outcome` on the main thread).

    Attributes:
        kind: ``"interpolate"`` or ``"optimize"``.
        time_codes: (F,) time codes of the frames.
        Q: (F, nq) configurations.
        message: One line about the run.
        metrics_before: Metrics of the input motion (optimize), else empty.
        metrics_after: Metrics of the produced motion.
        result: The :class:`~modan_usd.solvers.motion.OptimizeResult` (optimize), else None.
        write: Whether the motion should be written (False after a diverged optimization).
        span_index: The recorded span optimized (``"optimize_span"``), else None.
    """

    kind: str
    time_codes: np.ndarray
    Q: np.ndarray
    message: str
    metrics_before: dict[str, Any] = field(default_factory=dict)
    metrics_after: dict[str, Any] = field(default_factory=dict)
    result: Any = None
    write: bool = True
    span_index: int | None = None


def interpolate_job(stage: Any, character: Any, *, method: str = "linear",
                    fps: float | None = None) -> Callable[[Job], MotionOutcome]:
    """Read the keys now (main thread); the returned work interpolates through the IK (``modan interpolate``).

    Raises:
        StageError: Fewer than two keys.
    """
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.usd.motion_stage import read_keys, time_codes_per_second

    kin_main = build_model(character)
    key_codes, Qk = read_keys(stage, kin_main)
    tcps = time_codes_per_second(stage)
    rate = fps or tcps

    def work(job: Job) -> MotionOutcome:
        from modan_usd.solvers.motion import Keyframes, compute_metrics, interpolate_dynamic

        kin = build_model(character)
        keys = Keyframes(key_codes / tcps, Qk)
        job.report(0.05, f"interpolating {len(key_codes)} keys")
        motion, _ = interpolate_dynamic(kin, keys, rate, method, contacts=None)
        job.report(0.9, "measuring")
        metrics = compute_metrics(kin, motion, None, reference=keys).as_dict()
        return MotionOutcome("interpolate", motion.times_s * tcps, motion.Q,
                             f"interpolated {motion.n_frames} frames between {len(key_codes)} keys", {}, metrics)

    return work


def optimize_job(stage: Any, character: Any, *, max_iter: int = 100, relaxation: float | None = None,
                 tolerance: float | None = None) -> Callable[[Job], MotionOutcome]:
    """Read the motion and contacts now (main thread); the returned work runs ``modan optimize``'s solver.

    Raises:
        StageError / InputError: Too few samples, uneven spacing, bad options.
    """
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.motion import Motion, OptimizeOptions
    from modan_usd.solvers.motion.options import check_options
    from modan_usd.usd.motion_stage import check_uniform, contact_intervals_s, read_samples, time_codes_per_second

    if max_iter < 1:
        raise InputError(f"max_iter {max_iter} must be >= 1")
    kin_main = build_model(character)
    tcps = time_codes_per_second(stage)
    codes, Q, is_key = read_samples(stage, kin_main)
    step = check_uniform(codes)
    intervals = contact_intervals_s(stage)
    options = OptimizeOptions(relaxation=relaxation, epsilon=tolerance, max_iter=max_iter, keys="keep")
    check_options(kin_main, Motion(codes / tcps, Q, is_key, tcps / step), options)  # bad settings fail now

    def work(job: Job) -> MotionOutcome:
        motion = Motion(codes / tcps, Q, is_key, tcps / step)
        result, before, after, write = run_optimize(job, character, motion, intervals, options, "", keys_reference=True)
        return MotionOutcome("optimize", motion.times_s * tcps, result.motion.Q, result.message, before, after,
                             result, write=write)

    return work


def run_optimize(job: Job, character: Any, motion: Any, intervals: Any, options: Any, what: str, *,
                 keys_reference: bool) -> tuple[Any, dict, dict, bool]:
    """``modan optimize``'s solver on ``motion`` inside a job (worker thread), with progress and metrics.

    Args:
        job: The running job (progress goes to it).
        character: The character (its own kinematic model is built here, for this thread).
        motion: The :class:`~modan_usd.solvers.motion.Motion` to optimize.
        intervals: The stage's contact intervals (``None``: detected at the keys).
        options: Checked :class:`~modan_usd.solvers.motion.OptimizeOptions`.
        what: Prefix of the progress messages (e.g. ``"span 2: "``).
        keys_reference: Measure the key deviation against the motion's keys.

    Returns:
        ``(result, metrics_before, metrics_after, write)``; ``write`` is false for a diverged run.
    """
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.motion import (
        OptimizeStatus,
        compute_metrics,
        foot_contact_points,
        optimize_motion,
        schedule_from_intervals,
    )

    kin = build_model(character)
    contacts = schedule_from_intervals(foot_contact_points(kin), motion.times_s, intervals) if intervals else None
    keys = motion.keyframes() if keys_reference and motion.key_mask.sum() >= 2 else None
    job.report(0.0, f"{what}measuring the input")
    before = compute_metrics(kin, motion, contacts, reference=keys).as_dict()
    passes = [0]
    max_iter = options.max_iter

    def progress(record: Any) -> None:
        passes[0] += 1
        job.report(passes[0] / max_iter, f"{what}pass {passes[0]}/{max_iter}")

    result = optimize_motion(kin, motion, contacts, options, progress=progress)
    after = compute_metrics(kin, result.motion, result.contacts, reference=keys).as_dict()
    diverged = result.status is OptimizeStatus.DIVERGED or not np.isfinite(result.motion.Q).all()
    return result, before, after, not diverged


def apply_outcome(stage: Any, kin: Any, outcome: MotionOutcome) -> bool:
    """Write a motion job's outcome into the stage's edit target (main thread). Returns whether it wrote."""
    from modan_usd.usd.motion_stage import write_results
    from modan_usd.usd.pose_io import write_poses

    if not outcome.write:
        return False
    anim = write_poses(stage, kin, outcome.time_codes, outcome.Q)
    result = outcome.result
    if result is not None:
        write_results(stage, anim, outcome.time_codes, result.tau_Nm, result.contact_forces_N,
                      result.contacts.active, result.root_residual, [p.name for p in result.contacts.points])
    return True
