"""The posing solver's report at the end of a run: residuals gathered from the solver's buffers.

A drag calls the solver on every mouse move, so the report is assembled
from what the run already holds: each condition's static entry (index,
label, level, importance, hard) made once, the frame tasks' residuals as one
copy of the levels' state rows (in the order the conditions were given), and
only the switched-off conditions (importance 0) evaluated, for their
residuals alone.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modan_usd.solvers.ik.assembly import LevelRows
from modan_usd.solvers.ik.limits import JointLimits
from modan_usd.solvers.ik.problem import Problem
from modan_usd.solvers.ik.report import IkReport, IkStatus, IterationRecord


class ReportAssembly:
    """Builds :class:`~modan_usd.solvers.ik.report.IkReport` for one compiled problem."""

    def __init__(self, problem: Problem, levels: list[LevelRows], limits: JointLimits | None) -> None:
        tasks = problem.tasks
        self.problem = problem
        self.limits = limits
        opts = problem.options
        self.tolerances = (opts.position_tolerance_m, opts.orientation_tolerance_rad)
        self.static = tuple((i, t.label, t.level, t.importance, t.hard) for i, t in enumerate(tasks))
        self.refresh = [t for t in tasks if t.importance == 0.0 or t.max_rows == 0]
        self.scratch_e = np.zeros(max([t.max_rows for t in tasks] + [1]))
        sources = [rows for rows in levels if rows.frames]
        order = [t for rows in sources for t in rows.frames]
        self.sources = [rows.state for rows in sources]
        perm = [order.index(t) for t in tasks] if tasks and len(order) == len(tasks) else None
        # every condition a frame task of a level: the identity as a slice, or an index array; else None
        self.perm = None if perm is None else (slice(None) if perm == sorted(perm) else np.array(perm))

    def build(self, model: pin.Model, data: pin.Data, q: np.ndarray, c: np.ndarray | None, status: IkStatus,
              iterations: int, records: list[IterationRecord], costs: list[float]) -> IkReport:
        """The report of a run that ended at ``q`` (limit coordinates ``c``) after evaluating it."""
        for task in self.refresh:  # switched off: its residual all the same
            task.update(model, data, q, self.scratch_e)
        if self.perm is not None:  # one gather of the frame tasks' residuals
            state = self.sources[0] if len(self.sources) == 1 else np.concatenate(self.sources)
            errors = state[self.perm, :2].copy()
        else:
            errors = np.array([(t.err_pos_m, t.err_rot_rad) for t in self.problem.tasks]).reshape(-1, 2)
        limits = self.limits
        limit_state = None if c is None else (c, limits.low, limits.high, limits.names)
        return IkReport.from_values(status, iterations, tuple(records), self.problem.start_projected, tuple(costs),
                                    self.static, errors, self.tolerances, limit_state)
