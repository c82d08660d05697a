"""``modan interpolate``, ``modan optimize`` and ``modan metrics``: motion generation on the stage."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from modan_usd.cli.common import EXIT_FAILED, add_json, emit, message, positive_float
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the three subcommands."""
    p = sub.add_parser("interpolate", help="fill the frames between keys (geometric, then dynamic through IK)")
    p.add_argument("stage", metavar="STAGE")
    p.add_argument("--fps", type=positive_float, default=None, help="frames per second (default: time codes/s)")
    p.add_argument("--method", choices=("linear", "spline"), default="linear",
                   help="link-pose interpolation: lerp/slerp (the paper) or a C1 spline")
    p.add_argument("--space", choices=("links", "joints"), default="links",
                   help="interpolate link poses and solve IK (links, the paper) or joint values directly")
    p.add_argument("--layer", required=True, metavar="PATH", help="layer that receives the frames")
    p.add_argument("--prim", default=None)
    p.add_argument("--no-stored-pins", action="store_true",
                   help="ignore the stage's posing pins (ModanPin of kind pin); links space only")
    add_json(p)
    p.set_defaults(func=run_interpolate)

    p = sub.add_parser("optimize", help="relaxed inverse/forward dynamics optimization of the motion")
    p.add_argument("stage", metavar="STAGE")
    p.add_argument("--relaxation", type=float, default=None, metavar="K", help="relaxation k in (0, 1)")
    p.add_argument("--tolerance", type=float, default=None, metavar="E", help="epsilon on the squared corrections")
    p.add_argument("--max-iter", type=int, default=100, metavar="N")
    p.add_argument("--keys", choices=("keep", "replace"), default="keep")
    p.add_argument("--plain-relaxation", action="store_true",
                   help="no tail extrapolation: every step is k times the correction or less (the paper's scheme)")
    p.add_argument("--layer", required=True, metavar="PATH", help="layer that receives the optimized motion")
    p.add_argument("--prim", default=None)
    add_json(p)
    p.set_defaults(func=run_optimize)

    p = sub.add_parser("metrics", help="physical plausibility metrics of a motion")
    p.add_argument("stage", metavar="STAGE")
    p.add_argument("--prim", default=None)
    add_json(p)
    p.set_defaults(func=run_metrics)


def _load(stage_path: str, prim: str | None):
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.stage_io import open_stage

    stage = open_stage(stage_path)
    kin = build_model(read_character(stage, prim))
    return stage, kin


def _contacts(stage, kin, times_s, prim):
    """The stage's contacts on the frames at ``times_s`` (s), or None when it stores none."""
    from modan_usd.solvers.motion import foot_contact_points, schedule_from_intervals
    from modan_usd.usd.motion_stage import contact_intervals_s

    intervals = contact_intervals_s(stage, prim)
    if not intervals:
        return None  # detected by the solver
    return schedule_from_intervals(foot_contact_points(kin), times_s, intervals)


def _stage_pins(stage, prim):
    """The stage's posing pins (``ModanPin`` of kind ``pin``)."""
    from modan_usd.usd.annotations_io import read_pins
    from modan_usd.usd.character_reader import find_skel_root

    return [p for p in read_pins(stage, find_skel_root(stage, prim)) if p.kind == "pin"]


def run_interpolate(args: argparse.Namespace) -> int:
    """Keys -> every frame, the stage's posing pins and contacts held (links space)."""
    from modan_usd.solvers.ik import Pin
    from modan_usd.solvers.motion import Keyframes, interpolate_configurations, interpolate_dynamic
    from modan_usd.solvers.motion.keyframes import frame_grid
    from modan_usd.usd.motion_stage import read_keys, time_codes_per_second
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    stage, kin = _load(args.stage, args.prim)
    edit = open_edit_stage(args.stage, args.layer)  # a bad --layer fails before the work (nothing written yet)
    tcps = time_codes_per_second(stage)
    fps = args.fps or tcps
    key_codes, Qk = read_keys(stage, kin, args.prim)
    keys = Keyframes(key_codes / tcps, Qk)
    stored: list[Any] = []
    contacts = None
    if args.space == "links":
        stored = [] if args.no_stored_pins else _stage_pins(stage, args.prim)
        times, _ = frame_grid(keys, fps)
        contacts = _contacts(stage, kin, times, args.prim)
        pins = [(Pin.from_stored(p), p.start_time / tcps, p.end_time / tcps) for p in stored]
        motion, _ = interpolate_dynamic(kin, keys, fps, args.method, contacts=contacts, pins=pins)
    else:
        motion = interpolate_configurations(kin, keys, fps, args.method)
    write_poses(edit, kin, motion.times_s * tcps, motion.Q, prim_path=args.prim)
    path = save_edit_layer(edit, args.layer, args.stage)
    payload = {"frames": motion.n_frames, "keys": int(motion.key_mask.sum()), "fps": fps, "method": args.method,
               "space": args.space, "layer": str(path), "stored_pins": [p.name for p in stored],
               "stage_contacts": contacts is not None}
    emit(args, payload, f"interpolated {motion.n_frames} frames between {payload['keys']} keys "
                        f"({args.method}, {args.space}) into {path}")
    return 0


