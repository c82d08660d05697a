"""Optimize after recording, without a window: the motion optimizer over one recorded span, in the background.

With *Optimize after recording* on, a span recorded while playing is
followed by ``modan optimize``'s solver (``optimize_motion``) over a window
of frames around it (the span plus :data:`PAD_FRAMES` on each side, clipped
to the range), as a :class:`~modan_usd_viewer.jobs.Job`:

1. :func:`span_optimize_job` (main thread) reads the shown motion of the
   window from the recording session, the stage's contact intervals and the
   keys, and checks the options; the window's first and last frames are held
   as keys so the optimized frames join the rest of the motion;
2. the work (thread) optimizes on its own kinematic model;
3. :func:`apply_span_outcome` (main thread) puts the optimized poses into the
   span (so undo, redo and mute treat them as the span's own) and rewrites
   its layer. The base layer is never written; a failed or diverged
   optimization changes nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from modan_usd.errors import InputError
from modan_usd_viewer.jobs import Job, MotionOutcome, run_optimize

if TYPE_CHECKING:
    from modan_usd_viewer.state import Document

PAD_FRAMES = 3
"""Frames optimized on each side of a span (so the edit blends into the motion)."""


def span_window(doc: Document, index: int) -> np.ndarray:
    """Indices into ``doc.frames`` of the frames optimized for span ``index`` (span plus padding)."""
    span = doc.recording.spans[index]
    first, last = doc.frame_index(span.times[0]), doc.frame_index(span.times[-1])
    return np.arange(max(0, first - PAD_FRAMES), min(len(doc.frames) - 1, last + PAD_FRAMES) + 1)


def span_optimize_job(doc: Document, index: int, *, max_iter: int = 30) -> Callable[[Job], MotionOutcome]:
    """Read what the optimizer needs for span ``index`` now (main thread); the returned work optimizes it.

    Raises:
        InputError: No such span, a window under 3 frames, or bad options.
    """
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.motion import Motion, OptimizeOptions
    from modan_usd.solvers.motion.options import check_options
    from modan_usd.usd.motion_stage import contact_intervals_s, time_codes_per_second

    spans = doc.recording.spans
    if not 0 <= index < len(spans):
        raise InputError(f"no recorded span {index}; there are {len(spans)}")
    if max_iter < 1:
        raise InputError(f"max_iter {max_iter} must be >= 1")
    window = span_window(doc, index)
    if window.size < 3:
        raise InputError(f"the span covers {window.size} frame(s) with its margin; optimizing needs at least 3")
    codes = doc.frames[window].copy()
    Q = doc.recording.merged()[1][window]
    keys = doc.key_times()
    is_key = np.isin(codes, keys) | (np.arange(window.size) == 0) | (np.arange(window.size) == window.size - 1)
    tcps = time_codes_per_second(doc.edit_stage)
    intervals = contact_intervals_s(doc.edit_stage)
    options = OptimizeOptions(max_iter=max_iter, keys="keep")
    character = doc.character
    check_options(build_model(character), Motion(codes / tcps, Q, is_key, tcps), options)
    label = spans[index].label

    def work(job: Job) -> MotionOutcome:
        motion = Motion(codes / tcps, Q, is_key, tcps)
        result, before, after, write = run_optimize(job, character, motion, intervals, options, f"span {index + 1}: ",
                                                    keys_reference=False)
        message = f"span {index + 1} ({label}) frames {codes[0]:g}..{codes[-1]:g}: {result.message}"
        return MotionOutcome("optimize_span", codes, result.motion.Q, message, before, after, None, write=write,
                             span_index=index)

    return work


def apply_span_outcome(doc: Document, outcome: MotionOutcome) -> bool:
    """Put an optimized window into its span and rewrite the span's layer (main thread).

    Returns:
        Whether anything changed (False: diverged, or the span is gone).
    """
    from modan_usd_viewer import span_layers

    index = outcome.span_index
    if not outcome.write or index is None or not 0 <= index < len(doc.recording.spans):
        return False
    span = doc.recording.spans[index]
    for t, q in zip(outcome.time_codes, outcome.Q, strict=True):
        span.poses[float(t)] = np.asarray(q, dtype=float).copy()
    span.poses = dict(sorted(span.poses.items()))
    span_layers.rewrite(doc, index)
    doc.dirty = True
    return True
