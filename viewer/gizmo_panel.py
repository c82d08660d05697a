"""The gizmo in the window: ImGuizmo over the viewport on the selected link, and the exact-target fields.

:func:`overlay` draws ImGuizmo's translate or rotate gizmo at the selected
link's placement and feeds its moves to
:class:`~modan_usd_viewer.gizmo.GizmoController` (the same drag IK as the
mouse); :func:`controls` is the side panel: the mode, snapping (steps in m and degrees), and the link's
position (m) and orientation (x-y-z degrees) as fields, whose *Go* drags
the link exactly there. The gizmo is hidden while recording during playback
(the mouse records) and during a mouse drag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from imgui_bundle import imgui, imguizmo

from modan_usd_viewer.camera import projection_matrix, view_matrix
from modan_usd_viewer.gizmo import MODES, column_major, euler_xyz_deg, from_column_major

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

G = imguizmo.im_guizmo
GIZMO_SIZE_CLIP = 0.2
"""The gizmo's axis length, in clip space (0.2: a tenth of the viewport's width)."""


def begin_frame() -> None:
    """Once per frame, before any gizmo is drawn."""
    G.begin_frame()
    G.set_gizmo_size_clip_space(GIZMO_SIZE_CLIP)


def _active(app: App) -> bool:
    s = app.state
    return (
        app.gizmo.mode != "off"
        and s.selection is not None
        and app.doc.kin is not None
        and not (s.recording and s.playing)
        and (app.drag is None or app.drag_source == "gizmo")
    )


def overlay(app: App, camera: Any, origin: imgui.ImVec2, w: int, h: int) -> bool:
    """Draw the gizmo and drive the drag with it. Returns whether it has the mouse (hovered or held)."""
    gz = app.gizmo
    if not _active(app):
        if app.drag is not None and app.drag_source == "gizmo":
            gz.end()
        return False
    G.set_drawlist()
    G.set_rect(origin.x, origin.y, float(w), float(h))
    G.set_orthographic(False)
    cam = camera.conformed(w / h)
    held = app.drag is not None and gz.matrix is not None
    obj = G.Matrix16(column_major(gz.matrix if held else gz.link_placement(app.state.selection)))
    translate = gz.mode == "translate"
    step = gz.snap_step()
    changed = G.manipulate(
        G.Matrix16(column_major(view_matrix(cam))),
        G.Matrix16(column_major(projection_matrix(cam))),
        G.OPERATION.translate if translate else G.OPERATION.rotate,
        G.MODE.world if translate else G.MODE.local,
        obj,
        None,
        None if step is None else G.Matrix3(step),
    )
    using = G.is_using()
    if using and app.drag is None:
        gz.begin(app.state.selection)
    if using and changed and app.drag is not None:
        gz.move(from_column_major(obj.values))
    if not using and app.drag is not None and app.drag_source == "gizmo":
        gz.end()
    return using or G.is_over()


def controls(app: App) -> None:
    """The gizmo's mode (``T`` cycles) and the selected link's exact target: position (m), rotation (deg), Go."""
    gz = app.gizmo
    for mode in MODES:
        if imgui.radio_button(mode, gz.mode == mode):
            gz.mode = mode
        imgui.same_line()
    imgui.text_disabled("(T)")
    changed, on = imgui.checkbox("snap", gz.snap)
    if imgui.is_item_hovered():
        imgui.set_tooltip("the gizmo moves in steps: metres along an axis, degrees about one")
    imgui.same_line()
    imgui.set_next_item_width(70)
    changed_m, step_m = imgui.input_float("m##snap", float(gz.snap_m), 0.0, 0.0, "%.3g")
    imgui.same_line()
    imgui.set_next_item_width(60)
    changed_d, step_deg = imgui.input_float("deg##snap", float(gz.snap_deg), 0.0, 0.0, "%.3g")
    if changed or changed_m or changed_d:
        gz.set_snap(on, step_m, step_deg)
    link = app.state.selection
    if link is None or app.doc.kin is None:
        imgui.text_disabled("select a link for the gizmo and exact targets")
        return
    T = gz.link_placement(link)
    key_p, key_r = ("target_m", link), ("target_deg", link)
    p = app.attr_pending.get(key_p, [float(v) for v in T[:3, 3]])
    r = app.attr_pending.get(key_r, [float(v) for v in euler_xyz_deg(T[:3, :3])])
    imgui.set_next_item_width(-60)
    changed, p = imgui.input_float3("pos (m)", list(p), "%.4f")
    if changed:
        app.attr_pending[key_p] = p
    imgui.set_next_item_width(-60)
    changed, r = imgui.input_float3("rot (deg)", list(r), "%.2f")
    if changed:
        app.attr_pending[key_r] = r
    busy = app.jobs.busy or app.drag is not None
    imgui.begin_disabled(busy)
    if imgui.button("Go"):
        rotation = app.attr_pending.pop(key_r, None)
        app.gizmo.move_link_to(link, app.attr_pending.pop(key_p, p), rotation)
    imgui.end_disabled()
    if imgui.is_item_hovered():
        imgui.set_tooltip("drag the link exactly to this position (and this orientation, if changed); pins hold")
    imgui.same_line()
    if imgui.small_button("reset"):
        app.attr_pending.pop(key_p, None)
        app.attr_pending.pop(key_r, None)
