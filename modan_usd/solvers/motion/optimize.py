"""The relaxed alternating inverse/forward dynamics optimization (paper 3.4.3), made precise.

State: configurations ``Q`` on F frames (step ``h = 1 / fps``), a contact
schedule, planted targets and held frames (every key with ``keys="keep"``,
none with ``keys="replace"``). One pass, relaxation ``k`` (0 < k < 1):

1. **Inverse dynamics** (:mod:`.evaluation`): ``v, a`` by manifold finite
   differences, ``g = M a + b`` by RNEA, contact forces ``f`` inside the
   friction pyramids that best explain the six root rows (:mod:`.friction`),
   joint torques ``tau*`` from the other rows, ``tau = clip(tau*)`` and the
   unexplained force ``Delta = g - S^T tau - J_c^T f`` = [root residual ;
   torque above the limits].
2. **Forward dynamics** where forces are given (:mod:`.correction`,
   :mod:`.root_step`): the root's corrected accelerations are those the
   contact forces produce - one Gauss-Newton step on the root residual over
   all frames, held ones included, through the second difference; joints at
   their torque limit get the accelerations their clipped torque produces
   (hybrid dynamics, planted points held still); other joints keep theirs.
3. **Integration** (:mod:`.integration`, :mod:`.root_step`): the corrected
   accelerations become the unrelaxed position correction ``dx*`` (root rows
   in world axes), zero on held frames. ``C = sum_i ||dx*_i||^2`` (m^2 +
   rad^2) is "the sum of squares of the corrections before relaxation"
   (without the segments the previous pass's line search dropped or moved by
   at most 1/16 of their step: what they ask for cannot be taken).
4. **Relaxation and constraints**: ``dx = k dx*`` (at most ``max_step`` per
   coordinate), plus the inertia-weighted projection that keeps planted
   points on their targets and ground points above the ground
   (:mod:`.projection`); ``q_i <- integrate(q_i, dx_i)``, then the joint-range
   clamp. Each segment of free frames (:mod:`.line_search`) halves its step
   until the merit (squared root residual plus squared torque excess) of its
   window of frames decreases; near convergence its first try is stretched
   to where its shrinking corrections head (:mod:`.tail`).

Velocities and accelerations are the finite differences of the positions, so
relaxing the positions relaxes them too. Stop when ``C < epsilon``
(*converged*, or *infeasible* if a frame still needs a root residual above the
tolerance: the report names the frames and the worst force), when no step
lowers the merit (the same two outcomes), after ``max_iter`` passes
(*iteration_limit*) or when ``C`` stops being finite (*diverged*, the last
good motion returned). A final polish repeats projection and clamp until the
contacts hold to ``contact_tolerance_m`` (:mod:`.polish`), and the torque-limit
repair (:mod:`.limit_repair`) runs when a joint no contact acts on is still
over its limit (:func:`finish`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.blas import single_blas_thread
from modan_usd.solvers.motion.contacts import ContactSchedule
from modan_usd.solvers.motion.evaluation import Evaluation
from modan_usd.solvers.motion.keyframes import Motion
from modan_usd.solvers.motion.limit_repair import RepairRecord, free_joint_excess, repair_torque_limits
from modan_usd.solvers.motion.options import KEY_MODES, OptimizeOptions, check_options
from modan_usd.solvers.motion.polish import polish
from modan_usd.solvers.motion.relaxation import Relaxation, merit
from modan_usd.solvers.motion.report import IterationRecord, OptimizeResult, OptimizeStatus

__all__ = ["KEY_MODES", "OptimizeOptions", "merit", "optimize_motion"]


def optimize_motion(kin: KinematicModel, motion: Motion, contacts: ContactSchedule | None = None,
                    options: OptimizeOptions | None = None,
                    progress: Callable[[IterationRecord | RepairRecord], None] | None = None) -> OptimizeResult:
    """Make a motion dynamically consistent by the relaxed ID/FD iteration (see the module docstring).

    Args:
        kin: The kinematic model (its environment gives gravity, friction, k and epsilon).
        motion: The motion to optimize (e.g. an interpolation of keys).
        contacts: The contact schedule; default: detected on ``motion`` (at its keys when it has two or more).
        options: Settings.
        progress: Called with every iteration record as it is made, then with every round record of the
            torque-limit repair (:class:`.limit_repair.RepairRecord`) if it runs.

    Returns:
        The result: motion, status, iteration log, torques, contact forces, root residual.

    Raises:
        InputError: For k outside (0, 1), a negative epsilon, an unknown key mode, too few frames,
            bad configurations or a schedule of another length.
    """
    options = options or OptimizeOptions()
    k, eps = check_options(kin, motion, options)
    with single_blas_thread():
        return _optimize(kin, motion, contacts, options, progress, k, eps)


def _optimize(kin: KinematicModel, motion: Motion, contacts: ContactSchedule | None, options: OptimizeOptions,
              progress: Callable[[IterationRecord | RepairRecord], None] | None, k: float,
              eps: float) -> OptimizeResult:
    run = Relaxation(kin, motion, contacts, options, k)
    log: list[IterationRecord] = []
    status, settled = OptimizeStatus.ITERATION_LIMIT, False
    for it in range(1, options.max_iter + 1):
        outcome = run.iterate(it, eps)
        if outcome.record is not None:
            log.append(outcome.record)
            if progress is not None:
                progress(outcome.record)
        if outcome.diverged:
            status = OptimizeStatus.DIVERGED
            break
        if outcome.settled:
            settled = True
            break
    ev = finish(run, progress)
    res = ev.root_residual
    bad = (np.linalg.norm(res[:, :3], axis=1) > run.tol_f) | (np.linalg.norm(res[:, 3:], axis=1) > run.tol_t)
    infeasible = tuple(int(i) for i in np.flatnonzero(bad))
    if settled:
        status = OptimizeStatus.INFEASIBLE if infeasible else OptimizeStatus.CONVERGED
    message = _message(status, len(log), res, infeasible)
    if run.repairs:
        first, last = run.repairs[0], run.repairs[-1]
        left = int(np.count_nonzero(free_joint_excess(run, ev)))
        message += (f"; torque-limit repair: {first.violations} -> {left} (frame, joint) pairs over the limit "
                    f"in {len(run.repairs)} rounds" + ("" if last.damping > 0.0 or left == 0 else ", then stuck"))
    return OptimizeResult(motion.with_Q(run.Q), status, message, tuple(log), run.schedule, ev.tau,
                          ev.distribution.forces_N, res, infeasible, run.repairs)


def finish(run: Relaxation, progress: Callable[[RepairRecord], None] | None = None) -> Evaluation:
    """Polish the current motion, repair the torque limits no contact can relieve, and evaluate it.

    Args:
        run: The optimization after its passes (its motion, evaluation and repair rounds are set).
        progress: Called with every round record of the repair as it is made.
    """
    run.Q = polish(run, run.Q, lock=True)
    run.final_evaluator._free = run.evaluator._free
    run.ev = run.final_evaluator.evaluate(run.Q, run.fps)
    if run.options.limit_repair.enabled and free_joint_excess(run, run.ev).any():
        run.Q, run.repairs = repair_torque_limits(run, run.Q, run.options.limit_repair, progress)
        run.ev = run.final_evaluator.evaluate(run.Q, run.fps)
    return run.ev


def frame_ranges(frames: tuple[int, ...] | list[int]) -> str:
    """Frame indices as compact ranges: ``(0, 1, 2, 5, 7, 8)`` -> ``"0-2, 5, 7-8"``."""
    out: list[str] = []
    frames = sorted(frames)
    start = prev = None
    for f in [*frames, None]:
        if f is not None and prev is not None and f == prev + 1:
            prev = f
            continue
        if start is not None:
            out.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = f
    return ", ".join(out)


def _message(status: OptimizeStatus, iterations: int, residual: np.ndarray, infeasible: tuple[int, ...]) -> str:
    force = np.linalg.norm(residual[:, :3], axis=1)
    torque = np.linalg.norm(residual[:, 3:], axis=1)
    summary = (f"root residual RMS {np.sqrt(np.mean(force ** 2)):.3g} N / {np.sqrt(np.mean(torque ** 2)):.3g} N m, "
               f"max {force.max():.3g} N / {torque.max():.3g} N m")
    if infeasible and status is not OptimizeStatus.CONVERGED:
        worst = max(infeasible, key=lambda i: force[i])
        return (f"{status.value} after {iterations} iterations: the contacts cannot hold frames "
                f"{frame_ranges(infeasible)} (worst frame {worst}: {force[worst]:.3g} N, {torque[worst]:.3g} N m; "
                f"{summary})")
    return f"{status.value} after {iterations} iterations ({summary})"
