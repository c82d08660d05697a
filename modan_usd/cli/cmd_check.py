"""``modan check``: the structure consistency checker (paper function 7).

Prints one line per issue (``severity  code  path: message``) and a summary;
exits 0 when there are no errors (warnings allowed), 1 otherwise, 2 for bad
input (missing file, not USD, unknown ``--prim``). The codes are in
``docs/checker.md``.
"""

from __future__ import annotations

import argparse
import math

from modan_usd.cli.common import EXIT_FAILED, EXIT_OK, add_json, emit


def non_negative_fraction(text: str) -> float:
    """An argparse type: a finite number >= 0 (a relative tolerance such as 0.05)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite number >= 0, e.g. 0.05 for 5 %")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``check`` subcommand."""
    p = sub.add_parser("check", help="check a character's structure and attributes for consistency")
    p.add_argument("stage", metavar="STAGE", help="USD file with a UsdSkel character")
    p.add_argument("--prim", default=None, help="SkelRoot path to check (default: every prim of the stage)")
    p.add_argument("--asymmetry-tolerance", type=non_negative_fraction, default=None, metavar="F",
                   help="relative left/right difference that raises a symmetry warning (default 0.05 = 5%%)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Check the stage and print the issues."""
    from modan_usd.character.consistency import DEFAULT_ASYMMETRY_TOLERANCE
    from modan_usd.usd.consistency import check_stage_file

    tolerance = DEFAULT_ASYMMETRY_TOLERANCE if args.asymmetry_tolerance is None else args.asymmetry_tolerance
    report = check_stage_file(args.stage, args.prim, asymmetry_tolerance=tolerance)
    lines = [issue.format() for issue in report.errors + report.warnings]
    verdict = "ok" if report.ok else "FAILED"
    lines.append(f"check {verdict}: {report.stage}: {report.summary()}")
    emit(args, report.to_dict(), "\n".join(lines))
    return EXIT_OK if report.ok else EXIT_FAILED
