"""Conventions every subcommand shares: output, JSON mode, errors and exit codes.

Exit codes: 0 success; 1 the work ran but its check failed or did not
converge; 2 bad usage or bad input. With ``--json`` stdout carries exactly
one JSON object and every message goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from modan_usd.errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def emit(args: argparse.Namespace, payload: dict[str, Any], text: str) -> None:
    """Print ``payload`` as JSON with ``--json``, else ``text``."""
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(_plain(payload), indent=2, sort_keys=False) + "\n")
    else:
        sys.stdout.write(text.rstrip("\n") + "\n")


def message(text: str) -> None:
    """A progress or status message: always stderr, so ``--json`` stdout stays clean."""
    sys.stderr.write(text.rstrip("\n") + "\n")


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite number > 0")
    return value


def finite_float(text: str) -> float:
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite number")
    return value


def parse_vector(text: str, n: int, what: str) -> np.ndarray:
    """Parse ``"x,y,z"`` into a finite vector of length ``n``."""
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError(f"{what} '{text}' must be {n} comma-separated numbers") from None
    if values.shape != (n,) or not np.isfinite(values).all():
        raise InputError(f"{what} '{text}' must be {n} finite comma-separated numbers")
    return values


def add_json(parser: argparse.ArgumentParser) -> None:
    """Add the shared ``--json`` flag."""
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
