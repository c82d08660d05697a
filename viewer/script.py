"""Scripted input for ``--script`` (tests, headless checks): events fed to ImGui's io, and viewer actions.

Events are JSON objects with an ``at`` frame (``docs/viewer.md``, *Test
mode*). Input events go through ImGui's io before the frame (no timing
races): ``{"mouse_to_link": NAME}``, ``{"mouse_to_widget": ID}`` (a widget
drawn last frame: an attribute field ``modan:mass``, its Revert button
``revert:modan:mass``, or any id in ``App.widget_rects``), ``{"mouse_to":
[x, y]}``, ``{"mouse_by": [dx, dy]}``, ``{"mouse_to_gizmo": "x"}`` (onto the
gizmo's x translate handle), ``{"mouse_along_gizmo": ["x", px]}`` (px along
that axis on screen), ``{"press": BUTTON}``, ``{"release":
BUTTON}``, ``{"key": "p"}`` (down this frame, up the next; ``"shift+k"``,
``"ctrl+s"`` hold the modifier too) and ``{"text": "4.5"}``. Actions call the app directly:
``{"action": NAME, ...}`` with the names of :data:`ACTIONS`. An event with none of these keys
(:data:`EVENT_KEYS`) ends the run with its message.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from imgui_bundle import imgui

from modan_usd_viewer import picking

if TYPE_CHECKING:
    from modan_usd_viewer.app import App


def _toggle_record(app: App, event: dict[str, Any]) -> None:
    app.state.recording = not app.state.recording


def _time(app: App, event: dict[str, Any]) -> None:
    app.state.time, app.state.playing = float(event["time"]), False


def _select(app: App, event: dict[str, Any]) -> None:
    app.state.selection = str(event["link"])


def _mute(app: App, event: dict[str, Any]) -> None:
    app.mute_span(int(event.get("span", -1)), event.get("muted"))


#: The keys that make an event do something (an event may also carry ``at`` and its action's arguments)
EVENT_KEYS = frozenset({"mouse_to_link", "mouse_to", "mouse_to_widget", "mouse_to_gizmo", "mouse_along_gizmo",
                        "mouse_by", "press", "release", "text", "key", "key_up", "action"})

ACTIONS: dict[str, Any] = {
    "play": lambda app, e: app.toggle_play(),
    "record": _toggle_record,
    "undo": lambda app, e: app.undo(),
    "redo": lambda app, e: app.redo(),
    "save": lambda app, e: app.save(),
    "add_key": lambda app, e: app.add_key(),
    "delete_key": lambda app, e: app.delete_key(),
    "interpolate": lambda app, e: app.run_interpolate(),
    "optimize": lambda app, e: app.run_optimize(),
    "wait": lambda app, e: app.poll_jobs(wait_s=float(e.get("timeout_s", 300.0))),
    "time": _time,
    "select": _select,
    "set_attribute": lambda app, e: app.set_attribute(str(e["link"]), str(e["attr"]), e["value"]),
    "revert_attribute": lambda app, e: app.revert_attribute(str(e["link"]), str(e["attr"])),
    "mute": _mute,
    "gizmo": lambda app, e: app.gizmo.set_mode(str(e.get("mode", "translate"))),
    "gizmo_snap": lambda app, e: app.gizmo.set_snap(bool(e.get("on", True)), e.get("step_m"), e.get("step_deg")),
    "move_link": lambda app, e: app.gizmo.move_link_to(str(e["link"]), e["to"], e.get("rotation_deg")),
    "save_as": lambda app, e: app.save_as(str(e["path"])),
    "restore_autosave": lambda app, e: app.restore_autosave(),
    "discard_autosave": lambda app, e: app.discard_autosave(),
    "optimize_after": lambda app, e: setattr(app, "optimize_after_recording", bool(e.get("on", True))),
    "optimize_span": lambda app, e: app.run_span_optimize(int(e.get("span", -1))),
    "pin": lambda app, e: app.state.toggle_pin(str(e["link"])),
    "keep_pin": lambda app, e: app.keep_pin(str(e["link"])),
    "pin_priority": lambda app, e: app.set_pin_priority(str(e["link"]), e.get("level", 0), e.get("importance", 1.0)),
    "move_key": lambda app, e: app.move_key(float(e["from"]), float(e["to"])),
    "grab_key": lambda app, e: app.grab_key(),
    "drop_key": lambda app, e: app.drop_key(),
    "keep": lambda app, e: app.keep_spans(),
}
"""Scripted actions: name -> ``f(app, event)``."""


def link_pixel(app: App, link: str) -> tuple[float, float]:
    """Window coordinates of a visible pixel of a link (its id pixel nearest their centroid).

    Raises:
        LookupError: When the link shows no pixel in the viewport.
    """
    j = app.joint_of_link.get(link)
    app.viewport.ensure_ids()
    w, h = app.viewport.size
    ids = np.frombuffer(app.viewport.id_fbo.read(components=1, dtype="u4"), dtype=np.uint32).reshape(h, w)
    rows, cols = np.nonzero(ids == picking.encode(app.skeleton, j)) if j is not None else ((), ())
    if len(rows) == 0:
        raise LookupError(f"link '{link}' is not visible in the viewport")
    k = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
    return app.view_origin[0] + cols[k] + 0.5, app.view_origin[1] + rows[k] + 0.5


def _key(name: str) -> tuple[Any, list[Any]]:
    """The ImGui key of ``"k"`` / ``"shift+k"`` / ``"ctrl+s"`` and the modifier keys held with it."""
    *mods, base = str(name).lower().split("+")
    return getattr(imgui.Key, base), [getattr(imgui.Key, f"mod_{m}") for m in mods]


def replay(app: App) -> None:
    """Feed this frame's scripted events to ImGui's io and run its actions (called before each new frame).

    Raises:
        KeyError, LookupError, ValueError: A bad event (the run ends with its message).
    """
    io = imgui.get_io()
    while app.script and int(app.script[0].get("at", 0)) <= app.state.frame:
        event = app.script.pop(0)
        if not EVENT_KEYS.intersection(event):
            raise ValueError(f"event {event} does nothing: it needs one of {', '.join(sorted(EVENT_KEYS))}")
        if "mouse_to_link" in event:
            app._mouse = link_pixel(app, event["mouse_to_link"])
        if "mouse_to" in event:
            app._mouse = (float(event["mouse_to"][0]), float(event["mouse_to"][1]))
        if "mouse_to_widget" in event:
            x0, y0, x1, y1 = app.widget_rects[str(event["mouse_to_widget"])]
            app._mouse = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
        if "mouse_to_gizmo" in event:
            app._mouse = app.gizmo.handle_px(str(event["mouse_to_gizmo"]))
        if "mouse_along_gizmo" in event:
            axis, px = event["mouse_along_gizmo"]
            step = app.gizmo.direction_px(str(axis)) * float(px)
            app._mouse = (app._mouse[0] + float(step[0]), app._mouse[1] + float(step[1]))
        if "mouse_by" in event:
            app._mouse = (app._mouse[0] + float(event["mouse_by"][0]), app._mouse[1] + float(event["mouse_by"][1]))
        io.add_mouse_pos_event(*app._mouse)
        if "press" in event:
            io.add_mouse_button_event(int(event["press"]), True)
        if "release" in event:
            io.add_mouse_button_event(int(event["release"]), False)
        if "text" in event:
            io.add_input_characters_utf8(str(event["text"]))
        if "key" in event:
            key, mods = _key(event["key"])
            for mod in mods:
                io.add_key_event(mod, True)
            io.add_key_event(key, True)
            app.script.insert(0, {"at": app.state.frame + 1, "key_up": event["key"]})
        if "key_up" in event:
            key, mods = _key(event["key_up"])
            io.add_key_event(key, False)
            for mod in mods:
                io.add_key_event(mod, False)
        action = event.get("action")
        if action is not None:
            if action not in ACTIONS:
                raise ValueError(f"unknown action '{action}'; valid: {', '.join(ACTIONS)}")
            ACTIONS[action](app, event)
