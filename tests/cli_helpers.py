"""Run the real ``modan`` command in a subprocess."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path


def modan(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m modan_usd.cli.main ARGS`` (the same entry point as the ``modan`` script)."""
    return subprocess.run([sys.executable, "-m", "modan_usd.cli.main", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def modan_json(*args: str, **kw) -> dict:
    """Run with ``--json`` and parse stdout, which must be exactly one JSON object."""
    result = modan(*args, "--json", **kw)
    assert result.returncode in (0, 1), result.stderr
    return json.loads(result.stdout)


def digest(path: Path) -> str:
    """SHA-256 of a file, to prove inputs stay unchanged."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    """Exit 2 with one line on stderr (no traceback) mentioning ``fragments``."""
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
