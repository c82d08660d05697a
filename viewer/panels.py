"""The viewer's panels: one plain function per panel over the :class:`~modan_usd_viewer.app.App`.

Each function draws its ImGui widgets and changes ``app.state`` (or calls
the app's actions); none holds state of its own. Mouse input is read from
ImGui's io (never raw GLFW callbacks), so the ImGui Test Engine can drive it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui

from modan_usd_viewer.camera import project
from modan_usd_viewer.state import link_attribute_rows, point_on_view_plane, step_frame

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

HOVER_COLOR = (1.0, 0.85, 0.2, 1.0)
SELECT_COLOR = (0.3, 0.9, 1.0, 1.0)
PIN_COLOR = (1.0, 0.3, 0.3, 1.0)
CLICK_RADIUS_PX = 8
"""A click takes the nearest link this close (hover needs 3 px)."""


def _u32(rgba: tuple[float, float, float, float]) -> int:
    return imgui.get_color_u32(imgui.ImVec4(*rgba))


def viewport_panel(app: App, width: float, height: float) -> None:
    """The 3-D view: image, markers, and the mouse (orbit, pan, zoom, hover, select, drag)."""
    state = app.state
    if not app.scene.batches:  # the renderer needs geometry: say what is missing instead
        imgui.dummy(imgui.ImVec2(0, height * 0.4))
        imgui.text_wrapped(app.doc.problem or "nothing to draw")
        return
    app.viewport.resize(int(width), int(height))
    w, h = app.viewport.size
    camera = state.camera.camera(w / h)
    app.update_live_pose()
    app.viewport.draw(app.scene, camera, state.time, ids=app.drag is None)
    app.ctx.screen.use()
    origin = imgui.get_cursor_screen_pos()
    app.view_origin = (origin.x, origin.y)
    imgui.image(imgui.ImTextureRef(app.viewport.texture.glo), imgui.ImVec2(w, h))
    hovered = imgui.is_item_hovered()
    io = imgui.get_io()
    mx, my = io.mouse_pos.x - origin.x, io.mouse_pos.y - origin.y
    clicked = hovered and imgui.is_mouse_clicked(imgui.MouseButton_.left)
    if app.drag is None and hovered:
        last = state.hover
        state.hover = app.link_of_id(app.viewport.pick(mx, my, radius=CLICK_RADIUS_PX if clicked else 3))
        if clicked and state.hover is None and not (io.mouse_delta.x or io.mouse_delta.y):
            state.hover = last  # a moving character: the link highlighted under the still mouse last frame
    elif not hovered and app.drag is None:
        state.hover = None
    _markers(app, camera, origin, w, h)
    if clicked:
        if state.hover is not None:
            state.selection = state.hover
            app.begin_drag(state.hover, camera, mx, my)
        else:
            app.mouse_mode = "orbit"
    if hovered and (imgui.is_mouse_clicked(imgui.MouseButton_.right)
                    or imgui.is_mouse_clicked(imgui.MouseButton_.middle)):
        app.mouse_mode = "pan"
    if hovered and io.mouse_wheel:
        state.camera.zoom(io.mouse_wheel)
    dx, dy = io.mouse_delta.x, io.mouse_delta.y
    if app.drag is not None:
        if imgui.is_mouse_down(imgui.MouseButton_.left):
            app.drag_to(point_on_view_plane(camera, w, h, mx, my, app.drag.start_m) - app.grab_m,
                        moved=bool(dx or dy))
        else:
            app.end_drag()
    elif app.mouse_mode == "orbit":
        if imgui.is_mouse_down(imgui.MouseButton_.left):
            state.camera.orbit(dx, dy)
        else:
            app.mouse_mode = None
    elif app.mouse_mode == "pan":
        if imgui.is_mouse_down(imgui.MouseButton_.right) or imgui.is_mouse_down(imgui.MouseButton_.middle):
            state.camera.pan(dx, dy, h)
        else:
            app.mouse_mode = None


def _markers(app: App, camera: object, origin: imgui.ImVec2, w: int, h: int) -> None:
    """Circles over the hovered, selected and pinned links' joints."""
    if app.doc.kin is None:
        return
    joints = app.scene.pose_at(app.state.time)[app.skeleton].T_world_joint[:, :3, 3]
    px = project(camera.conformed(w / h), joints, w, h)  # type: ignore[attr-defined]
    draw = imgui.get_window_draw_list()
    marks = [(name, PIN_COLOR, 6.0, True) for name in app.state.pins]
    if app.state.selection:
        marks.append((app.state.selection, SELECT_COLOR, 9.0, False))
    if app.state.hover:
        marks.append((app.state.hover, HOVER_COLOR, 11.0, False))
    if app.state.show_joints:
        marks += [(name, (0.8, 0.8, 0.8, 0.8), 2.5, True) for name in app.doc.link_names]
    for name, color, radius, filled in marks:
        j = app.joint_of_link.get(name)
        if j is None or not np.isfinite(px[j]).all():
            continue
        c = imgui.ImVec2(origin.x + float(px[j, 0]), origin.y + float(px[j, 1]))
        if filled:
            draw.add_circle_filled(c, radius, _u32(color))
        else:
            draw.add_circle(c, radius, _u32(color), 0, 2.0)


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
    changed, t = imgui.slider_float("##time", state.time, state.start, max(state.end, state.start + 1e-6),
                                    "time %.2f")
    if changed:
        state.time, state.playing = float(t), False
    recorded = app.doc.recording.recorded_times()
    if recorded.size and state.end > state.start:
        draw = imgui.get_window_draw_list()
        lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        for t in recorded:  # a red tick per recorded frame under the slider
            x = lo.x + (hi.x - lo.x) * (t - state.start) / (state.end - state.start)
            draw.add_line(imgui.ImVec2(x, hi.y), imgui.ImVec2(x, hi.y + 4), _u32(PIN_COLOR), 2.0)


