"""The viewer's panels: one plain function per panel over the :class:`~modan_usd_viewer.app.App`.

Each function draws its ImGui widgets and changes ``app.state`` (or calls
the app's actions); none holds state of its own. Mouse input is read from
ImGui's io (never raw GLFW callbacks), so the ImGui Test Engine can drive it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui

from modan_usd.errors import ModanError
from modan_usd_viewer import backdrop, edit_panels, gizmo_panel
from modan_usd_viewer.attributes import KIND_COLORS, AttributeRow, editor_rows
from modan_usd_viewer.camera import project
from modan_usd_viewer.state import point_on_view_plane, step_frame

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

HOVER_COLOR = (1.0, 0.85, 0.2, 1.0)
SELECT_COLOR = (0.3, 0.9, 1.0, 1.0)
PIN_COLOR = (1.0, 0.3, 0.3, 1.0)
KEY_COLOR = (1.0, 0.85, 0.2, 1.0)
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
    app.viewport.draw(app.scene, camera, state.time, ids=False)  # the id pass only while hovered (below)
    origin = imgui.get_cursor_screen_pos()
    app.view_origin = (origin.x, origin.y)
    backdrop.blit(app.viewport.renderer.srgb.fbo, (origin.x, origin.y, w, h))  # this frame's image, under ImGui
    app.ctx.screen.use()
    imgui.dummy(imgui.ImVec2(w, h))  # the viewport's place and hover rectangle
    hovered = imgui.is_item_hovered()
    io = imgui.get_io()
    mx, my = io.mouse_pos.x - origin.x, io.mouse_pos.y - origin.y
    clicked = hovered and imgui.is_mouse_clicked(imgui.MouseButton_.left)
    if app.drag is None and hovered:
        app.viewport.ensure_ids()
        app.ctx.screen.use()
        last = state.hover
        state.hover = app.link_of_id(app.viewport.pick(mx, my, radius=CLICK_RADIUS_PX if clicked else 3))
        if clicked and state.hover is None and not (io.mouse_delta.x or io.mouse_delta.y):
            state.hover = last  # a moving character: the link highlighted under the still mouse last frame
    elif not hovered and app.drag is None:
        state.hover = None
    _markers(app, camera, origin, w, h)
    if gizmo_panel.overlay(app, camera, origin, w, h):  # the gizmo has the mouse: no pick, orbit or link drag
        return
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
    if app.drag is not None and app.drag_source == "mouse":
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


def motion_panel(app: App) -> None:
    """The last solver run: what it said and the metrics before and after."""
    job = app.jobs.job
    if app.jobs.busy and job is not None:
        imgui.progress_bar(job.progress, imgui.ImVec2(-1, 0), f"{job.name} {job.progress * 100:.0f}%")
        if imgui.small_button("Cancel"):
            job.cancel()
    if app.job_report:
        imgui.text_wrapped(app.job_report)
    outcome = app.outcome
    if outcome is None or not outcome.metrics_after:
        if not app.job_report:
            imgui.text_disabled("Interpolate / Optimize (timeline) show metrics here")
        return
    before = outcome.metrics_before
    columns = 3 if before else 2
    if imgui.begin_table("metrics", columns, imgui.TableFlags_.borders_inner_v):
        for key, after in outcome.metrics_after.items():
            imgui.table_next_row()
            imgui.table_next_column()
            imgui.text(key)
            if before:
                imgui.table_next_column()
                imgui.text(_metric(before.get(key)))
            imgui.table_next_column()
            imgui.text(_metric(after))
        imgui.end_table()


def _metric(value: object) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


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
    edit_panels.spans_list(app)
    imgui.text_wrapped(f"layer: {doc.layer_path}" + (" (read-only: Save asks for another path)"
                                                     if doc.read_only else ""))
    _, state.show_joints = imgui.checkbox("Show joints", state.show_joints)
    if imgui.button("Frame (F)"):
        app.frame_all()


def attribute_panel(app: App) -> None:
    """The selected link's MODAN attributes, editable with units; each value's source; Revert per value.

    An edit is written (through ``Document.set_attribute``) when its field is
    left or Enter is pressed; a bad value is refused and said in the status line.
    """
    name = app.state.selection
    if app.doc.kin is None:
        imgui.text_wrapped(app.doc.problem)
        return
    if name is None:
        imgui.text_disabled("click a link to select it")
        return
    link = app.doc.link(name)
    imgui.text(f"{name}: {link.joint_type} ({link.dof} DOF)" + (f", role {link.role}" if link.role else ""))
    try:
        rows = editor_rows(app.doc.attribute_sources(name))
    except ModanError as exc:
        imgui.text_wrapped(str(exc))
        return
    flags = imgui.TableFlags_.borders_inner_v | imgui.TableFlags_.sizing_fixed_fit
    if imgui.begin_table("attrs", 3, flags):
        imgui.table_setup_column("label", imgui.TableColumnFlags_.width_fixed, 104)
        imgui.table_setup_column("value", imgui.TableColumnFlags_.width_stretch)
        imgui.table_setup_column("source", imgui.TableColumnFlags_.width_fixed, 78)
        for row in rows:
            _attribute_row(app, name, row)
        imgui.end_table()
    imgui.text_disabled("edits go into the layer; Save writes it")


def _attribute_row(app: App, link: str, row: AttributeRow) -> None:
    key = (link, row.attr)
    imgui.table_next_row()
    imgui.table_next_column()
    imgui.text(row.label + (f" ({row.unit})" if row.unit else ""))
    imgui.table_next_column()
    imgui.set_next_item_width(-1)
    pending = app.attr_pending.get(key)
    select_all = imgui.InputTextFlags_.auto_select_all
    if row.is_vector:
        value = list(pending if pending is not None else row.value)
        changed, value = imgui.input_float3(f"##{row.attr}", value, "%.3f", select_all)
    else:
        value = float(pending if pending is not None else (row.value if row.value is not None else 0.0))
        changed, value = imgui.input_float(f"##{row.attr}", value, 0.0, 0.0, "%.4g", select_all)
    lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    app.widget_rects[row.attr] = (lo.x, lo.y, hi.x, hi.y)  # where scripted input finds the field
    if changed:
        app.attr_pending[key] = value
    if imgui.is_item_deactivated_after_edit() and key in app.attr_pending:
        app.set_attribute(link, row.attr, app.attr_pending.pop(key))
    imgui.table_next_column()
    imgui.text_colored(imgui.ImVec4(*KIND_COLORS.get(row.kind, KIND_COLORS["fallback"])), row.kind[:9])
    if imgui.is_item_hovered():
        imgui.set_tooltip(f"{row.source_text}\n{row.layer}" if row.layer else row.source_text)
    if row.can_revert:
        imgui.same_line()
        if imgui.small_button(f"R##{row.attr}"):
            app.revert_attribute(link, row.attr)
        lo, hi = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        app.widget_rects[f"revert:{row.attr}"] = (lo.x, lo.y, hi.x, hi.y)
        if imgui.is_item_hovered():
            imgui.set_tooltip("Revert: clear the override, show the weaker value")


def status_line(app: App) -> None:
    """Status text: what happened last, hover, and the frame rate."""
    s = app.state
    io = imgui.get_io()
    imgui.text(f"{s.status}   hover: {s.hover or '-'}   {io.framerate:.0f} fps"
               + ("   RECORDING" if s.recording else ""))


def handle_keys(app: App) -> None:
    """The keys: Space, arrows, P, R, M (mute the last span), G (grab/drop a key), F, K, Ctrl+Z/Y/S (docs/viewer.md)."""
    io = imgui.get_io()
    if io.want_text_input or app.autosave_offer or app.save_as_open:  # typing, or a modal is asking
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
    if imgui.is_key_pressed(imgui.Key.k, False) and not io.key_ctrl:
        app.delete_key() if io.key_shift else app.add_key()
    if io.key_ctrl:
        if imgui.is_key_pressed(imgui.Key.z, False):
            app.redo() if io.key_shift else app.undo()
        if imgui.is_key_pressed(imgui.Key.y, False):
            app.redo()
        if imgui.is_key_pressed(imgui.Key.s, False):
            app.save()
    elif imgui.is_key_pressed(imgui.Key.r, False):
        s.recording = not s.recording
    if imgui.is_key_pressed(imgui.Key.m, False) and not io.key_ctrl:
        app.mute_span()
    if imgui.is_key_pressed(imgui.Key.t, False) and not io.key_ctrl:
        app.gizmo.cycle()
    if imgui.is_key_pressed(imgui.Key.g, False) and not io.key_ctrl:
        app.drop_key() if app.key_grab is not None else app.grab_key()
    if imgui.is_key_pressed(imgui.Key.escape, False) and app.key_grab is not None:
        app.key_grab, s.status = None, "key move cancelled"
