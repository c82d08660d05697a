"""The timeline panel: play, pause, step, scrub, loop, keys (marks, add, delete, move) and the solver buttons.

Plain functions over the :class:`~modan_usd_viewer.app.App`, like
:mod:`modan_usd_viewer.panels`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui

from modan_usd_viewer import edit_panels
from modan_usd_viewer.state import step_frame

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

KEY_COLOR = (1.0, 0.85, 0.2, 1.0)
RECORDED_COLOR = (1.0, 0.3, 0.3, 1.0)


def _u32(rgba: tuple[float, float, float, float]) -> int:
    return imgui.get_color_u32(imgui.ImVec4(*rgba))


def timeline_panel(app: App) -> None:
    """Play, pause, step, scrub, loop, and the stage's time codes per second."""
    state = app.state
    if imgui.button("|<"):
        state.time, state.playing = state.start, False
    imgui.same_line()
    if imgui.button("<"):
        state.time, state.playing = step_frame(state.time, -1, state.start, state.end), False
    imgui.same_line()
    if imgui.button("Pause" if state.playing else "Play", imgui.ImVec2(60, 0)):
        app.toggle_play()
    imgui.same_line()
    if imgui.button(">"):
        state.time, state.playing = step_frame(state.time, 1, state.start, state.end), False
    imgui.same_line()
    if imgui.button(">|"):
        state.time, state.playing = state.end, False
    imgui.same_line()
    _, state.loop = imgui.checkbox("Loop", state.loop)
    imgui.same_line()
    imgui.text(f"{state.fps:g} tc/s")
    imgui.same_line()
    imgui.set_next_item_width(-1)
    imgui.set_next_item_allow_overlap()  # the key diamonds over it take the mouse (edit_panels.key_handles)
    changed, t = imgui.slider_float("##time", state.time, state.start, max(state.end, state.start + 1e-6), "time %.2f")
    if changed:
        state.time, state.playing = float(t), False
    draw = imgui.get_window_draw_list()
    lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    for muted, color in ((True, edit_panels.MUTED_COLOR), (False, RECORDED_COLOR)):
        recorded = app.doc.recording.recorded_times(muted=muted)
        if recorded.size and state.end > state.start:
            for t in recorded:  # a tick per recorded frame under the slider (red; grey: muted)
                x = lo.x + (hi.x - lo.x) * (t - state.start) / (state.end - state.start)
                draw.add_line(imgui.ImVec2(x, hi.y), imgui.ImVec2(x, hi.y + 4), _u32(color), 2.0)
    if app.keys.size and state.end > state.start:
        for t in app.keys:  # a yellow diamond per key on the slider's top edge
            x = lo.x + (hi.x - lo.x) * (float(t) - state.start) / (state.end - state.start)
            c = imgui.ImVec2(x, lo.y + 1)
            color = edit_panels.GRAB_COLOR if app.key_grab is not None and abs(t - app.key_grab) < 1e-6 else KEY_COLOR
            draw.add_quad_filled(
                imgui.ImVec2(c.x, c.y - 4),
                imgui.ImVec2(c.x + 4, c.y),
                imgui.ImVec2(c.x, c.y + 4),
                imgui.ImVec2(c.x - 4, c.y),
                _u32(color),
            )
        edit_panels.key_handles(app, lo, hi)
    _key_row(app)


def _key_row(app: App) -> None:
    """Keys (add / delete at the current frame, previous / next key) and the solver buttons with progress."""
    state, busy = app.state, app.jobs.busy
    frame = app.doc.recording.snap(state.time)
    on_key = bool(app.keys.size and np.isclose(app.keys, frame, atol=1e-6).any())
    imgui.begin_disabled(busy or app.doc.kin is None)
    if imgui.button("+ Key"):
        app.add_key()
    imgui.same_line()
    imgui.begin_disabled(not on_key)
    if imgui.button("- Key"):
        app.delete_key()
    imgui.end_disabled()
    imgui.same_line()
    if imgui.button("<K"):
        earlier = app.keys[app.keys < frame - 1e-6]
        if earlier.size:
            state.time, state.playing = float(earlier[-1]), False
    imgui.same_line()
    if imgui.button("K>"):
        later = app.keys[app.keys > frame + 1e-6]
        if later.size:
            state.time, state.playing = float(later[0]), False
    imgui.same_line()
    edit_panels.move_key_buttons(app, on_key)
    imgui.same_line()
    imgui.text(f"{app.keys.size} keys" + (" (on a key)" if on_key else ""))
    imgui.same_line()
    if imgui.button("Interpolate"):
        app.run_interpolate()
    imgui.same_line()
    if imgui.button("Optimize"):
        app.run_optimize()
    imgui.same_line()
    imgui.set_next_item_width(80)
    _, app.optimize_iterations = imgui.input_int("iter", app.optimize_iterations, 0, 0)
    app.optimize_iterations = max(1, app.optimize_iterations)
    imgui.end_disabled()
    imgui.same_line()
    job = app.jobs.job
    if busy and job is not None:
        imgui.progress_bar(job.progress, imgui.ImVec2(-1, 0), f"{job.name}: {job.message or 'running'}")
    else:
        imgui.text_disabled(app.job_report or "")
