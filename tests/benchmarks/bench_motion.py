"""Benchmark: the relaxed dynamics optimization against the bare Pinocchio cost of the same frames.

Scenario: the 54-DOF humanoid preset (1.75 m, 70 kg), the test walk of
``tests/motions.py`` (four keys per step, linear interpolation at 30 fps, feet
contacts detected at the keys), cut to 30 frames (the last frame made a key)
and, for the long rows, a walk of 63 steps cut to 1000 frames.

Rows (``name``):

* ``bare-sweep30`` / ``bare-sweep1000``: ``pin.rnea`` + ``pin.aba`` +
  ``pin.crba`` on every frame (the configurations, velocities and
  accelerations of the motion), one reused ``pin.Data``: the Pinocchio calls
  alone, the floor any pass over those frames pays;
* ``modan-pass30`` / ``modan-pass1000``: one optimization pass
  (:meth:`Relaxation.iterate`: finite differences, RNEA, inertia and
  Jacobians per frame, the contact distribution, the root step, the relaxed
  and projected update, and the re-evaluation the line search needs), always
  from the same starting state (the trial slot of the sweep's reuse of unchanged frames, see
  :meth:`DynamicsWorkspace.sweep`, is emptied before each, so that only what a real pass can reuse,
  the frames the step leaves unchanged, is reused; the start's factorization of ``M``, computed on demand,
  is dropped on its free frames, as a pass computes it for the frames the previous step moved); ``ratio`` is its
  median over the bare median;
* ``modan-optimize30``: :func:`optimize_motion` from the interpolated motion
  to convergence (default options), with ``iterations`` and ``status``;
  ``modan-optimize30-plain`` the same without the tail extrapolation
  (``tail_extrapolation=False``, the paper's plain relaxation).

Timed round-robin (one bare sweep, then one pass, repeated) so that load on
a busy machine falls on both alike. Run ``modan bench motion`` or
``python -m tests.benchmarks.bench_motion [--json] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import motions  # noqa: E402  (tests/motions.py, the test-motion factory)

from modan_usd.solvers.motion.blas import single_blas_thread  # noqa: E402
from modan_usd.solvers.motion.contacts import detect_contacts_at_keys  # noqa: E402
from modan_usd.solvers.motion.keyframes import Motion  # noqa: E402
from modan_usd.solvers.motion.optimize import OptimizeOptions, optimize_motion  # noqa: E402
from modan_usd.solvers.motion.relaxation import Relaxation  # noqa: E402

_cut = motions.cut  # the first frames of a motion, its last frame made a key


def _row(name: str, samples: list[float], **extra: object) -> dict:
    return {"name": name, "median_s": statistics.median(samples), "min_s": min(samples), "max_s": max(samples),
            "n": len(samples), **extra}


def _pass_and_bare(kin, motion: Motion, repeats: int) -> tuple[list[float], list[float]]:
    options = OptimizeOptions()
    with single_blas_thread():
        run = Relaxation(kin, motion, detect_contacts_at_keys(kin, motion), options, 0.5)
        start = (run.Q, run.ev, run.phi, run.slot)
        model, data = kin.model, kin.create_data()
        Q, V, A = run.Q, run.ev.V, run.ev.A

        def bare() -> None:
            for i in range(Q.shape[0]):
                pin.rnea(model, data, Q[i], V[i], A[i])
                pin.aba(model, data, Q[i], V[i], A[i])
                pin.crba(model, data, Q[i])

        def one_pass() -> None:
            run.Q, run.ev, run.phi, run.slot = start
            # the trial slot would still hold this very trial's frames from the last repetition, and the
            # start's factors of M (computed on demand by the first pass) are a pass's own work on the frames it moved
            run.evaluator.workspace.forget(1 - run.slot)
            run.evaluator.workspace.forget_inverse(run.slot, run.free)
            run.iterate(1, 0.0)

        bare()
        one_pass()
        bare_s, pass_s = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            bare()
            bare_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            one_pass()
            pass_s.append(time.perf_counter() - t)
    return bare_s, pass_s


def run(repeats: int = 20) -> list[dict]:
    """Time every row.

    Args:
        repeats: Timed repetitions per row.

    Returns:
        One dict per row: ``name``, ``median_s``, ``min_s``, ``max_s``, ``n`` and extras.
    """
    kin = motions.humanoid(54)
    short = _cut(motions.walk(kin, steps=2), 30)
    long = _cut(motions.walk(kin, steps=63), 1000)
    rows = []
    bare_s, pass_s = _pass_and_bare(kin, short, repeats)
    ratio = statistics.median(pass_s) / statistics.median(bare_s)
    rows.append(_row("modan-pass30", pass_s, frames=30, ratio=round(ratio, 2)))
    rows.append(_row("bare-sweep30", bare_s, frames=30))
    contacts = detect_contacts_at_keys(kin, short)
    variants = {"modan-optimize30": OptimizeOptions(),
                "modan-optimize30-plain": OptimizeOptions(tail_extrapolation=False)}
    times: dict[str, list[float]] = {name: [] for name in variants}
    results = {name: optimize_motion(kin, short, contacts, options) for name, options in variants.items()}
    for _ in range(repeats):  # round-robin, so that load falls on both alike
        for name, options in variants.items():
            t = time.perf_counter()
            results[name] = optimize_motion(kin, short, contacts, options)
            times[name].append(time.perf_counter() - t)
    for name in variants:
        rows.append(_row(name, times[name], frames=30, iterations=len(results[name].iterations),
                         status=results[name].status.value))
    long_repeats = max(2, repeats // 5)
    bare_s, pass_s = _pass_and_bare(kin, long, long_repeats)
    ratio = statistics.median(pass_s) / statistics.median(bare_s)
    rows.append(_row("modan-pass1000", pass_s, frames=1000, ratio=round(ratio, 2),
                     per_frame_us=round(1e6 * statistics.median(pass_s) / 1000, 1)))
    rows.append(_row("bare-sweep1000", bare_s, frames=1000))
    return rows


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: print the rows as a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = run(args.repeats)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            extra = ", ".join(f"{k}={v}" for k, v in r.items() if k not in ("name", "median_s", "min_s", "max_s", "n"))
            print(f"{r['name']:18s} median {1e3 * r['median_s']:9.3f} ms  min {1e3 * r['min_s']:9.3f}  "
                  f"max {1e3 * r['max_s']:9.3f}  n {r['n']:3d}  {extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
