"""Entry point of the ``modan`` command.

Each subcommand module exposes ``register(subparsers)``, which adds its
parser and sets ``func`` (returning an exit code). A :class:`ModanError`
becomes one line on stderr and exit code 2; no traceback for user mistakes.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from modan_usd.cli.common import EXIT_BAD_INPUT

COMMAND_MODULES: tuple[str, ...] = (
    "modan_usd.cli.cmd_new",
    "modan_usd.cli.cmd_info",
    "modan_usd.cli.cmd_demo",
    "modan_usd.cli.cmd_bench",
    "modan_usd.cli.cmd_render",
    "modan_usd.cli.cmd_check",
    "modan_usd.cli.cmd_pose",
    "modan_usd.cli.cmd_motion",
    "modan_usd.cli.cmd_rig",
    "modan_usd.cli.cmd_preset",
    "modan_usd.cli.cmd_collide",
    "modan_usd.cli.cmd_bvh",
    "modan_usd.cli.cmd_retarget",
    "modan_usd.cli.cmd_impulse",
    "modan_usd.cli.cmd_view",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(EXIT_BAD_INPUT, f"modan: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The full ``modan`` parser with every subcommand."""
    parser = _Parser(prog="modan", description="MODAN for USD: character posing and motion on OpenUSD stages")
    parser.add_argument("--version", action="version", version="modan 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``modan`` with ``argv`` and return the exit code."""
    from modan_usd.errors import ModanError  # importing modan_usd registers the schemas

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ModanError as exc:
        sys.stderr.write(f"modan {args.command}: error: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("modan: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
