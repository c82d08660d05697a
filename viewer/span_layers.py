"""The USD side of recorded spans, without a window: one layer per span, undo, redo, mute, keep, save.

Each committed :class:`~modan_usd_viewer.recording.Span` gets its own USD
layer (``modan_usd.usd.recording_layers``): an anonymous sublayer of the
stage's session layer, stronger than the recording layer, holding the whole
motion as shown with that span on top (the base with the unmuted spans
before it, then the span's frames). So:

* **undo** takes the last span's layer out of the stage, **redo** puts it
  back (rewritten, since spans under it may have been muted meanwhile);
* **mute** is USD layer muting of the span's layer; the layers of later
  spans are rewritten without the muted span's frames (they held them);
  **unmute** shows it again;
* **keep** copies the shown motion into the recording layer (the unmuted
  spans become part of the base motion; muted and undone spans are
  dropped);
* **save** writes the recording layer with the shown motion merged in, as
  one file, and leaves the spans undoable and mutable.

The base layer is never written. These functions run on the main thread.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from modan_usd.errors import StageError

if TYPE_CHECKING:
    from modan_usd_viewer.recording import Span
    from modan_usd_viewer.state import Document


def _layer_motion(doc: Document, index: int) -> np.ndarray:
    """(F, nq): what span ``index``'s layer holds (the unmuted spans before it, then the span itself)."""
    rec = doc.recording
    _, Q = rec.merged(upto=index - 1)
    for t, q in rec.spans[index].poses.items():
        Q[doc.frame_index(t)] = q
    return Q


def _anim_path(doc: Document) -> object:
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.recording_layers import animated_prim_path

    try:
        return animated_prim_path(doc.edit_stage)
    except StageError:  # no sampled animation yet: the base motion goes into the recording layer first
        write_poses(doc.edit_stage, doc.kin, doc.frames, doc.base_Q)
        return animated_prim_path(doc.edit_stage)


def rewrite(doc: Document, start: int = 0) -> None:
    """Rewrite the layers of spans ``start``.. from the session (after a span under them changed)."""
    from modan_usd.usd.recording_layers import write_span_samples

    spans = doc.recording.spans
    if start >= len(spans):
        return
    path = _anim_path(doc)
    for i in range(start, len(spans)):
        if spans[i].layer is not None:
            write_span_samples(spans[i].layer, path, doc.kin, doc.frames, _layer_motion(doc, i))


def commit(doc: Document, span: Span) -> None:
    """Give the just-ended span (the session's last) its own layer on top of the stage."""
    from modan_usd.usd.recording_layers import new_span_layer

    span.layer = new_span_layer(doc.edit_stage, span.label)
    rewrite(doc, len(doc.recording.spans) - 1)
    doc.dirty = True


def undo(doc: Document) -> Span | None:
    """Undo the last span: its layer leaves the stage (kept for redo). Returns it, or None."""
    from modan_usd.usd.recording_layers import detach_span_layer

    span = doc.recording.undo()
    if span is not None and span.layer is not None:
        detach_span_layer(doc.edit_stage, span.layer)
        doc.dirty = True
    return span


def redo(doc: Document) -> Span | None:
    """Redo the last undone span: its layer goes back on top (rewritten, muted as it was)."""
    from modan_usd.usd.recording_layers import attach_span_layer, set_span_muted

    span = doc.recording.redo()
    if span is None or span.layer is None:
        return span
    attach_span_layer(doc.edit_stage, span.layer)
    if span.muted:
        set_span_muted(doc.edit_stage, span.layer, True)
    rewrite(doc, len(doc.recording.spans) - 1)
    doc.dirty = True
    return span


def set_muted(doc: Document, index: int, muted: bool) -> Span:
    """Mute (hide) or unmute (show) the span at ``index`` with USD layer muting.

    Raises:
        IndexError: No committed span has that index.
    """
    from modan_usd.usd.recording_layers import set_span_muted

    spans = doc.recording.spans
    if not 0 <= index < len(spans):
        raise IndexError(f"no span {index}; there are {len(spans)} recorded span(s)")
    span = spans[index]
    if span.muted != muted:
        span.muted = muted
        if span.layer is not None:
            set_span_muted(doc.edit_stage, span.layer, muted)
        rewrite(doc, index + 1)  # later layers held this span's frames (or must now)
        doc.dirty = True
    return span


def keep(doc: Document) -> tuple[int, int]:
    """Keep the shown motion: merge it into the recording layer and drop every span layer.

    Returns:
        ``(kept, dropped)``: the number of unmuted spans kept and of muted or undone spans dropped.
    """
    from modan_usd.usd.recording_layers import detach_span_layer, merge_span_into, strongest_unmuted

    rec = doc.recording
    kept = sum(not s.muted for s in rec.spans)
    dropped = len(rec.spans) + len(rec.redo_stack) - kept
    top = strongest_unmuted(doc.edit_stage, [s.layer for s in rec.spans[::-1] if s.layer is not None])
    if top is not None:
        merge_span_into(doc.edit_stage, top)
    for span in rec.keep():
        if span.layer is not None:
            detach_span_layer(doc.edit_stage, span.layer)
            span.layer = None
    doc.base_Q = rec.base_Q
    if kept or dropped:
        doc.dirty = True
    return kept, dropped


def pending(doc: Document) -> bool:
    """Spans exist that are not kept yet (committed or undone)."""
    return bool(doc.recording.spans or doc.recording.redo_stack)


def save(doc: Document, path: str | os.PathLike[str]) -> Path:
    """Write the recording layer with the shown motion merged in to ``path`` (atomic; spans stay as they are)."""
    from modan_usd.usd.recording_layers import save_flattened, strongest_unmuted

    layers = [s.layer for s in doc.recording.spans[::-1] if s.layer is not None]
    return save_flattened(doc.edit_stage, path, strongest_unmuted(doc.edit_stage, layers))
