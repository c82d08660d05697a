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

STEPS: list[tuple[str, str]] = []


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
        entry = summarize(character) | {"file": path.name}
        entry.update(_check(path))
        failed |= entry.get("check_errors", 0) > 0
        summary["characters"][f"humanoid{dof}"] = entry
        message(f"demo: wrote {path} ({dof} DOF, {entry['total_mass_kg']:.1f} kg, {entry['height_m']:.3f} m, "
                f"check: {entry.get('check_errors', '-')} errors, {entry.get('check_warnings', '-')} warnings)")
    _write_json(out / "summary.json", summary)
    lines = [f"demo output in {out.resolve()}:"]
    lines += [f"  {name}: {e['dof']} DOF, {e['links']} links, {e['total_mass_kg']:.2f} kg, {e['height_m']:.3f} m"
              for name, e in summary["characters"].items()]
    lines.append(f"  summary: {out / 'summary.json'}")
    emit(args, summary, "\n".join(lines))
    return EXIT_FAILED if failed else 0


def _check(path: Path) -> dict[str, Any]:
    """Run the consistency checker when it is available."""
    try:
        from modan_usd.usd.consistency import check_stage_file
    except ImportError:
        return {}
    report = check_stage_file(path)
    return {"check_errors": len(report.errors), "check_warnings": len(report.warnings)}
