"""``modan demo``: the main job on built-in data; it grows with every capability.

Builds the three humanoid presets, checks them, and writes the USD files and
a ``summary.json`` into the folder it names.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from modan_usd.cli.common import EXIT_FAILED, add_json, emit, message
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser("demo", help="run the main job on built-in data and write the results to a folder")
    p.add_argument("-o", "--output", default="modan_demo", metavar="DIR", help="output folder (created)")
    add_json(p)
    p.set_defaults(func=run)


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    tmp.replace(path)


def run(args: argparse.Namespace) -> int:
    """Build, check and write the demo characters."""
    from modan_usd.character.humanoid import PRESET_DOFS, build_humanoid
    from modan_usd.character.summary import summarize
    from modan_usd.usd.character_writer import write_character
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"-o '{out}' exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"output": str(out.resolve()), "characters": {}}
    failed = False
    for dof in PRESET_DOFS:
        character = build_humanoid(dof, 1.75, 70.0, name="Humanoid")
        stage = new_stage()
        write_character(stage, character)
        path = save_stage_as(stage, out / f"humanoid{dof}.usda")
        entry = summarize(character) | {"file": path.name} | _check(path)
        failed |= entry["check_errors"] > 0
        summary["characters"][f"humanoid{dof}"] = entry
        message(f"demo: wrote {path} ({dof} DOF, {entry['total_mass_kg']:.1f} kg, {entry['height_m']:.3f} m, "
                f"check: {entry['check_errors']} errors, {entry['check_warnings']} warnings)")
    summary["pose"] = _pose(out / "humanoid54.usda", out / "pose.usda")
    failed |= summary["pose"]["status"] != "converged"
    message(f"demo: posed humanoid54 (left hand reaching, both feet pinned): {summary['pose']['status']}, "
            f"wrote {out / 'pose.usda'}")
    summary["jump"] = _jump(out)
    failed |= summary["jump"]["metrics_after"]["range_violations"] > 0
    summary["retarget"] = _retarget(out)
    summary["impulse"] = _impulse(out)
    summary["playblast"] = _playblast(out / "jump.usda", out)
    _write_json(out / "summary.json", summary)
    lines = [f"demo output in {out.resolve()}:"]
    lines += [f"  {name}: {e['dof']} DOF, {e['links']} links, {e['total_mass_kg']:.2f} kg, {e['height_m']:.3f} m"
              for name, e in summary["characters"].items()]
    jump = summary["jump"]
    rms = (jump["metrics_before"]["root_force_rms_N"], jump["metrics_after"]["root_force_rms_N"])
    lines.append(f"  jump: {jump['frames']} frames from {jump['keys']} keys, optimize {jump['status']}, root residual "
                 f"{rms[0]:.1f} -> {rms[1]:.2f} N RMS, at most {jump['contacts_per_frame_max']} body-ground contact "
                 "points per frame (coal, 5 mm)")
    rt = summary["retarget"]
    lines.append(f"  retarget: the jump on a 2x character, {rt.get('frames')} frames (Froude), "
                 f"{rt.get('links_fixed_by_hand')} links fixed by hand, contacts held: "
                 f"{rt.get('metrics', {}).get('contacts_held')}")
    hit = summary["impulse"]
    lines.append(f"  impulse: walking character hit on the head, exit {hit['exit']}, layer {hit['layer']}")
    if summary["playblast"].get("contact_sheet"):
        lines.append(f"  playblast: {out / 'playblast'}, contact sheet {out / summary['playblast']['contact_sheet']}")
    lines.append(f"  summary: {out / 'summary.json'}")
    emit(args, summary, "\n".join(lines))
    return EXIT_FAILED if failed else 0


def _pose(character_path: Path, layer_path: Path) -> dict[str, Any]:
    """One-operation posing: the left hand reaches forward and down while both feet stay pinned."""
    import numpy as np

    from modan_usd.character.pinocchio_model import build_model, link_placements
    from modan_usd.solvers.ik import Drag, Pin, Posture, solve_ik
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    stage = open_edit_stage(character_path, layer_path)
    kin = build_model(read_character(stage))
    q0 = kin.neutral()
    hand = kin.character.index("LeftHand")
    target = link_placements(kin, q0)[hand, :3, 3] + np.array([-0.25, -0.35, 0.35])
    conditions = [Pin("LeftFoot"), Pin("RightFoot"), Drag("LeftHand", target, level=1), Posture("start", level=2)]
    q, report = solve_ik(kin, q0, conditions)
    write_poses(stage, kin, np.array([0.0]), q[None], key=True)
    save_edit_layer(stage, layer_path, character_path)
    return {"status": report.status.value, "iterations": report.iterations, "layer": layer_path.name,
            "residuals_m": {r.label: r.position_error_m for r in report.residuals}}


def _jump(out: Path) -> dict[str, Any]:
    """Keys of a vertical jump -> dynamic interpolation -> relaxed dynamics optimization -> contacts."""
    import numpy as np

    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.collision import build_scene, query_motion
    from modan_usd.solvers.motion import compute_metrics, interpolate_dynamic, optimize_motion
    from modan_usd.solvers.motion.examples import vertical_jump
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.motion_stage import write_results
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    base = out / "humanoid54.usda"
    stage = open_edit_stage(base, out / "jump_keys.usda")
    kin = build_model(read_character(stage))
    tcps = float(stage.GetTimeCodesPerSecond())
    keys = vertical_jump(kin).keyframes()
    write_poses(stage, kin, keys.times_s * tcps, keys.Q, key=True)
    save_edit_layer(stage, out / "jump_keys.usda", base)
    message(f"demo: wrote {keys.n_keys} jump keys to {out / 'jump_keys.usda'}")
    motion, _ = interpolate_dynamic(kin, keys, tcps)
    stage = open_edit_stage(out / "jump_keys.usda", out / "jump_interp.usda")
    write_poses(stage, kin, motion.times_s * tcps, motion.Q)
    save_edit_layer(stage, out / "jump_interp.usda", out / "jump_keys.usda")
    before = compute_metrics(kin, motion, reference=keys)
    result = optimize_motion(kin, motion)
    after = compute_metrics(kin, result.motion, result.contacts, reference=keys)
    stage = open_edit_stage(out / "jump_interp.usda", out / "jump.usda")
    anim = write_poses(stage, kin, motion.times_s * tcps, result.motion.Q)
    write_results(stage, anim, motion.times_s * tcps, result.tau_Nm, result.contact_forces_N, result.contacts.active,
                  result.root_residual, [p.name for p in result.contacts.points])
    save_edit_layer(stage, out / "jump.usda", out / "jump_interp.usda")
    contacts, _ = query_motion(build_scene(kin, self_collision=False), result.motion.Q, 0.005)
    per_frame = contacts.count_per_frame()
    message(f"demo: jump optimized ({result.message}); wrote {out / 'jump.usda'}")
    return {"frames": motion.n_frames, "keys": keys.n_keys, "status": result.status.value, "message": result.message,
            "metrics_before": before.as_dict(), "metrics_after": after.as_dict(), "layer": "jump.usda",
            "contacts_per_frame_max": int(np.max(per_frame)) if per_frame.size else 0}


def _cli_json(argv: list[str]) -> tuple[int, dict[str, Any]]:
    """Run another ``modan`` subcommand in-process with ``--json`` and return its exit code and object."""
    import contextlib
    import io

    from modan_usd.cli.main import main

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main([*argv, "--json"])
    text = buffer.getvalue().strip()
    return code, (json.loads(text) if text.startswith("{") else {})


def _retarget(out: Path) -> dict[str, Any]:
    """The jump on a character twice the size (3.5 m, 8x the mass), with Froude time scaling."""
    from modan_usd.character.humanoid import build_humanoid
    from modan_usd.usd.character_writer import write_character
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    stage = new_stage()
    write_character(stage, build_humanoid(54, 3.5, 560.0, name="Giant"))
    save_stage_as(stage, out / "giant54.usda")
    code, report = _cli_json(["retarget", str(out / "jump.usda"), "--to", str(out / "giant54.usda"),
                              "-o", str(out / "jump_giant.usda"), "--time-scale", "froude"])
    message(f"demo: retargeted the jump to a 2x character (exit {code}), wrote {out / 'jump_giant.usda'}")
    return {"exit": code, "layer": "jump_giant.usda"} | {k: v for k, v in report.items() if not isinstance(v, list)}


def _impulse(out: Path) -> dict[str, Any]:
    """The paper's Table 3 case in one command: a walking character hit on the head."""
    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.motion.examples import walk
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    base = out / "humanoid54.usda"
    stage = open_edit_stage(base, out / "walk.usda")
    kin = build_model(read_character(stage))
    motion = walk(kin, steps=6)
    write_poses(stage, kin, motion.times_s * float(stage.GetTimeCodesPerSecond()), motion.Q)
    save_edit_layer(stage, out / "walk.usda", base)
    code, report = _cli_json(["impulse", str(out / "walk.usda"), "--link", "Head", "--at", "0.5",
                              "--impulse", "6,0,-4", "-o", str(out / "walk_hit.usda")])
    message(f"demo: hit the walking character on the head (exit {code}), wrote {out / 'walk_hit.usda'}")
    return {"exit": code, "layer": "walk_hit.usda"} | {k: v for k, v in report.items() if not isinstance(v, list)}


def _playblast(stage_path: Path, out: Path) -> dict[str, Any]:
    """A PNG playblast and contact sheet of the jump, when the viewer extra and EGL are available."""
    try:
        from modan_usd.cli.cmd_render import render_stage

        (out / "playblast").mkdir(exist_ok=True)
        summary = render_stage(stage_path, out / "playblast" / "frame.####.png", size=(640, 360),
                               contact_sheet=out / "contact_sheet.png", overlays="joints,com")
    except (ImportError, InputError) as exc:
        message(f"demo: playblast skipped ({exc})")
        return {"skipped": str(exc)}
    message(f"demo: playblast in {out / 'playblast'}, contact sheet {out / 'contact_sheet.png'}")
    return {"frames": summary.get("frames", summary.get("n_frames")), "contact_sheet": "contact_sheet.png"}


def _check(path: Path) -> dict[str, Any]:
    """Run the consistency checker on a written character."""
    from modan_usd.usd.consistency import check_stage_file

    report = check_stage_file(path)
    return {"check_errors": len(report.errors), "check_warnings": len(report.warnings)}
