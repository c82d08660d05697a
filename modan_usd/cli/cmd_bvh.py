"""``modan import-bvh`` and ``modan export-bvh``: motion capture in and out."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from modan_usd.cli.common import add_json, emit, message, positive_float
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``import-bvh`` and ``export-bvh`` subcommands."""
    p = sub.add_parser("import-bvh", help="a BVH file as a full character with its SkelAnimation",
                       description="Import any common BVH (CMU, Mixamo, MotionBuilder, 6-channel joints, any "
                                   "channel order) as a UsdSkel character with MODAN link attributes estimated "
                                   "by role, and its motion. The report states the units assumed.")
    p.add_argument("bvh", metavar="FILE.bvh")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="new USD file (.usdc recommended)")
    units = p.add_mutually_exclusive_group()
    units.add_argument("--scale", type=positive_float, metavar="S", help="metres per file unit")
    units.add_argument("--height", type=positive_float, metavar="M", help="scale the character to this stature, m")
    p.add_argument("--fps", type=positive_float, metavar="F", help="resample the motion to F frames per second")
    p.add_argument("--skip-first-frame", action="store_true", help="drop frame 0 (e.g. CMU's reference T-pose)")
    p.add_argument("--mass", type=positive_float, metavar="KG", help="body mass (default: 22 kg/m^2 x height^2)")
    p.add_argument("--name", metavar="NAME", help="SkelRoot name (default: from the file name)")
    p.add_argument("--map", metavar="FILE", help="joint-to-role map (.json or .toml; see docs/reuse.md)")
    add_json(p)
    p.set_defaults(func=run_import)

    e = sub.add_parser("export-bvh", help="write a stage's motion as a BVH file",
                       description="Write the bound SkelAnimation of a character as BVH. Characters imported from "
                                   "BVH keep their joint names, channel orders, End Sites and unit.")
    e.add_argument("stage", metavar="STAGE")
    e.add_argument("-o", "--output", required=True, metavar="FILE.bvh")
    e.add_argument("--scale", type=positive_float, metavar="S",
                   help="metres per file unit (default: the imported file's, else 1: metres)")
    e.add_argument("--names", metavar="CONVENTION",
                   help="rename joints that have a role: humanik, mixamo, cmu, cmu_asf or snake_case")
    e.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    add_json(e)
    e.set_defaults(func=run_export)


def _name_from(path: Path) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", path.stem) or "Character"
    return f"_{name}" if name[0].isdigit() else name


def run_import(args: argparse.Namespace) -> int:
    """Import the file and write the stage."""
    from modan_usd.reuse.bvh import read_bvh
    from modan_usd.reuse.bvh_import import import_bvh
    from modan_usd.reuse.mapping import load_role_map
    from modan_usd.usd.bvh_stage import bvh_stage
    from modan_usd.usd.stage_io import refuse_input_overwrite, save_stage_as

    out = refuse_input_overwrite(args.output, args.bvh)
    name = args.name or _name_from(Path(args.bvh))
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise InputError(f"--name '{name}' is not a valid prim name (letters, digits, underscores)")
    role_map = load_role_map(args.map) if args.map else None
    bvh = read_bvh(args.bvh)
    imported = import_bvh(bvh, scale=args.scale, height_m=args.height, fps=args.fps,
                          skip_first_frame=args.skip_first_frame, name=name, mass_kg=args.mass, role_map=role_map)
    for note in imported.notes:
        message(f"import-bvh: {note}")
    stage = bvh_stage(imported, source=Path(args.bvh).name)
    written = save_stage_as(stage, out)
    ch = imported.character
    roles = {link.name: link.role for link in ch.links}
    payload = {
        "output": str(written), "character": ch.name, "joints": len(ch.links), "frames": int(len(imported.times)),
        "fps": imported.fps, "skipped_first_frame": bool(args.skip_first_frame),
        "units": {"meters_per_unit": imported.units.meters_per_unit, "assumed": imported.units.name,
                  "reason": imported.units.reason},
        "height_m": imported.height_m, "height_method": imported.height_method, "mass_kg": ch.total_mass_kg,
        "preset": imported.preset, "roles": roles,
        "role_sources": dict(zip(ch.link_names, imported.role_sources, strict=True)),
        "unmapped": [n for n, r in roles.items() if not r], "notes": list(imported.notes),
    }
    lines = [f"imported {Path(args.bvh).name}: {len(ch.links)} joints, {len(imported.times)} frames at "
             f"{imported.fps:g} fps -> {written}",
             f"  units: {imported.units.reason}",
             f"  height {imported.height_m:.3f} m (from the {imported.height_method}), mass {ch.total_mass_kg:.1f} kg, "
             f"attributes from the {imported.preset}-DOF preset by role",
             f"  joints without a role: {', '.join(payload['unmapped']) or 'none'}"]
    emit(args, payload, "\n".join(lines))
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Read the stage's motion and write the BVH file."""
    from modan_usd.reuse.bvh import write_bvh
    from modan_usd.reuse.bvh_export import export_bvh
    from modan_usd.usd.bvh_stage import bvh_layout, read_stage_motion
    from modan_usd.usd.stage_io import open_stage

    out = Path(args.output)
    if out.suffix.lower() != ".bvh":
        raise InputError(f"-o '{out}' must end in .bvh")
    if out.exists() and out.resolve() == Path(args.stage).resolve():
        raise InputError(f"-o '{out}' is the input file; choose another output")
    stage = open_stage(args.stage)
    character, _, times, Q, fps = read_stage_motion(stage, args.prim)
    layout = bvh_layout(stage, args.prim)
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    bvh = export_bvh(character, Q, fps / step, layout=layout, meters_per_unit=args.scale, convention=args.names,
                     source=out.name)
    written = write_bvh(out, bvh)
    payload = {"output": str(written), "joints": len(bvh.joints), "frames": bvh.n_frames,
               "fps": fps / step, "meters_per_unit": args.scale or (layout.meters_per_unit if layout else 1.0),
               "from_bvh_layout": layout is not None}
    emit(args, payload, f"wrote {written}: {len(bvh.joints)} joints, {bvh.n_frames} frames at {fps / step:g} fps, "
                        f"{payload['meters_per_unit']:g} m per unit"
                        + (" (the imported file's names, channels and unit)" if layout else ""))
    return 0
