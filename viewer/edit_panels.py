"""Panels for editing what was recorded, keyed and pinned: spans (mute, keep), key moves, pin priorities.

Plain functions over the :class:`~modan_usd_viewer.app.App`, like
:mod:`modan_usd_viewer.panels`; they draw ImGui widgets and call the app's
actions. Widget rectangles go into ``app.widget_rects`` so ``--script`` can
click them (``{"mouse_to_widget": "mute:0"}``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from imgui_bundle import imgui

from modan_usd_viewer.drag import PinPriority

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

MUTED_COLOR = (0.55, 0.55, 0.55, 1.0)
GRAB_COLOR = (0.3, 0.9, 1.0, 1.0)


def _remember(app: App, name: str) -> None:
    lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    app.widget_rects[name] = (lo.x, lo.y, hi.x, hi.y)


def spans_list(app: App) -> None:
    """Optimize after recording; every recorded span: its frames, a Mute checkbox (USD layer muting); Keep."""
    _, app.optimize_after_recording = imgui.checkbox("Optimize after recording", app.optimize_after_recording)
    _remember(app, "optimize_after")
    if imgui.is_item_hovered():
        imgui.set_tooltip("after a span recorded while playing, optimize its dynamics in the background")
    if app.optimize_after_recording:
        imgui.same_line()
        imgui.set_next_item_width(60)
        _, app.span_optimize_iterations = imgui.input_int("iter##span", app.span_optimize_iterations, 0, 0)
        app.span_optimize_iterations = max(1, app.span_optimize_iterations)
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
        imgui.begin_disabled(app.jobs.busy or span.muted)
        if imgui.small_button(f"opt##span{i}"):
            app.run_span_optimize(i)
        imgui.end_disabled()
        _remember(app, f"optimize_span:{i}")
        if imgui.is_item_hovered(imgui.HoveredFlags_.allow_when_disabled):
            imgui.set_tooltip("optimize the dynamics over this span and its margin (background)")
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


def pins_panel(app: App) -> None:
    """The pinned links, each with an unpin button, its priority level and importance (for the drag IK).

    A level or importance is applied when its field is left or Enter is pressed (the level's +/- at once);
    a stage pin's (``ModanPin`` prim) goes into the layer.
    """
    state = app.state
    if not state.pins:
        imgui.text_disabled("no pins: P pins the hovered/selected link")
        return
    flags = imgui.TableFlags_.sizing_fixed_fit
    if not imgui.begin_table("pins", 4, flags):
        return
    imgui.table_setup_column("x", imgui.TableColumnFlags_.width_fixed, 18)
    imgui.table_setup_column("link", imgui.TableColumnFlags_.width_stretch)
    imgui.table_setup_column("level", imgui.TableColumnFlags_.width_fixed, 78)
    imgui.table_setup_column("importance", imgui.TableColumnFlags_.width_fixed, 64)
    for name in sorted(state.pins):
        prio = state.pin_priorities.get(name, PinPriority())
        imgui.table_next_row()
        imgui.table_next_column()
        if imgui.small_button(f"x##{name}"):
            state.toggle_pin(name)
        imgui.table_next_column()
        if name not in app.stage_pins:
            if imgui.small_button(f"keep##{name}"):
                app.keep_pin(name)
            if imgui.is_item_hovered():
                imgui.set_tooltip("write this pin into the layer (a ModanPin): modan pose and the next session see it")
            imgui.same_line()
        imgui.text(name + _stage_pin_note(app.stage_pins.get(name), state.time))
        imgui.table_next_column()
        imgui.set_next_item_width(-1)
        changed, level = imgui.input_int(f"##level{name}", prio.level, 1, 1)
        _remember(app, f"pin_level:{name}")
        if imgui.is_item_hovered():
            imgui.set_tooltip("priority level: 0 holds as hard as the drag, higher levels give way")
        if changed and level != prio.level:
            app.set_pin_priority(name, level, prio.importance)
        imgui.table_next_column()
        imgui.set_next_item_width(-1)
        key = ("pin", name)
        pending = app.attr_pending.get(key)
        changed, importance = imgui.input_float(
            f"##imp{name}",
            float(pending if pending is not None else prio.importance),
            0.0,
            0.0,
            "%.3g",
            imgui.InputTextFlags_.auto_select_all,
        )
        _remember(app, f"pin_importance:{name}")
        if imgui.is_item_hovered():
            imgui.set_tooltip("importance: weight among the conditions of its level")
        if changed:
            app.attr_pending[key] = importance
        if imgui.is_item_deactivated_after_edit() and key in app.attr_pending:
            app.set_pin_priority(name, prio.level, app.attr_pending.pop(key))
    imgui.end_table()


def _modal(title: str, wanted: bool) -> bool:
    """Open (or keep open) the modal ``title`` while ``wanted``; whether its body is to be drawn now.

    A modal no longer wanted (decided elsewhere, e.g. by a script) is closed. When this returns ``True``
    the caller draws the body and ends it with ``imgui.end_popup()``.
    """
    if not wanted:
        if imgui.is_popup_open(title) and imgui.begin_popup_modal(title)[0]:
            imgui.close_current_popup()
            imgui.end_popup()
        return False
    if not imgui.is_popup_open(title):
        imgui.open_popup(title)
    return bool(imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0])


def autosave_modal(app: App) -> None:
    """Offer an autosave newer than the layer (left by a crash or a quit): Restore or Discard."""
    if not _modal("Unsaved edits found", bool(app.autosave_offer)):
        return
    path = app.doc.autosave_path()
    imgui.text(f"{path.name} beside the layer is newer than {app.doc.layer_path.name}")
    imgui.text("(edits not saved when the viewer last closed or crashed).")
    imgui.text("Restore them into the layer (unsaved until Save), or discard the autosave?")
    if imgui.button("Restore", imgui.ImVec2(120, 0)):
        app.restore_autosave()
        imgui.close_current_popup()
    _remember(app, "autosave:restore")
    imgui.same_line()
    if imgui.button("Discard", imgui.ImVec2(120, 0)):
        app.discard_autosave()
        imgui.close_current_popup()
    _remember(app, "autosave:discard")
    imgui.end_popup()


def save_as_modal(app: App) -> None:
    """The layer cannot be written (read-only, or the save failed): say why and take another path."""
    if not _modal("Save the layer to another path", bool(app.save_as_open)):
        return
    imgui.text(app.doc.read_only or f"{app.doc.layer_path} could not be written")
    imgui.text("The edits are kept. Save them to another layer file (it sublayers the stage as the first did):")
    imgui.set_next_item_width(520)
    _, app.save_as_path = imgui.input_text("##save_as_path", app.save_as_path, imgui.InputTextFlags_.auto_select_all)
    _remember(app, "save_as:path")
    if app.save_as_error:
        imgui.text_colored(imgui.ImVec4(1.0, 0.45, 0.4, 1.0), app.save_as_error)
    if imgui.button("Save here", imgui.ImVec2(120, 0)) and app.save_as(app.save_as_path):
        imgui.close_current_popup()
    _remember(app, "save_as:save")
    imgui.same_line()
    if imgui.button("Cancel", imgui.ImVec2(120, 0)):
        app.save_as_open = False
        app.state.status = "not saved: the edits are kept (Save asks again)"
        imgui.close_current_popup()
    _remember(app, "save_as:cancel")
    imgui.end_popup()


KEY_HANDLE_PX = 10
"""Width and height of a key diamond's mouse handle on the timeline, px."""


def _time_at(app: App, x: float, lo: imgui.ImVec2, hi: imgui.ImVec2) -> float:
    s = app.state
    return s.start + (s.end - s.start) * min(max((x - lo.x) / max(hi.x - lo.x, 1.0), 0.0), 1.0)


def key_handles(app: App, lo: imgui.ImVec2, hi: imgui.ImVec2) -> None:
    """Mouse handles over the key diamonds of the time slider (``lo``..``hi``): click goes there, drag moves it.

    A drag shows the key's new frame as a cyan diamond and, on release, moves the key there
    (``App.move_key``: the sample and the ``modan:keyTimes`` entry together).
    """
    s = app.state
    after = imgui.get_cursor_screen_pos()
    draw = imgui.get_window_draw_list()
    for t in [float(k) for k in app.keys]:
        x = lo.x + (hi.x - lo.x) * (t - s.start) / (s.end - s.start)
        imgui.set_cursor_screen_pos(imgui.ImVec2(x - KEY_HANDLE_PX / 2, lo.y + 1 - KEY_HANDLE_PX / 2))
        imgui.invisible_button(f"key{t:g}", imgui.ImVec2(KEY_HANDLE_PX, KEY_HANDLE_PX))
        _remember(app, f"key:{t:g}")
        if imgui.is_item_hovered():
            imgui.set_tooltip(f"key {t:g}: click to go there, drag to move it")
        if imgui.is_item_active() and imgui.is_mouse_dragging(imgui.MouseButton_.left):
            target = app.doc.recording.snap(_time_at(app, imgui.get_io().mouse_pos.x, lo, hi))
            tx = lo.x + (hi.x - lo.x) * (target - s.start) / (s.end - s.start)
            draw.add_quad_filled(
                imgui.ImVec2(tx, lo.y - 4),
                imgui.ImVec2(tx + 5, lo.y + 1),
                imgui.ImVec2(tx, lo.y + 6),
                imgui.ImVec2(tx - 5, lo.y + 1),
                imgui.get_color_u32(imgui.ImVec4(*GRAB_COLOR)),
            )
            s.status = f"key {t:g} -> {target:g} (release to move it)"
        if imgui.is_item_deactivated():
            target = app.doc.recording.snap(_time_at(app, imgui.get_io().mouse_pos.x, lo, hi))
            if abs(target - t) < 1e-6:
                s.time, s.playing = t, False  # a click: go to the key
            else:
                app.move_key(t, target)
    imgui.set_cursor_screen_pos(after)


def _stage_pin_note(pin: Any, time: float) -> str:
    """" (stage)" for a stage pin that holds at ``time``; its time range when it does not."""
    if pin is None:
        return ""
    if pin.active_at(time):
        return " (stage)"
    return f" (stage, holds at t {pin.start_time:g}..{pin.end_time:g})"
