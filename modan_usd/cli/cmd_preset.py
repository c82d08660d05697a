"""``modan preset export|apply``: studio presets shared across characters through USD composition."""

from __future__ import annotations

import argparse
from pathlib import Path

from modan_usd.cli.common import add_json, emit


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``preset`` subcommand and its ``export`` and ``apply`` actions."""
    p = sub.add_parser("preset", help="export a studio preset from a character, or apply one to a character",
                       description="Studio presets: per-role link attributes as USD class prims that characters "
                                   "inherit (see docs/presets.md).")
    actions = p.add_subparsers(dest="preset_command", metavar="ACTION", parser_class=type(p))
    actions.required = True

    e = actions.add_parser("export", help="write a character's per-role attributes as a preset layer",
                           description="Write a preset layer: one class prim per role with the character's limits, "
                                       "stiffness and importance, and its mass properties and torques normalized "
                                       "by its size.")
    e.add_argument("character", metavar="CHARACTER", help="stage with a rigged character")
    e.add_argument("-o", "--output", required=True, metavar="PRESET", help="new .usda/.usdc preset layer")
    e.add_argument("--name", help="preset name (default: the output file's stem)")
    e.add_argument("--prim", metavar="SKELROOT", help="the SkelRoot (default: the first one)")
    add_json(e)
    e.set_defaults(func=run_export)

    a = actions.add_parser(
        "apply", help="make a character take a preset through composition",
        description="Write a layer that references CHARACTER and makes its links inherit the preset's role "
                    "classes: limits, stiffness, importance and environment follow the preset file live; "
                    "mass, centre of mass, inertia and torque are scaled to the character now (re-run to "
                    "refresh). Overrides in the layer or a stronger one still win. CHARACTER is never written.")
    a.add_argument("preset", metavar="PRESET", help="preset layer from 'modan preset export'")
    a.add_argument("character", metavar="CHARACTER", help="the base character stage")
    where = a.add_mutually_exclusive_group()
    where.add_argument("--layer", metavar="L", help="layer to write or update (default: "
                       "CHARACTER's folder, <character>_<preset>.usda)")
    where.add_argument("-o", "--output", metavar="PATH", help="new layer to write from scratch")
    a.add_argument("--prim", metavar="SKELROOT", help="the SkelRoot (default: the first one)")
    add_json(a)
    a.set_defaults(func=run_apply)


def run_export(args: argparse.Namespace) -> int:
    """Export the preset."""
    from modan_usd.usd.presets import export_preset
    from modan_usd.usd.stage_io import refuse_input_overwrite

    out = refuse_input_overwrite(args.output, args.character)
    if out.suffix.lower() == ".usdz":
        from modan_usd.errors import InputError

        raise InputError(f"-o '{out}' cannot be a .usdz package; use .usda or .usdc")
    preset, skipped = export_preset(args.character, out, prim_path=args.prim, name=args.name)
    payload = {"output": str(out), "name": preset.name, "class": str(preset.class_path),
               "roles": sorted(preset.roles), "skipped_links": skipped}
    emit(args, payload, f"wrote {out}: preset '{preset.name}' ({preset.class_path}) with {len(preset.roles)} roles"
                        + (f"; links without a (new) role left out: {', '.join(skipped)}" if skipped else ""))
    return 0


def run_apply(args: argparse.Namespace) -> int:
    """Apply the preset."""
    from modan_usd.usd.preset_apply import apply_preset
    from modan_usd.usd.presets import load_preset
    from modan_usd.usd.stage_io import refuse_input_overwrite

    if args.output:
        layer, fresh = refuse_input_overwrite(args.output, args.character, args.preset), True
    elif args.layer:
        layer, fresh = Path(args.layer), False
    else:
        character = Path(args.character)
        layer, fresh = character.with_name(f"{character.stem}_{load_preset(args.preset).name}.usda"), False
    report = apply_preset(args.preset, args.character, layer, fresh=fresh, prim_path=args.prim)
    character = report.character
    payload = {
        "layer": str(report.layer), "preset": report.preset.name, "character": character.name,
        "matched_links": list(report.matched), "links_without_preset_role": list(report.no_role),
        "links_with_other_joint_type": list(report.joint_type_differs),
        "total_mass_kg": round(character.total_mass_kg, 6), "skeleton_height_m": round(report.skeleton_height_m, 6),
    }
    kept = len(report.no_role) + len(report.joint_type_differs)
    emit(args, payload, f"wrote {report.layer}: {character.name} takes preset '{report.preset.name}' on "
                        f"{len(report.matched)} links ({kept} keep their own values); masses scaled to "
                        f"{character.total_mass_kg:.2f} kg, skeleton height {report.skeleton_height_m:.3f} m")
    return 0
