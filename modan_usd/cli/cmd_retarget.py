"""``modan retarget`` and ``modan exaggerate``: reuse a motion on another character, or in another style."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from modan_usd.cli.common import EXIT_FAILED, add_json, emit, finite_float, message
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``retarget`` and ``exaggerate`` subcommands."""
    r = sub.add_parser("retarget", help="put a character's motion on another character of other size and proportions",
                       description="Map joints by role, align the rest poses, scale the root path by leg length, "
                                   "hold the detected foot plants with the posing solver, optionally rescale time "
                                   "by dynamic similarity (Froude). Writes a layer over TARGET with the motion.")
    r.add_argument("source", metavar="SOURCE", help="stage whose bound SkelAnimation is the motion")
    r.add_argument("--to", dest="target", required=True, metavar="TARGET", help="the character to put it on")
    r.add_argument("-o", "--output", required=True, metavar="PATH", help="new layer (.usda/.usdc) over TARGET")
    r.add_argument("--contacts", default="auto", metavar="auto|STAGE",
                   help="'auto' detects foot plants; else a stage with ModanPin contacts on the source's links")
    r.add_argument("--time-scale", choices=("froude", "none"), default="none",
                   help="froude: duration times sqrt(size ratio) (dynamic similarity)")
    r.add_argument("--optimize", action="store_true", help="then run the dynamics optimization with the "
                                                           "target's masses (when available)")
    r.add_argument("--map", metavar="FILE", help="joint-to-role map of the source (.json/.toml)")
    r.add_argument("--target-map", metavar="FILE", help="joint-to-role map of the target")
    r.add_argument("--prim", default=None, help="SkelRoot of the source (default: the first)")
    add_json(r)
    r.set_defaults(func=run_retarget)

    e = sub.add_parser("exaggerate", help="scale a motion's joint swings about its neutral pose, keeping contacts",
                       description="proud: chest up, shoulders back, head up, bigger arm swing and stride; "
                                   "dejected: forward lean, head down, small arm swing; custom: the --roles' "
                                   "deviation from the neutral (mean) pose grows by --amount. Foot plants hold.")
    e.add_argument("stage", metavar="STAGE")
    e.add_argument("--style", required=True, choices=("proud", "dejected", "custom"))
    e.add_argument("--amount", required=True, type=finite_float, metavar="A", help="0 = unchanged; 1 = full style")
    e.add_argument("--roles", nargs="+", metavar="ROLE", help="roles or link names to style (custom: required)")
    e.add_argument("-o", "--output", required=True, metavar="PATH", help="new layer (.usda/.usdc) over STAGE")
    e.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    add_json(e)
    e.set_defaults(func=run_exaggerate)


def _with_map(character: Any, kin: Any, path: str | None, what: str) -> tuple[Any, Any]:
    """The character with roles from a map file (others guessed), and its model."""
    if not path:
        return character, kin
    import numpy as np

    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.reuse.kinematics import link_poses
    from modan_usd.reuse.mapping import assign_roles, load_role_map

    role_map = load_role_map(path)
    role_map.check(list(character.link_names), what)
    T = link_poses(kin, kin.neutral()[None])[0]
    parents = np.array([link.parent for link in character.links])
    guesses = assign_roles(list(character.link_names), parents, T[:, :3, 3], character.up_vector, role_map=role_map)
    character = character.with_links([link.with_(role=g.role) for link, g in zip(character.links, guesses,
                                                                                   strict=True)])
    return character, build_model(character)


def _contact_pins(plants: Any) -> list[Any]:
    from modan_usd.character.annotations import StoredPin

    return [StoredPin(name=f"contact_{p.link}_{k}", link=p.link, kind="contact", mode="position",
                      p_world_target_m=p.p_world_m, start_time=float(p.start), end_time=float(p.stop - 1))
            for k, p in enumerate(plants)]