def recording_panel(app: App) -> None:
    """Record toggle, undo/redo of recorded spans, save, and the layer."""
    state, doc = app.state, app.doc
    imgui.push_style_color(imgui.Col_.check_mark, imgui.ImVec4(1.0, 0.25, 0.25, 1.0))
    _, state.recording = imgui.checkbox("Record (R)", state.recording)
    imgui.pop_style_color()
    if imgui.button("Undo span"):
        app.undo()
    imgui.same_line()
    if imgui.button("Redo span"):
        app.redo()
    imgui.same_line()
    if imgui.button("Save" + (" *" if doc.dirty else "")):
        app.save()
    imgui.text(f"spans: {len(doc.recording.spans)}   frames recorded: {doc.recording.recorded_times().size}")
    imgui.text_wrapped(f"layer: {doc.layer_path}")
    _, state.show_joints = imgui.checkbox("Show joints", state.show_joints)
    if imgui.button("Frame (F)"):
        app.frame_all()


def pins_panel(app: App) -> None:
    """Pinned links, each with an unpin button."""
    if not app.state.pins:
        imgui.text_disabled("no pins: P pins the hovered/selected link")
    for name in sorted(app.state.pins):
        if imgui.small_button(f"x##{name}"):
            app.state.toggle_pin(name)
        imgui.same_line()
        imgui.text(name)


def attribute_panel(app: App) -> None:
    """The selected link's MODAN attributes with units (read-only; values of the composed stage)."""
    name = app.state.selection
    if app.doc.kin is None:
        imgui.text_wrapped(app.doc.problem)
        return
    if name is None:
        imgui.text_disabled("click a link to select it")
        return
    imgui.text(name)
    if imgui.begin_table("attrs", 2, imgui.TableFlags_.borders_inner_v):
        for label, value in link_attribute_rows(app.doc.link(name)):
            imgui.table_next_row()
            imgui.table_next_column()
            imgui.text(label)
            imgui.table_next_column()
            imgui.text(value)
        imgui.end_table()
    imgui.text_disabled("read-only: composed values")


def status_line(app: App) -> None:
    """Status text: what happened last, hover, and the frame rate."""
    s = app.state
    io = imgui.get_io()
    imgui.text(f"{s.status}   hover: {s.hover or '-'}   {io.framerate:.0f} fps"
               + ("   RECORDING" if s.recording else ""))


def handle_keys(app: App) -> None:
    """Space play/pause, arrows step, P pin, R record, F frame, Ctrl+Z/Y undo/redo, Ctrl+S save."""
    io = imgui.get_io()
    if io.want_text_input:
        return
    s = app.state
    if imgui.is_key_pressed(imgui.Key.space):
        app.toggle_play()
    if imgui.is_key_pressed(imgui.Key.left_arrow):
        s.time, s.playing = step_frame(s.time, -1, s.start, s.end), False
    if imgui.is_key_pressed(imgui.Key.right_arrow):
        s.time, s.playing = step_frame(s.time, 1, s.start, s.end), False
    if imgui.is_key_pressed(imgui.Key.p, False):
        s.toggle_pin(s.hover or s.selection)
    if imgui.is_key_pressed(imgui.Key.f, False) and not io.key_ctrl:
        app.frame_all()
    if io.key_ctrl:
        if imgui.is_key_pressed(imgui.Key.z, False):
            app.redo() if io.key_shift else app.undo()
        if imgui.is_key_pressed(imgui.Key.y, False):
            app.redo()
        if imgui.is_key_pressed(imgui.Key.s, False):
            app.save()
    elif imgui.is_key_pressed(imgui.Key.r, False):
        s.recording = not s.recording
