"""Real-time recording (paper 5.4) without a window: drag edits at playback times, as spans over a base motion.

While Record is on and the animation plays, every drawn frame during a drag
gives one ``(time, q)`` sample; the sample goes to the whole frame nearest
the playback time (so a span holds at most one pose per frame and replays
exactly). A drag from press to release is one :class:`Span`. The shown
motion at a frame is the latest span that covers it, else the base motion;
undo drops the last span (redo restores it). :func:`write_times` authors
the resulting poses into the edit (recording) layer with
``modan_usd.usd.pose_io.write_poses``, which keeps every other sample, so
the base layer is never touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


def nearest_frame_index(frames: np.ndarray, time: float) -> int:
    """Index of the frame nearest ``time`` (a tie goes to the earlier frame); every snap uses this."""
    return int(np.argmin(np.abs(np.asarray(frames) - time)))


@dataclass
class Span:
    """One recorded drag.

    Attributes:
        poses: Frame time code to (nq,) pose, in recording order.
        label: What was recorded (e.g. the dragged link).
        muted: Hidden (its USD layer muted): the motion shows what lies under it.
        layer: The span's USD layer (an opaque handle of ``modan_usd.usd.recording_layers``), or None.
    """

    poses: dict[float, np.ndarray] = field(default_factory=dict)
    label: str = ""
    muted: bool = False
    layer: Any = None

    @property
    def times(self) -> np.ndarray:
        """Sorted time codes covered."""
        return np.array(sorted(self.poses))


class RecordingSession:
    """Recorded spans over a base motion sampled at whole frames.

    Args:
        frames: (F,) increasing whole time codes.
        base_Q: (F, nq) the base motion at ``frames``.
    """

    def __init__(self, frames: np.ndarray, base_Q: np.ndarray) -> None:
        self.frames = np.asarray(frames, dtype=float)
        self.base_Q = np.asarray(base_Q, dtype=float)
        self.spans: list[Span] = []
        self.redo_stack: list[Span] = []
        self.open: Span | None = None

    def snap(self, time: float) -> float:
        """The frame nearest ``time``."""
        return float(self.frames[nearest_frame_index(self.frames, time)])

    def begin(self, label: str = "") -> None:
        """Start a span (a drag press while recording)."""
        self.open = Span(label=label)

    def add(self, time: float, q: np.ndarray) -> float:
        """Record a pose at a playback time (a later sample at the same frame replaces the earlier).

        Returns:
            The frame it was stored at.

        Raises:
            RuntimeError: Outside a span.
        """
        if self.open is None:
            raise RuntimeError("add() outside a span: call begin() first")
        frame = self.snap(time)
        self.open.poses[frame] = np.asarray(q, dtype=float).copy()
        return frame

    def end(self) -> Span | None:
        """Close the open span; an empty span is dropped. Returns the committed span."""
        span, self.open = self.open, None
        if span is None or not span.poses:
            return None
        self.spans.append(span)
        self.redo_stack.clear()
        return span

    def undo(self) -> Span | None:
        """Drop the last span (its frames show what lies under it again). Returns it, or None."""
        if not self.spans:
            return None
        span = self.spans.pop()
        self.redo_stack.append(span)
        return span

    def redo(self) -> Span | None:
        """Restore the last undone span."""
        if not self.redo_stack:
            return None
        span = self.redo_stack.pop()
        self.spans.append(span)
        return span

    def q_at(self, time: float) -> np.ndarray:
        """The pose at the frame nearest ``time``: the open span, the latest unmuted span covering it, or the base."""
        frame = self.snap(time)
        for span in ([self.open] if self.open is not None else []) + self.spans[::-1]:
            if frame in span.poses and not span.muted:
                return span.poses[frame].copy()
        return self.base_Q[nearest_frame_index(self.frames, frame)].copy()

    def recorded_times(self, *, muted: bool = False) -> np.ndarray:
        """Every frame some committed unmuted span covers (``muted=True``: the muted spans' frames)."""
        times: set[float] = set()
        for span in self.spans:
            if span.muted == muted:
                times.update(span.poses)
        return np.array(sorted(times))

    def merged(self, upto: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(frames, Q)``: the motion as shown: the base with the unmuted committed spans on top.

        Args:
            upto: Only the spans before index ``upto + 1`` (what the layer of span ``upto`` holds).
        """
        Q = self.base_Q.copy()
        for span in self.spans[: None if upto is None else upto + 1]:
            if span.muted:
                continue
            for t, q in span.poses.items():
                Q[nearest_frame_index(self.frames, t)] = q
        return self.frames.copy(), Q

    def keep(self) -> list[Span]:
        """Make the shown motion the new base: the unmuted spans are kept, the muted dropped.

        Returns:
            Every span that left the session (committed and undone), so their layers can be dropped.
        """
        _, self.base_Q = self.merged()
        gone = self.spans + self.redo_stack
        self.spans, self.redo_stack = [], []
        return gone


def write_times(stage: Any, kin: Any, session: RecordingSession, times: np.ndarray) -> None:
    """Author the session's poses at ``times`` into the stage's edit target (other samples kept).

    After an undo pass the undone span's times: they get the poses under it
    (an earlier span or the base motion) back.
    """
    from modan_usd.usd.pose_io import write_poses

    times = np.asarray(times, dtype=float)
    if times.size:
        write_poses(stage, kin, times, np.stack([session.q_at(t) for t in times]))
