"""``modan info``: links, DOF, mass, height, centre of mass, preset and layers of a character."""

from __future__ import annotations

import argparse

from modan_usd.cli.common import add_json, emit


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``info`` subcommand."""
    p = sub.add_parser("info", help="summarize a character on a stage")
    p.add_argument("stage", metavar="STAGE", help="USD file with a UsdSkel character")
    p.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary."""
    from modan_usd.character.summary import summarize
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.stage_io import open_stage
    from modan_usd.usd.stage_summary import stage_facts

    stage = open_stage(args.stage)
    facts = stage_facts(stage, args.prim)
    character = read_character(stage, args.prim, require_links=False)
    info = summarize(character) | facts
    rigged = facts["joints_with_link_prims"] == facts["joints"]
    lines = [
        f"{info['skel_root']}: {info['links']} links, {info['dof']} DOF, preset '{info['preset'] or '-'}'"
        + ("" if rigged else f" (only {facts['joints_with_link_prims']} joints rigged: run 'modan rig')"),
        f"  total mass {info['total_mass_kg']:.3f} kg, height {info['height_m']:.3f} m, "
        f"centre of mass {', '.join(f'{c:.3f}' for c in info['center_of_mass_m'])} m",
        f"  up axis {info['up_axis']}, {info['meters_per_unit']} m/unit, "
        f"{info['time_codes_per_second']:g} time codes/s, range {info['start_time_code']:g}-{info['end_time_code']:g}",
        "  layers: " + ", ".join(info["layers"]),
        "  links: " + ", ".join(info["link_names"]),
    ]
    emit(args, info, "\n".join(lines))
    return 0