def _metrics_payload(metrics: Any, leg_m: float) -> dict[str, Any]:
    return {"max_skate_m": metrics.max_skate_m, "max_plant_error_m": metrics.max_plant_error_m,
            "max_penetration_m": metrics.max_penetration_m, "range_excess_rad": metrics.range_excess_rad,
            "planted_link_frames": metrics.planted_frames, "contacts_held": metrics.holds(leg_m)}


def run_retarget(args: argparse.Namespace) -> int:
    """Retarget and write the layer."""
    import numpy as np

    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.reuse.metrics import contact_metrics
    from modan_usd.reuse.optimize_bridge import optimize, optimizer_available
    from modan_usd.reuse.retarget import RetargetOptions, character_roles, contacts_from_pins, retarget, size_of
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.bvh_stage import read_stage_motion, write_motion_layer
    from modan_usd.usd.character_reader import find_skel_root, read_character
    from modan_usd.usd.stage_io import open_stage, refuse_input_overwrite

    out = refuse_input_overwrite(args.output, args.source, args.target)
    if Path(args.target).suffix.lower() == ".usdz":
        raise InputError(f"--to '{args.target}' is a .usdz package; rig or export it to .usda/.usdc first")
    src_stage = open_stage(args.source)
    s_char, s_kin, times, Q, fps = read_stage_motion(src_stage, args.prim)
    if len(times) < 2:
        raise InputError(f"'{args.source}' has no motion to retarget (its bound SkelAnimation has "
                         f"{len(times)} sample)")
    s_char, s_kin = _with_map(s_char, s_kin, args.map, "source skeleton")
    t_char = read_character(open_stage(args.target), require_links=True)
    t_char, t_kin = _with_map(t_char, build_model(t_char), args.target_map, "target skeleton")
    contacts = None
    if args.contacts != "auto":
        c_stage = open_stage(args.contacts)
        contacts = contacts_from_pins(s_char, read_pins(c_stage, find_skel_root(c_stage)), times)
    result = retarget(s_kin, Q, fps, t_kin, RetargetOptions(time_scale=args.time_scale, contacts=contacts))
    Q_out, note = result.Q, None
    leg_t, _ = size_of(t_kin, character_roles(t_kin))
    if args.optimize:
        ok, note = optimizer_available()
        if ok:
            Q_opt, note = optimize(t_kin, result.Q, result.fps, list(result.plants))
            opt_metrics = contact_metrics(t_kin, Q_opt, result.plants, result.clearance_m)
            if opt_metrics.holds(leg_t):
                Q_out = Q_opt
            else:  # keep what holds the contacts; say why
                note = (f"{note}; not used: its result slides planted feet by "
                        f"{opt_metrics.max_skate_m * 1000:.1f} mm per frame (the kinematic retarget is written)")
        message(f"retarget: --optimize: {note}")
    metrics = contact_metrics(t_kin, Q_out, result.plants, result.clearance_m)
    out_times = np.arange(len(Q_out), dtype=float)
    written = write_motion_layer(args.target, out, t_kin, out_times, Q_out, anim_name="Retargeted", fps=fps,
                                 pins=_contact_pins(result.plants))
    held = metrics.holds(leg_t)
    payload = {
        "output": str(written), "source": s_char.name, "target": t_char.name,
        "pairs": [{"source": a, "target": b, "by": how} for a, b, how in result.pairs],
        "unmapped_target_links": list(result.unmapped_target), "links_fixed_by_hand": 0,
        "size_ratio": result.size_ratio, "size_from": result.size_method, "time_scale": args.time_scale,
        "time_factor": result.time_factor, "fps": fps, "frames_source": int(len(Q)), "frames": int(len(Q_out)),
        "duration_source_s": (len(Q) - 1) / fps, "duration_s": (len(Q_out) - 1) / fps,
        "plants": len(result.plants), "planted_heights_from": result.clearance_from,
        "root_shift_m": result.root_shift_m,
        "solver": {"frames_solved": result.hold.frames_solved, "iterations": result.hold.iterations,
                   "not_converged": result.hold.not_converged, "worst_residual_m": result.hold.worst_residual_m},
        "metrics": _metrics_payload(metrics, leg_t), "optimize": note,
    }
    lines = [f"retargeted {s_char.name} -> {t_char.name}: {len(result.pairs)} joints mapped by role or name, "
             f"0 fixed by hand; size ratio {result.size_ratio:.3f} (from the {result.size_method})",
             f"  {len(Q)} -> {len(Q_out)} frames at {fps:g} fps (time factor {result.time_factor:.3f}, "
             f"{args.time_scale}); {len(result.plants)} foot plants held",
             f"  skating {metrics.max_skate_m * 1000:.3f} mm/frame, plant error {metrics.max_plant_error_m * 1000:.3f} "
             f"mm, penetration {metrics.max_penetration_m * 1000:.3f} mm, joint ranges "
             f"{'held' if metrics.range_excess_rad <= 1e-6 else 'EXCEEDED'}",
             f"  unmapped target links (kept at rest): {', '.join(result.unmapped_target) or 'none'}",
             f"  wrote {written}"]
    if not held:
        lines.append("  check failed: some plants could not be held within the joint ranges (see metrics)")
    emit(args, payload, "\n".join(lines))
    return 0 if held else EXIT_FAILED


