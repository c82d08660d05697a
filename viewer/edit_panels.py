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
GRAB_COLOR = (0.3, 0.9, 1.0, 1.0)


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


def move_key_buttons(app: App, on_key: bool) -> None:
    """*Move key* on a key (grab it), then *Drop key* at the frame scrubbed to (or *x* to cancel)."""
    if app.key_grab is None:
        imgui.begin_disabled(not on_key)
        if imgui.button("Move key"):
            app.grab_key()
        _remember(app, "move_key")
        if imgui.is_item_hovered():
            imgui.set_tooltip("grab this key (G), scrub to its new frame, then Drop (G)")
        imgui.end_disabled()
        return
    if imgui.button(f"Drop {app.key_grab:g} here"):
        app.drop_key()
    _remember(app, "drop_key")
    imgui.same_line()
    if imgui.small_button("x##grab"):
        app.key_grab = None
