"""Benchmark: motion reuse (BVH import, retargeting, exaggeration), each at several lengths to show linear time.

Rows (``name``):

* ``import-cmu-F``: ``cmu_01_01.bvh`` (``../shared/data``) cut to its first F frames
  (688, 1376 and all 2752): parse, convert to a character and motion (units,
  roles, attributes), and build the full USD stage in memory (skeleton,
  links, meshes, SkelAnimation), as ``modan import-bvh`` does before saving.
  Skipped rows when the file is absent.
* ``export-bvh-2752``: the imported motion back to BVH text.
* ``retarget-F``: a procedural walk of the 54-DOF preset (1.75 m, 30 fps,
  :func:`~modan_usd.reuse.walk.synthetic_walk`) of F frames (250, 500, 1000)
  onto the 54-DOF preset at 5.25 m: mapping, alignment, plant detection and
  every frame's plant solve.
* ``exaggerate-1000``: the same 1000-frame walk, proud style, amount 1.

Each row has ``median_s``, ``min_s``, ``max_s``, ``n`` (timed repetitions,
after one untimed run), ``frames`` and ``per_frame_ms`` (median over frames):
time linear in frames shows as a constant ``per_frame_ms`` down a family.

Run: ``python -m tests.benchmarks.bench_reuse [--json] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.reuse.bvh import format_bvh, read_bvh
from modan_usd.reuse.bvh_export import BvhLayout, export_bvh
from modan_usd.reuse.bvh_import import import_bvh
from modan_usd.reuse.exaggerate import exaggerate
from modan_usd.reuse.retarget import retarget
from modan_usd.reuse.walk import synthetic_walk

CMU = Path(__file__).resolve().parents[3] / "shared" / "data" / "bvh" / "cmu_01_01.bvh"
FPS = 30.0


def _time(name: str, fn: Callable[[], object], repeats: int, frames: int) -> dict:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    median = statistics.median(times)
    return {"name": name, "median_s": median, "min_s": min(times), "max_s": max(times), "n": repeats,
            "frames": frames, "per_frame_ms": 1000.0 * median / frames}


def _import_rows(repeats: int) -> list[dict]:
    from modan_usd.usd.bvh_stage import bvh_stage

    if not CMU.exists():
        return [{"name": f"import-cmu-{f}", "skipped": f"{CMU} not found"} for f in (688, 1376, 2752)]
    full = read_bvh(CMU)
    text = {f: format_bvh(full.with_frames(slice(0, f))) for f in (688, 1376, 2752)}
    rows = []
    for frames, body in text.items():
        def job(body: str = body) -> None:
            from modan_usd.reuse.bvh import parse_bvh

            bvh_stage(import_bvh(parse_bvh(body, "cmu_01_01.bvh"), name="cmu"), source="cmu_01_01.bvh")
        rows.append(_time(f"import-cmu-{frames}", job, repeats, frames))
    imported = import_bvh(full, name="cmu")
    layout = BvhLayout(imported.bvh_names, imported.channels, imported.end_sites, imported.units.meters_per_unit)
    rows.append(_time("export-bvh-2752", lambda: format_bvh(export_bvh(imported.character, imported.Q, imported.fps,
                                                                       layout=layout)), repeats, full.n_frames))
    return rows


def _reuse_rows(repeats: int) -> list[dict]:
    source = build_model(build_humanoid(54, 1.75, 70.0))
    target = build_model(build_humanoid(54, 5.25, 1890.0))
    walk = synthetic_walk(source, 1000, FPS)
    rows = []
    for frames in (250, 500, 1000):
        rows.append(_time(f"retarget-{frames}", lambda f=frames: retarget(source, walk[:f], FPS, target),
                          max(1, repeats // (frames // 250)), frames))
    rows.append(_time("exaggerate-1000", lambda: exaggerate(source, walk, FPS, style="proud", amount=1.0),
                      max(1, repeats // 4), 1000))
    return rows


def run(repeats: int = 5) -> list[dict]:
    """Run every row (module doc).

    Args:
        repeats: Timed repetitions of the shortest rows (longer retarget rows use proportionally fewer).

    Returns:
        One dict per row.
    """
    return _import_rows(repeats) + _reuse_rows(repeats)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: print the rows as a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = run(args.repeats)
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for row in rows:
            if "skipped" in row:
                print(f"{row['name']:<18} skipped: {row['skipped']}")
            else:
                print(f"{row['name']:<18} {row['median_s']:9.4f} s  ({row['min_s']:.4f}-{row['max_s']:.4f}, "
                      f"n={row['n']})  {row['per_frame_ms']:.3f} ms/frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