def run_exaggerate(args: argparse.Namespace) -> int:
    """Exaggerate and write the layer."""
    import numpy as np

    from modan_usd.reuse.exaggerate import exaggerate
    from modan_usd.reuse.metrics import contact_metrics
    from modan_usd.reuse.retarget import character_roles, size_of
    from modan_usd.usd.bvh_stage import read_stage_motion, write_motion_layer
    from modan_usd.usd.stage_io import open_stage, refuse_input_overwrite

    out = refuse_input_overwrite(args.output, args.stage)
    stage = open_stage(args.stage)
    character, kin, times, Q, fps = read_stage_motion(stage, args.prim, require_links=True)
    if len(times) < 2:
        raise InputError(f"'{args.stage}' has no motion to exaggerate (its bound SkelAnimation has "
                         f"{len(times)} sample)")
    result = exaggerate(kin, Q, fps, style=args.style, amount=args.amount, roles=args.roles)
    metrics = contact_metrics(kin, result.Q, result.plants, result.clearance_m)
    leg, _ = size_of(kin, character_roles(kin))
    written = write_motion_layer(args.stage, out, kin, np.asarray(times, dtype=float), result.Q,
                                 anim_name=args.style.capitalize(), prim_path=args.prim)
    held = metrics.holds(leg)
    payload = {"output": str(written), "style": args.style, "amount": args.amount, "gains": result.gains,
               "offsets_deg": result.offsets_deg, "stride": result.stride, "plants": len(result.plants),
               "frames": int(len(times)), "metrics": _metrics_payload(metrics, leg),
               "solver": {"frames_solved": result.hold.frames_solved, "not_converged": result.hold.not_converged,
                          "worst_residual_m": result.hold.worst_residual_m}}
    gains = ", ".join(f"{k} x{v:.2f}" for k, v in result.gains.items()) or "none"
    offsets = ", ".join(f"{k} {v:+.1f} deg" for k, v in result.offsets_deg.items()) or "none"
    lines = [f"{args.style} x{args.amount:g}: {len(times)} frames, stride x{result.stride:.3f}, "
             f"{len(result.plants)} foot plants held",
             f"  swing gains: {gains}", f"  neutral offsets: {offsets}",
             f"  skating {metrics.max_skate_m * 1000:.3f} mm/frame, "
             f"plant error {metrics.max_plant_error_m * 1000:.3f} mm", f"  wrote {written}"]
    emit(args, payload, "\n".join(lines))
    return 0 if held else EXIT_FAILED
