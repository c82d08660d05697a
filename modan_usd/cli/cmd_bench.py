"""``modan bench NAME``: rerun a benchmark and print its table (or ``--json`` rows)."""

from __future__ import annotations

import argparse
import importlib.util
import platform
from pathlib import Path
from types import ModuleType
from typing import Any

from modan_usd.cli.common import add_json, emit
from modan_usd.errors import InputError

# name -> script under tests/benchmarks/ exposing ``run(repeats) -> list[dict]``
BENCHMARKS: dict[str, str] = {
    "ik": "bench_ik.py",
    "motion": "bench_motion.py",
    "collision": "bench_collision.py",
    "render": "bench_render.py",
    "reuse": "bench_reuse.py",
    "viewer": "bench_viewer.py",
}
BENCH_DIR = Path(__file__).resolve().parents[2] / "tests" / "benchmarks"


def _load(script: str) -> ModuleType:
    path = BENCH_DIR / script
    if not path.exists():
        raise InputError(f"benchmark script '{path}' is missing; benchmarks run from a source checkout")
    spec = importlib.util.spec_from_file_location(f"modan_bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def machine() -> dict[str, Any]:
    """The machine and versions a benchmark ran on."""
    import numpy
    import pinocchio
    import scipy

    from modan_usd.usd import usd_version

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"cpu": cpu, "python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__,
            "pinocchio": pinocchio.__version__, "usd": usd_version()}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
    p = sub.add_parser("bench", help="rerun a benchmark (see docs/benchmarks.md)")
    p.add_argument("name", metavar="NAME", help=f"one of: {', '.join(BENCHMARKS)}")
    p.add_argument("--repeats", type=int, default=None, help="repetitions per row (default: the benchmark's own)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark."""
    if args.name not in BENCHMARKS:
        raise InputError(f"benchmark '{args.name}' does not exist; benchmarks are: {', '.join(BENCHMARKS)}")
    if args.repeats is not None and args.repeats < 1:
        raise InputError(f"--repeats {args.repeats} must be >= 1")
    script = _load(BENCHMARKS[args.name])
    rows = script.run() if args.repeats is None else script.run(args.repeats)
    width = max([16] + [len(str(r["name"])) for r in rows])
    header = f"{'name':<{width}} {'median_s':>12} {'min_s':>12} {'max_s':>12} {'n':>5}  notes"
    lines = [header, "-" * len(header)]
    for r in rows:
        notes = ", ".join(f"{k}={v}" for k, v in r.items() if k not in ("name", "median_s", "min_s", "max_s", "n"))
        nan = float("nan")
        lines.append(f"{r['name']:<{width}} {r.get('median_s', nan):>12.3e} {r.get('min_s', nan):>12.3e} "
                     f"{r.get('max_s', nan):>12.3e} {r.get('n', 0):>5}  {notes}")
    info = machine()
    lines.append("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    emit(args, {"benchmark": args.name, "rows": rows, "machine": info}, "\n".join(lines))
    return 0
