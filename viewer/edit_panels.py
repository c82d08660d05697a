"""Panels for editing what was recorded and pinned: the span list (mute, keep), pin levels and importances.

Plain functions over the :class:`~modan_usd_viewer.app.App`, like
:mod:`modan_usd_viewer.panels`; they draw ImGui widgets and call the app's
actions. Widget rectangles go into ``app.widget_rects`` so ``--script`` can
click them (``{"mouse_to_widget": "mute:0"}``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imgui_bundle import imgui

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

MUTED_COLOR = (0.55, 0.55, 0.55, 1.0)


def _remember(app: App, name: str) -> None:
    lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    app.widget_rects[name] = (lo.x, lo.y, hi.x, hi.y)


def spans_list(app: App) -> None:
    """Every recorded span: its frames, a Mute checkbox (USD layer muting), and Keep for all of them."""
    spans = app.doc.recording.spans
    if not spans:
        return
    for i, span in enumerate(spans):
        times = span.times
        changed, muted = imgui.checkbox(f"mute##span{i}", span.muted)
        _remember(app, f"mute:{i}")
        if changed:
            app.mute_span(i, muted)
        imgui.same_line()
        text = f"{i + 1}. {span.label or 'span'} {times[0]:g}..{times[-1]:g} ({len(times)} fr)"
        if span.muted:
            imgui.text_colored(imgui.ImVec4(*MUTED_COLOR), text + " muted")
        else:
            imgui.text(text)
    if imgui.button("Keep spans"):
        app.keep_spans()
    _remember(app, "keep")
    if imgui.is_item_hovered():
        imgui.set_tooltip("merge the shown spans into the recording layer (no more undo; muted spans are dropped)")
