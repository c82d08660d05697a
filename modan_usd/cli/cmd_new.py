"""``modan new``: build a humanoid preset and write it as a USD character."""

from __future__ import annotations

import argparse

from modan_usd.character.humanoid import PRESET_DOFS, build_humanoid
from modan_usd.character.summary import summarize
from modan_usd.cli.common import add_json, emit, finite_float
from modan_usd.usd.stage_io import new_stage, refuse_input_overwrite, save_stage_as


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``new`` subcommand."""
    p = sub.add_parser("new", help="build a 40/48/54-DOF humanoid with standard attributes",
                       description="Build a humanoid preset (T-pose, Y up, metres) scaled to a height and mass.")
    p.add_argument("--dof", type=int, default=54, help=f"degrees of freedom incl. the root: {PRESET_DOFS}")
    p.add_argument("--height", type=finite_float, default=1.75, metavar="M", help="standing height in metres")
    p.add_argument("--mass", type=finite_float, default=70.0, metavar="KG", help="body mass in kilograms")
    p.add_argument("--name", default="Humanoid", help="SkelRoot prim name")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="new .usda/.usdc file")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build and write the character."""
    from modan_usd.usd.character_writer import write_character

    out = refuse_input_overwrite(args.output)
    if not args.name.isidentifier():
        from modan_usd.errors import InputError

        raise InputError(f"--name '{args.name}' is not a valid prim name (letters, digits, underscores)")
    character = build_humanoid(args.dof, args.height, args.mass, name=args.name)
    stage = new_stage()
    write_character(stage, character)
    save_stage_as(stage, out)
    summary = summarize(character) | {"output": str(out)}
    emit(args, summary, f"wrote {out}: {character.preset}, {character.dof} DOF, "
                        f"{summary['height_m']:.3f} m, {summary['total_mass_kg']:.2f} kg")
    return 0
