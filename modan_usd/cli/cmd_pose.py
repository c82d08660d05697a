"""``modan pose``: one-operation posing at a time code: pin links, drag one, write the pose."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from modan_usd.cli.common import EXIT_FAILED, add_json, emit, finite_float, message, parse_vector
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``pose`` subcommand."""
    p = sub.add_parser("pose", help="pose a character in one operation (pins, drags, joint ranges)",
                       description="Drag links to targets while pinned links stay put; joint ranges always hold. "
                                   "Positions are in the stage's units and world frame.")
    p.add_argument("stage", metavar="STAGE")
    p.add_argument("--time", type=finite_float, default=None, metavar="T",
                   help="time code to pose at (default: the stage's start)")
    p.add_argument("--pin", action="append", default=[], metavar="LINK", help="hold LINK's placement (repeatable)")
    p.add_argument("--drag", action="append", default=[], metavar="LINK=X,Y,Z", help="move LINK to a point")
    p.add_argument("--orient", action="append", default=[], metavar="LINK=QW,QX,QY,QZ",
                   help="target world orientation of LINK")
    p.add_argument("--level", action="append", default=[], metavar="LINK=N", help="priority level of LINK's condition")
    p.add_argument("--importance", action="append", default=[], metavar="LINK=W",
                   help="importance of LINK's condition")
    p.add_argument("--no-stored-pins", action="store_true", help="ignore ModanPin prims of the stage")
    p.add_argument("--layer", default=None, metavar="PATH", help="layer that receives the pose (else: report only)")
    p.add_argument("--key", action="store_true", help="mark the time as a keyframe")
    p.add_argument("--accept-compromise", action="store_true",
                   help="write the pose even when some condition cannot be met")
    p.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    add_json(p)
    p.set_defaults(func=run)


def _pairs(items: list[str], flag: str) -> list[tuple[str, str]]:
    out = []
    for item in items:
        if "=" not in item:
            raise InputError(f"{flag} '{item}' must look like LINK=VALUE")
        link, value = item.split("=", 1)
        if any(seen == link.strip() for seen, _ in out):
            raise InputError(f"{flag} names link '{link.strip()}' twice; give it once")
        out.append((link.strip(), value.strip()))
    return out


def _number_map(items: list[str], flag: str, kind: type) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for link, value in _pairs(items, flag):
        try:
            number = kind(value)
        except ValueError:
            raise InputError(f"{flag} {link}={value}: '{value}' is not a valid {kind.__name__}") from None
        if not np.isfinite(number) or number < 0:
            raise InputError(f"{flag} {link}={value} must be a finite number >= 0")
        out[link] = number
    return out


def run(args: argparse.Namespace) -> int:
    """Pose and (with ``--layer``) write."""
    from scipy.spatial.transform import Rotation

    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.ik import Drag, Pin, Posture, solve_ik
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.character_reader import find_skel_root, read_character
    from modan_usd.usd.motion_io import read_motion
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, open_stage, save_edit_layer, stage_meters_per_unit

    stage = open_stage(args.stage)
    character = read_character(stage, args.prim)
    kin = build_model(character)
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    time = start if args.time is None else args.time
    if not start <= time <= end and not args.key:
        raise InputError(f"--time {time:g} is outside the stage's range {start:g}-{end:g}; "
                         "add --key to make a new key there")
    mpu = stage_meters_per_unit(stage)
    levels = _number_map(args.level, "--level", int)
    importance = _number_map(args.importance, "--importance", float)
    drags = {link: parse_vector(v, 3, f"--drag {link}") * mpu for link, v in _pairs(args.drag, "--drag")}
    orients = {}
    for link, v in _pairs(args.orient, "--orient"):
        w, x, y, z = parse_vector(v, 4, f"--orient {link}")
        if abs(np.linalg.norm([w, x, y, z]) - 1.0) > 1e-3:
            raise InputError(f"--orient {link}={v} is not a unit quaternion (norm {np.linalg.norm([w, x, y, z]):.4f})")
        orients[link] = Rotation.from_quat([x, y, z, w]).as_matrix()
    pins = list(dict.fromkeys(args.pin))  # a link pinned twice is pinned once
    for link in [*pins, *drags, *orients, *levels, *importance]:
        character.index(link)
    for link in pins:
        if link in drags:
            raise InputError(f"link '{link}' is both pinned and dragged to another point; choose one")
        if link in orients:
            raise InputError(f"link '{link}' is both pinned and turned by --orient; choose one")
    for flag, given in (("--level", levels), ("--importance", importance)):
        idle = [link for link in given if link not in {*pins, *drags, *orients}]
        if idle:
            raise InputError(f"{flag} {idle[0]}: '{idle[0]}' is not pinned, dragged or turned in this call, so "
                             "it has no condition to weigh")
    def extra(link: str, default_level: int) -> dict[str, Any]:
        return {"level": levels.get(link, default_level), "importance": importance.get(link, 1.0)}
    # default priorities: pins (0) are never disturbed by drags (1); posture comes last
    conditions: list[Any] = [Pin(link, "both", **extra(link, 0)) for link in pins]
    conditions += [Drag(link, p, R_world_target=orients.get(link), **extra(link, 1)) for link, p in drags.items()]
    conditions += [Pin(link, "orientation", R_world_target=R, **extra(link, 1))
                   for link, R in orients.items() if link not in drags]
    stored = [] if args.no_stored_pins else [
        p for p in read_pins(stage, find_skel_root(stage, args.prim)) if p.kind == "pin" and p.active_at(time)]
    for p in stored:
        if p.link in drags:
            raise InputError(f"link '{p.link}' is pinned on the stage ({p.name}) and dragged; "
                             "use --no-stored-pins or drag another link")
        conditions.append(Pin.from_stored(p))
    if not drags and not orients:
        message("pose: nothing is dragged; the pose only moves into the joint ranges")
    conditions.append(Posture("start", level=max([1, *[c.level + 1 for c in conditions]])))
    _, Q0 = read_motion(stage, kin, np.array([time]), args.prim)
    q, report = solve_ik(kin, Q0[0], conditions)
    payload = {
        "time": time, "status": report.status.value, "iterations": report.iterations,
        "residuals": [{"condition": r.label, "level": r.level, "importance": r.importance,
                       "position_error_m": r.position_error_m, "orientation_error_rad": r.orientation_error_rad,
                       "met": r.met} for r in report.residuals],
        "unmet": [r.label for r in report.unmet], "active_limits": list(report.active_limits),
        "stored_pins": [p.name for p in stored], "layer": None,
    }
    ok = report.converged or args.accept_compromise
    if args.layer and ok:
        edit = open_edit_stage(args.stage, args.layer)
        write_poses(edit, kin, np.array([time]), q[None], key=args.key, prim_path=args.prim)
        payload["layer"] = str(save_edit_layer(edit, args.layer, args.stage))
    lines = [f"pose at t={time:g}: {report.status.value} after {report.iterations} iterations"]
    lines += [f"  {r.label:<24} level {r.level}  {r.position_error_m * 1000:9.4f} mm  "
              f"{np.degrees(r.orientation_error_rad):8.4f} deg  {'met' if r.met else 'NOT MET'}"
              for r in report.residuals]
    if payload["layer"]:
        lines.append(f"  wrote {payload['layer']}" + (" (key)" if args.key else ""))
    elif args.layer:
        lines.append("  nothing written: a condition is not met (use --accept-compromise to write the best compromise)")
    emit(args, payload, "\n".join(lines))
    return 0 if report.converged else EXIT_FAILED
