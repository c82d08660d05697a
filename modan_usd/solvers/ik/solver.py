"""The one-operation posing solver: Gauss-Newton over the SR-inverse, with priorities and exact joint ranges.

One iteration at configuration ``q`` (see ``docs/ik.md`` for the reasoning):

1. Kinematics (``pin.computeJointJacobians`` once) and every task's error.
   Stop if every pin, drag and balance condition is within tolerance (and,
   with a posture, the last step has settled).
2. The Jacobians and the prioritized SR-inverse step with the joint ranges
   held by clamping and re-solving (:mod:`~modan_usd.solvers.ik.prioritized`).
3. The step is scaled down, lowest levels first, if a joint would move more
   than ``max_step``; integrated on the manifold (``pin.integrate``); and the
   second-order remainder of the spherical linearisation is removed by
   projecting the rotation vectors into their box (log, clip, exp).
4. Acceptance, lexicographic over the levels: a met level may drift at second
   order by a 1 cm-equivalent cost, an unmet level may not get worse by more
   than 1e-5 of its cost. A rejected step raises the trust damping ``mu``
   (Levenberg-Marquardt, Nielsen's gain-ratio update), so no step diverges.
5. A poor first-order model of a single-level step gets one chord
   (simplified-Newton) correction from the same factorization.

Levels enter one at a time (a cascade), and higher levels left unmet at the
end are polished with the lower ones off (:meth:`IkSolver.run`). A solve ends
CONVERGED; INFEASIBLE when the step vanishes, no step is acceptable, or the
costs stall while some condition is unmet (the best compromise by level and
importance); or ITERATION_LIMIT.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.ik import kernels
from modan_usd.solvers.ik.assembly import LevelRows
from modan_usd.solvers.ik.conditions import Condition
from modan_usd.solvers.ik.options import IkOptions
from modan_usd.solvers.ik.prioritized import Clamps, PrioritizedStep
from modan_usd.solvers.ik.problem import Problem, return_data
from modan_usd.solvers.ik.report import IkReport, IkStatus, IterationRecord
from modan_usd.solvers.ik.report_assembly import ReportAssembly
from modan_usd.solvers.ik.tasks import ComTask, FrameTask

# Iterations of each final polish of a higher level (see IkSolver.run), as a share of max_iterations.
POLISH_SHARE = 0.5
# Trust damping (m^2): first value after a rejected step, and the value at which the solve gives up.
MU_START = 1e-4
MU_GIVE_UP = 1e2
# Weight of each level relative to the one above it in the merit whose gain ratio steers the trust damping.
PRIORITY_WEIGHT = 0.1
# Second-order drift a nearly met level may take from a step (m), and the relative worsening an unmet one may.
DRIFT_M = 0.01
DRIFT_RELATIVE = 1e-5
# A step whose cost fell by less than this factor (a poor first-order model) gets a chord correction.
CHORD_RATIO = 1e-4
# The solve is stationary (a compromise) when no level's cost improves by more than FTOL (relative) for this many
# iterations in a row: an ill-conditioned valley of an infeasible problem is not worth crawling along.
FTOL = 1e-3
STALLED_ITERATIONS = 3


class IkSolver:
    """Reusable solver over one compiled :class:`Problem` (workspace, buffers and warm starts kept)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        opts = problem.options
        self.model = problem.kin.model
        self.data = problem.data
        self.winv = problem.winv_sqrt
        self.limits = problem.limits
        self.levels = [LevelRows(self.model, level, self.winv) for level in problem.levels]
        self.stepper = PrioritizedStep(self.model, self.winv, self.limits, problem.level_numbers,
                                       opts.singular_threshold_m, opts.max_damping_m)
        # hard (toleranced) tasks and whether a soft one (posture) is present, in the first n levels
        self._hard = [[t for level in problem.levels[:n] for t in level if t.hard]
                      for n in range(len(problem.levels) + 1)]
        # the same test in batches: the levels' frame tasks (their largest residuals), then the other hard tasks
        self._hard_levels = [[rows for rows, level in zip(self.levels[:n], problem.levels, strict=False)
                              if any(isinstance(t, FrameTask) for t in level)] for n in range(len(self.levels) + 1)]
        self._hard_others = [[t for t in hard if not isinstance(t, FrameTask)] for hard in self._hard]
        self._soft_in = [any(not t.hard for level in problem.levels[:n] for t in level)
                         for n in range(len(problem.levels) + 1)]
        tol2 = (0.1 * opts.position_tolerance_m) ** 2
        self._floor = [0.5 * sum(t.importance * tol2 for t in level if t.hard) + 1e-14 for level in problem.levels]
        self._merit_weights = [PRIORITY_WEIGHT ** k for k in range(len(problem.levels))]
        self._reporter = ReportAssembly(problem, self.levels, self.limits)
        self._drift = [0.5 * sum(t.importance for t in level if t.hard) * DRIFT_M ** 2 for level in problem.levels]
        self._tol_p = opts.position_tolerance_m
        self._tol_r = opts.orientation_tolerance_rad
        # clamps of the last step, kept across runs so that a drag's next move starts with them
        self._warm: Clamps = {}
        # the configuration of the last evaluation (data and task rows are valid there), its costs,
        # and the frame tasks whose targets moved since
        self._evaluated: np.ndarray | None = None
        self._costs: list[float] = []
        self._moved: list[object] = []
        # error rows need only the placements (frame tasks, posture): evaluate() runs forward kinematics and the
        # joint Jacobians are added when a step needs them (the CoM task's update uses data beyond the placements)
        self._fk_only = not any(isinstance(t, ComTask) for t in problem.tasks)
        self._jacobians_at: np.ndarray | None = None

    def forget(self) -> None:
        """Drop the warm-start state (clamps of the last step, singular-vector estimates, last evaluation)."""
        self._warm = {}
        self._evaluated = None
        self._jacobians_at = None
        for dls in self.stepper.dls:
            dls.forget()

    def evaluate(self, q: np.ndarray) -> list[float]:
        """Kinematics and every task's error at ``q``; returns half the squared scaled error per level, m^2."""
        if self._fk_only:  # the joint Jacobians follow in jacobians(), only where a step is taken
            pin.forwardKinematics(self.model, self.data, q)
            self._jacobians_at = None
        else:
            pin.computeJointJacobians(self.model, self.data, q)
            self._jacobians_at = q
        self._evaluated = q
        self._costs = [level.update(self.model, self.data, q) for level in self.levels]
        return self._costs

    def target_moved(self, task: object) -> None:
        """A frame task's target changed: the next run from the last pose re-evaluates only that task."""
        self._moved.append(task)

    def _start_costs(self, q: np.ndarray) -> list[float]:
        """Costs at the start of a run: reuse the last evaluation if the run starts where it was made."""
        moved, self._moved = self._moved, []
        if self._evaluated is None or not (q is self._evaluated or np.array_equal(q, self._evaluated)):
            return self.evaluate(q)
        costs = list(self._costs)
        for task in moved:
            for k, level in enumerate(self.levels):
                cost = level.refresh(task, self.model, self.data, q)
                if cost is not None:
                    costs[k] = cost
                    break
            else:
                return self.evaluate(q)
        self._costs = costs
        return costs

    def jacobians(self, q: np.ndarray, n_active: int | None = None) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """Per level ``(A, e)`` with ``A = J W^(-1/2)`` (after :meth:`evaluate` at ``q``), or ``None``.

        Levels from ``n_active`` on are switched off (``None``).
        """
        n = len(self.levels) if n_active is None else n_active
        if self._jacobians_at is not q:
            if self._evaluated is q:  # forward kinematics done by evaluate(q): the same placements, bit for bit
                pin.computeJointJacobians(self.model, self.data)
            else:
                pin.computeJointJacobians(self.model, self.data, q)
            self._jacobians_at = q
        return [level.matrices(self.model, self.data, q) if k < n else None for k, level in enumerate(self.levels)]

    def _hard_met(self, n_active: int) -> bool:
        tp, tr = self._tol_p, self._tol_r
        for level in self._hard_levels[n_active]:
            err_p, err_r = level.max_errors()
            if err_p > tp or err_r > tr:
                return False
        for t in self._hard_others[n_active]:
            if t.err_pos_m > tp or t.err_rot_rad > tr:
                return False
        return True

    def _acceptable(self, new: list[float], old: list[float]) -> bool:
        """Lexicographic test of a step's level costs, with a drift allowance for nearly met levels.

        From the highest level down: a level that got worse by more than its
        allowance rejects the step; one that got clearly better accepts it;
        otherwise the next level decides. A level that is met or nearly met
        (cost below a 1 cm-equivalent) may drift up to that much at second
        order, which its own Gauss-Newton step removes next iteration, so that
        the levels below can progress; an unmet level may not get worse by
        more than 1e-5 of its cost (a lower level never undoes a higher level's
        compromise). NaN rejects.
        """
        for n, o, drift, floor in zip(new, old, self._drift, self._floor, strict=False):
            allowance = drift if o <= drift else DRIFT_RELATIVE * o
            if not n <= o + allowance + floor:
                return False
            if n < o - DRIFT_RELATIVE * o - floor:
                return True
        return True

    def _merit(self, costs: list[float]) -> float:
        """``sum_k w^k F_k``: the costs weighted by priority (``w = PRIORITY_WEIGHT``), m^2."""
        return sum(w * f for w, f in zip(self._merit_weights, costs, strict=False))

    def _stalled(self, new: list[float], old: list[float]) -> bool:
        return all(abs(o - n) <= FTOL * o + f for n, o, f in zip(new, old, self._floor, strict=False))

    def run(self, q0: np.ndarray) -> tuple[np.ndarray, IkReport]:
        """Iterate from ``q0`` (inside the ranges) to a solution or the best compromise.

        Levels are brought in one at a time (a cascade): the first phase solves
        the highest level alone, each next phase adds the next level and solves
        the levels so far together, with strict priorities. A phase therefore
        starts from its higher levels' own solution, exactly what they reach
        alone, and its lower level only moves in their null space. Last, every
        level above the lowest that ends unmet is re-converged with the levels
        below it switched off, lowest first (the final polish), which removes
        the second-order drift the last steps of lower levels may have left.
        """
        opts = self.problem.options
        q = np.array(q0, dtype=float)
        c = self.limits.coordinates(q) if self.limits is not None else None
        records: list[IterationRecord] = []
        n = len(self.levels)
        costs = self._start_costs(q0)
        # the workspace now holds the kinematics at q's values: let the loop's first jacobians(q) reuse it
        if self._jacobians_at is not None and self._jacobians_at is self._evaluated:
            self._jacobians_at = q
        self._evaluated = q
        iterations = 0
        status = IkStatus.CONVERGED
        for n_active in range(1, n + 1):
            q, c, costs, status, more = self._iterate(q, c, n_active, opts.max_iterations, records, costs)
            iterations += more
        for k in range(n - 2, -1, -1):
            if not self._hard_met(k + 1):
                budget = max(4, int(POLISH_SHARE * opts.max_iterations))
                q, c, costs, _, more = self._iterate(q, c, k + 1, budget, records, costs)
                iterations += more
        if status is IkStatus.CONVERGED and not self._hard_met(n):
            status = IkStatus.INFEASIBLE
        return q, self._reporter.build(self.model, self.data, q, c, status, iterations, records, costs)

    def _iterate(self, q: np.ndarray, c: np.ndarray | None, n_active: int, max_iterations: int,
                 records: list[IterationRecord], costs: list[float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray | None, list[float], IkStatus, int]:
        """The Gauss-Newton / Levenberg-Marquardt loop over the first ``n_active`` levels."""
        opts = self.problem.options
        limits = self.limits
        soft = self._soft_in[n_active]
        mu, nu = 0.0, 2.0
        # the last step, to be judged: (q, c, costs, predicted decrease of the merit)
        pending: tuple[np.ndarray, np.ndarray | None, list[float], float] | None = None
        step_size = math.inf
        status = IkStatus.ITERATION_LIMIT
        iterations = stalls = 0
        warm: Clamps = self._warm
        log = opts.record_iterations or opts.log is not None
        drift0, floor0 = self._drift[0], self._floor[0]
        if costs is None:
            costs = self.evaluate(q)
        for it in range(max_iterations + 1):
            accepted = True
            if pending is not None:
                q_old, c_old, costs_old, predicted = pending
                if n_active == 1:  # the scalar forms of _merit, _acceptable and _stalled
                    merit_old, merit = costs_old[0], costs[0]
                    allowance = drift0 if merit_old <= drift0 else DRIFT_RELATIVE * merit_old
                    acceptable = merit <= merit_old + allowance + floor0
                else:
                    merit_old, merit = self._merit(costs_old[:n_active]), self._merit(costs[:n_active])
                    acceptable = self._acceptable(costs[:n_active], costs_old[:n_active])
                if not acceptable:  # reject, raise the trust damping
                    accepted = False
                    q, c = q_old, c_old
                    costs = self.evaluate(q)
                    mu, nu = max(mu * nu, MU_START), 2.0 * nu
                else:
                    if predicted > 0.0:  # gain ratio of the step (Nielsen's update of mu)
                        rho = (merit_old - merit) / predicted
                        if rho > 0.75:
                            mu = mu / 3.0 if mu > 3.0 * MU_START else 0.0
                        elif rho < 0.25:
                            mu = max(2.0 * mu, MU_START)
                    nu = 2.0
                    # a stall only counts while the trust region does not restrict the step
                    if mu > 10.0 * MU_START:
                        stalls = 0
                    elif n_active == 1:
                        stalls = stalls + 1 if abs(merit_old - merit) <= FTOL * merit_old + floor0 else 0
                    else:
                        stalls = stalls + 1 if self._stalled(costs[:n_active], costs_old[:n_active]) else 0
            hard_met = self._hard_met(n_active)
            if hard_met and accepted and (not soft or step_size < opts.step_tolerance):
                status = IkStatus.CONVERGED
                break
            if stalls >= STALLED_ITERATIONS or mu > MU_GIVE_UP:
                status = IkStatus.CONVERGED if hard_met else IkStatus.INFEASIBLE
                break
            if it == max_iterations:
                break
            if warm:
                warm = {i: bl for i, bl in warm.items() if abs(c[i] - bl[0]) <= 1e-9}  # type: ignore[index]
            mats = self.jacobians(q, n_active)
            result = self.stepper.step(q, c, mats, mu, warm)
            iterations += 1
            warm = result.clamps
            y_trial = self.stepper.last_trial[0]
            step_size = self.stepper.last_step if y_trial is result.y else float(np.abs(self.winv * result.y).max())
            if not math.isfinite(step_size):  # cannot happen with the damping; refuse it all the same
                step_size, mu, warm = 0.0, max(10.0 * mu, MU_START), {}
                continue
            if step_size < opts.step_tolerance:
                if log:
                    self._record(records, n_active, accepted, costs, step_size, result.lambda2, len(warm))
                status = IkStatus.CONVERGED if hard_met else IkStatus.INFEASIBLE
                break
            y = result.y
            q_new, c_new = result.q_trial, result.c_trial
            capped = step_size > opts.max_step
            if capped:
                y = self.stepper.capped(result.parts, opts.max_step)[0]
                q_new, c_new = self.stepper._trial(q, y)
                step_size = float(np.abs(self.winv * y).max())
            if log:
                self._record(records, n_active, accepted, costs, step_size, result.lambda2, len(warm))
            pending = (q, c, costs, self._predicted(mats, y))
            if limits is not None:
                q_new, c_new, _ = limits.project(q_new, c_new)
            q, c = q_new, c_new
            costs = self.evaluate(q)
            k = self.stepper.chord_level
            if (k is not None and not capped and costs[k] > CHORD_RATIO * pending[2][k]
                    and not self._hard_met(n_active)):
                q, c, costs = self._chord(pending[0], result.y, q, c, costs)
        self._warm = warm
        return q, c, costs, status, iterations

    @staticmethod
    def _predicted(mats: list[tuple[np.ndarray, np.ndarray] | None], y: np.ndarray) -> float:
        """Decrease of the merit predicted by the levels' linear models for the step ``y``."""
        if len(mats) == 1:  # one level: its own decrease
            return kernels.predicted_decrease(mats[0][0], mats[0][1], y) if mats[0] is not None else 0.0
        out = 0.0
        weight = 1.0
        for m in mats:
            if m is not None:
                out += weight * kernels.predicted_decrease(m[0], m[1], y)
            weight *= PRIORITY_WEIGHT
        return out

    def _chord(self, q_prev: np.ndarray, y: np.ndarray, q: np.ndarray, c: np.ndarray | None,
               costs: list[float]) -> tuple[np.ndarray, np.ndarray | None, list[float]]:
        """Try the simplified-Newton correction of the last step; keep it only if it lowers the cost."""
        k = self.stepper.chord_level
        delta = None if k is None else self.stepper.chord(self.levels[k].error())
        if delta is None:
            return q, c, costs
        q2, c2 = self.stepper._trial(q_prev, y + delta)
        if self.limits is not None:
            q2, c2, _ = self.limits.project(q2, c2)
        costs2 = self.evaluate(q2)
        if costs2[k] < costs[k]:  # type: ignore[index]
            return q2, c2, costs2
        return q, c, self.evaluate(q)

    def _record(self, records: list[IterationRecord], n_active: int, accepted: bool, costs: list[float],
                step_size: float, lam2: float, n_clamped: int) -> None:
        hard = self._hard[-1]
        max_p = max((t.err_pos_m for t in hard), default=0.0)
        max_r = max((t.err_rot_rad for t in hard), default=0.0)
        it = len(records)
        record = IterationRecord(it, accepted, tuple(costs), max_p, max_r, step_size, lam2, n_clamped, n_active)
        if self.problem.options.record_iterations:
            records.append(record)
        log = self.problem.options.log
        if log is not None:
            log.write(f"ik {it:3d} {'ok ' if accepted else 'rej'} pos {max_p:.3e} m rot {max_r:.3e} rad "
                      f"step {step_size:.3e} lambda2 {lam2:.1e} clamped {n_clamped}\n")


def solve_ik(kin: KinematicModel, q0: np.ndarray, conditions: Sequence[Condition],
             options: IkOptions | None = None) -> tuple[np.ndarray, IkReport]:
    """Pose the whole body with one operation (paper 3.3).

    Args:
        kin: The character's kinematic model (:func:`~modan_usd.character.pinocchio_model.build_model`).
        q0: (nq,) start configuration (moved into the joint ranges first if needed).
        conditions: Pins, drags, a posture and a centre-of-mass condition, in any number.
        options: Tolerances and numerics; defaults when ``None``.

    Returns:
        ``(q, report)``: the new (nq,) configuration, inside the joint ranges,
        and the :class:`~modan_usd.solvers.ik.report.IkReport`.

    Raises:
        InputError: Unknown link names, a drag and a pin on one link with
            different targets, NaN or inf in targets, negative importance, bad
            shapes or options.
    """
    problem = Problem(kin, q0, conditions, options)
    try:
        return IkSolver(problem).run(problem.q_start)
    finally:
        return_data(kin, problem.data)
