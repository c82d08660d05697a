"""``modan view``: the interactive viewer (Dear ImGui + moderngl, Qt-free) on a stage.

Pick, pin and drag links with live IK, play the motion and record drag
edits while it plays into the recording layer (``--layer``, default
``<stage>_recording.usda`` beside the stage; the input's layers are never
written). ``--frames N --screenshot PNG`` runs N frames with a fixed time
step, writes a screenshot of the last one and exits (tests, headless
checks). The viewer lives in ``modan_usd_viewer`` (the ``[viewer]`` extra)
and is imported only when this command runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from modan_usd.cli.cmd_render import INSTALL_HINT, check_writable, parse_size
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``view`` subcommand."""
    p = sub.add_parser("view", help="open the interactive viewer: pick, pin, drag with IK, play and record",
                       description="Open a window on a stage's character: orbit/pan/zoom, hover and click to "
                                   "select a link, drag it with the whole body following through the IK (pinned "
                                   "links held; P toggles a pin), play/scrub the motion, and with Record on "
                                   "record drags while it plays as time samples into the recording layer.")
    p.add_argument("stage", metavar="STAGE", help="a .usd/.usda/.usdc/.usdz stage (never written)")
    p.add_argument("--layer", metavar="PATH",
                   help="edit/recording layer (default: <stage>_recording.usda beside the stage)")
    p.add_argument("--frames", type=int, metavar="N", help="run N frames with a fixed time step, then exit")
    p.add_argument("--screenshot", metavar="PATH.png", help="with --frames: write the last frame to PATH.png")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="window size (default 1280x720)")
    p.add_argument("--play", action="store_true", help="start playing")
    p.add_argument("--script", metavar="FILE.json",
                   help="with --frames: replay input events (a JSON list; see docs/viewer.md)")
    p.add_argument("--autosave", choices=("ask", "restore", "discard"), default="ask",
                   help="an autosave newer than the layer (edits left unsaved by a crash): ask in a modal "
                        "(default), restore it, or discard it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Check the inputs, then open the window."""
    size = parse_size(args.size)
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames {args.frames} must be >= 1")
    if args.screenshot:
        if args.frames is None:
            raise InputError("--screenshot needs --frames N (the frame to capture)")
        if Path(args.screenshot).suffix.lower() != ".png":
            raise InputError(f"--screenshot '{args.screenshot}' must be a .png file")
        check_writable(Path(args.screenshot), "--screenshot")
    script = _read_script(args.script) if args.script else None
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError("modan view needs a display and none is set (DISPLAY); on a headless machine run "
                         "it under a virtual one: xvfb-run -a modan view STAGE")
    try:
        from modan_usd_viewer import app as viewer_app
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        raise InputError(f"modan view needs the viewer extra ('{missing}' is not installed): {INSTALL_HINT}") from None
    try:
        app = viewer_app.run(args.stage, layer=args.layer, frames=args.frames, screenshot=args.screenshot,
                             size=size, play=args.play, script=script, autosave=args.autosave)
    except RuntimeError as exc:
        if "glfw" not in str(exc).lower():
            raise
        raise InputError(f"could not open the viewer window ({str(exc).strip()}); is the display reachable?") from None
    for line in app.messages:
        sys.stderr.write(f"modan view: {line}\n")
    if app.error:
        raise InputError(app.error)
    return 0


def _read_script(path: str) -> list[dict]:
    """The ``--script`` events: a JSON list of objects with an ``at`` frame."""
    try:
        events = json.loads(Path(path).read_text())
    except OSError as exc:
        raise InputError(f"--script '{path}' cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise InputError(f"--script '{path}' is not JSON ({exc})") from None
    if not isinstance(events, list) or not all(isinstance(e, dict) for e in events):
        raise InputError(f"--script '{path}' must hold a JSON list of event objects")
    return events