def _motion_from_stage(stage, kin, prim):
    from modan_usd.solvers.motion import Motion
    from modan_usd.usd.motion_stage import check_uniform, read_samples, time_codes_per_second

    tcps = time_codes_per_second(stage)
    codes, Q, is_key = read_samples(stage, kin, prim)
    step = check_uniform(codes)
    return Motion(codes / tcps, Q, is_key, tcps / step), tcps


def run_optimize(args: argparse.Namespace) -> int:
    """Interpolated motion -> dynamically consistent motion."""
    from tqdm import tqdm

    from modan_usd.solvers.motion import OptimizeOptions, compute_metrics, optimize_motion
    from modan_usd.solvers.motion.options import check_options
    from modan_usd.usd.motion_stage import write_results
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    if args.max_iter < 1:
        raise InputError(f"--max-iter {args.max_iter} must be >= 1")
    stage, kin = _load(args.stage, args.prim)
    motion, tcps = _motion_from_stage(stage, kin, args.prim)
    edit = open_edit_stage(args.stage, args.layer)  # a bad --layer fails before the passes (nothing written yet)
    contacts = _contacts(stage, kin, motion.times_s, args.prim)
    options = OptimizeOptions(relaxation=args.relaxation, epsilon=args.tolerance, max_iter=args.max_iter,
                              keys=args.keys, tail_extrapolation=not args.plain_relaxation)
    check_options(kin, motion, options)  # bad settings fail before any output
    keys = motion.keyframes() if motion.key_mask.sum() >= 2 else None
    before = compute_metrics(kin, motion, contacts, reference=keys)
    with tqdm(total=args.max_iter, desc="optimize", unit="pass", file=__import__("sys").stderr,
              disable=args.json, leave=False) as bar:
        result = optimize_motion(kin, motion, contacts, options, progress=lambda record: _advance(bar, record))
    after = compute_metrics(kin, result.motion, result.contacts, reference=keys)
    payload: dict[str, Any] = {
        "status": result.status.value, "message": result.message, "iterations": len(result.iterations),
        "metrics_before": before.as_dict(), "metrics_after": after.as_dict(),
        "infeasible_frames": list(result.infeasible_frames), "layer": None,
        "iteration_log": [asdict(record) for record in result.iterations],
        "limit_repair": [asdict(record) for record in result.repairs],
        "contacts": result.contacts.describe(motion.times_s),
    }
    anim = write_poses(edit, kin, motion.times_s * tcps, result.motion.Q, prim_path=args.prim)
    write_results(edit, anim, motion.times_s * tcps, result.tau_Nm, result.contact_forces_N,
                  result.contacts.active, result.root_residual, [p.name for p in result.contacts.points])
    payload["layer"] = str(save_edit_layer(edit, args.layer, args.stage))
    report_path = Path(args.layer).with_suffix(".report.json")
    payload["report"] = str(report_path)
    payload["plot"] = _plot(Path(args.layer).with_suffix(".report.png"), motion, result)
    tmp = report_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    tmp.replace(report_path)
    lines = [f"optimize: {result.message}", f"{'metric':<30} {'before':>12} {'after':>12}"]
    for key, value in before.as_dict().items():
        lines.append(f"{key:<30} {_fmt(value):>12} {_fmt(after.as_dict()[key]):>12}")
    lines.append(f"wrote {payload['layer']} and {report_path}")
    emit(args, payload, "\n".join(lines))
    return 0 if result.converged else EXIT_FAILED


def _advance(bar: Any, record: Any) -> None:
    """One pass, or one round of the torque-limit repair (the bar then counts those)."""
    from modan_usd.solvers.motion import RepairRecord

    if isinstance(record, RepairRecord) and record.round == 1:
        bar.reset()
        bar.total = None  # rounds until nothing is over: not known ahead
        bar.set_description("optimize: torque-limit repair")
        bar.unit = "round"
    bar.update(1)


def _plot(path: Path, motion: Any, result: Any) -> str | None:
    """The PNG plot next to the report (needs matplotlib, in the ``[viewer]`` extra)."""
    try:
        from modan_usd_viewer.report_plot import plot_optimization
    except ImportError as exc:
        message(f"optimize: no plot ({exc}); install 'modan-usd[viewer]' for it")
        return None
    correction = np.array([r.correction_sq for r in result.iterations])
    plot_optimization(path, motion.times_s, result.root_residual, result.tau_Nm, result.contact_forces_N,
                      correction, title=result.message[:90])
    return str(path)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def run_metrics(args: argparse.Namespace) -> int:
    """Print the metrics of the stage's motion."""
    from modan_usd.solvers.motion import compute_metrics

    stage, kin = _load(args.stage, args.prim)
    motion, _ = _motion_from_stage(stage, kin, args.prim)
    contacts = _contacts(stage, kin, motion.times_s, args.prim)
    keys = motion.keyframes() if motion.key_mask.sum() >= 2 else None
    metrics = compute_metrics(kin, motion, contacts, reference=keys).as_dict()
    emit(args, metrics | {"frames": motion.n_frames, "fps": motion.fps},
         "\n".join(f"{k:<30} {_fmt(v):>12}" for k, v in metrics.items()))
    message(f"metrics over {motion.n_frames} frames at {motion.fps:g} fps")
    return 0
