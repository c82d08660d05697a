"""``modan impulse``: an external impulse on a link of a moving character; it responds and returns."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from modan_usd.cli.common import add_json, emit, finite_float, parse_vector, positive_float
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``impulse`` subcommand."""
    p = sub.add_parser("impulse", help="hit a link of the moving character; it responds and returns to its motion",
                       description="Apply an impulse (N s, world axes) at a point of a link at time T: the velocity "
                                   "jumps by the constrained impact equations (planted feet held), then the body "
                                   "tracks its original motion with PD gains from the stiffness weights and "
                                   "returns to it. Writes a new layer over STAGE (see docs/impulse.md).")
    p.add_argument("stage", metavar="STAGE", help="stage whose bound SkelAnimation is the motion")
    p.add_argument("--link", required=True, metavar="LINK", help="the hit link (e.g. Head)")
    p.add_argument("--at", required=True, type=finite_float, metavar="T",
                   help="impact time, s from time code 0 (rounded to the nearest frame)")
    p.add_argument("--impulse", required=True, metavar="X,Y,Z", help="impulse in world axes, N s")
    p.add_argument("--point", default=None, metavar="X,Y,Z",
                   help="hit point in the link's joint frame, stage units (default: the link's centre of mass)")
    p.add_argument("--time-constant", type=positive_float, default=0.3, metavar="S",
                   help="tracking time constant tau, s (omega = 1/tau for a stiffness weight of 1)")
    p.add_argument("--return-time", type=positive_float, default=None, metavar="S",
                   help="time after the hit when the motion is the original again (default 8 tau)")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="new layer (.usda/.usdc) over STAGE")
    p.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Apply the impulse and write the layer."""
    from modan_usd.cli.cmd_motion import _contacts, _load, _motion_from_stage
    from modan_usd.reuse.impulse_response import ResponseSettings, apply_impulse
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, refuse_input_overwrite, save_edit_layer, stage_meters_per_unit

    out = refuse_input_overwrite(args.output, args.stage)
    impulse = parse_vector(args.impulse, 3, "--impulse")
    stage, kin = _load(args.stage, args.prim)
    kin.character.index(args.link)  # unknown link: one line naming the links
    point = None
    if args.point is not None:
        point = parse_vector(args.point, 3, "--point") * stage_meters_per_unit(stage)
    motion, tcps = _motion_from_stage(stage, kin, args.prim)
    if motion.n_frames < 2:
        raise InputError(f"'{args.stage}' has no motion to hit (its animation has {motion.n_frames} sample)")
    start, end = float(motion.times_s[0]), float(motion.times_s[-1])
    half = 0.5 / motion.fps
    if not start - half <= args.at <= end + half:
        raise InputError(f"--at {args.at:g} s is outside the motion ({start:g}-{end:g} s)")
    settings = ResponseSettings(time_constant_s=args.time_constant, return_s=args.return_time)
    settings.resolved()
    contacts = _contacts(stage, kin, motion.times_s, args.prim)
    result = apply_impulse(kin, motion.Q, motion.fps, args.link, args.at - start, impulse, point, contacts, settings)
    changed = np.flatnonzero(np.abs(result.Q - motion.Q).max(axis=1) > 0.0)
    edit = open_edit_stage(args.stage, out)
    if changed.size:
        # the stage's own time codes (times_s * tcps is off by an ulp, which would add samples)
        codes = np.round(motion.times_s[changed] * tcps, 9)
        write_poses(edit, kin, codes, result.Q[changed], prim_path=args.prim)
    written = save_edit_layer(edit, out, args.stage)
    jump = result.jump
    hit_t = float(motion.times_s[result.frame])
    payload: dict[str, Any] = {
        "output": str(written), "link": args.link, "frame": result.frame, "time_s": hit_t,
        "impulse_Ns": impulse, "point_world_m": jump.point_world_m,
        "effective_mass_kg": jump.effective_mass_kg, "point_velocity_jump_mps": jump.point_velocity_jump_mps,
        "planted_points_at_hit": int(result.contacts.planted[result.frame].sum()),
        "peak_deviation_m": result.peak_deviation_m, "returned_within_1cm_s": result.returned_s,
        "return_s": result.return_s, "fade_start_s": result.fade_start_s,
        "returned_by_end": hit_t + result.return_s <= float(motion.times_s[-1]) + 1e-9,
        "skate_mm_per_frame": result.skate_mm_per_frame,
        "extra_skate_mm_per_frame": result.extra_skate_mm_per_frame,
        "contact_error_m": result.contact_error_m, "frames_changed": int(changed.size),
    }
    along = float(np.dot(jump.point_velocity_jump_mps, impulse) / max(np.linalg.norm(impulse), 1e-300))
    returned = ("never within the motion" if result.returned_s is None
                else f"within 1 cm after {result.returned_s:.3f} s")
    lines = [f"impulse {np.array2string(impulse, precision=3, separator=', ')} N s on {args.link} at "
             f"{hit_t:.3f} s (frame {result.frame}): effective mass {jump.effective_mass_kg:.3f} kg, "
             f"hit point velocity jump {along:.3f} m/s along the impulse",
             f"  peak deviation {result.peak_deviation_m * 100:.2f} cm; back {returned} "
             f"(exactly the original from {result.return_s:.3f} s after the hit)",
             f"  planted points: skating {result.skate_mm_per_frame:.3f} mm/frame "
             f"(+{result.extra_skate_mm_per_frame:.2e} mm over the original), "
             f"off their original positions by {result.contact_error_m * 1000:.2e} mm",
             f"  wrote {written} ({changed.size} frames changed)"]
    emit(args, payload, "\n".join(lines))
    return 0
