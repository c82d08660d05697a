"""What a solve returns besides the configuration: status, residuals, per-iteration records."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import Enum
from functools import cached_property

import numpy as np


class IkStatus(Enum):
    """How a solve ended."""

    CONVERGED = "converged"
    """Every pin, drag and balance condition is met within tolerance and the steps have settled."""
    ITERATION_LIMIT = "iteration_limit"
    """``max_iterations`` ran out first."""
    INFEASIBLE = "infeasible_compromise"
    """The conditions cannot all be met: the pose is the best compromise by level and importance."""


@dataclass(frozen=True)
class ConditionResidual:
    """How well one condition is met at the returned configuration.

    Attributes:
        index: Position of the condition in the list given to the solver.
        label: e.g. ``"pin LeftFoot"``.
        level: Priority level.
        importance: Effective importance (condition x link attribute).
        position_error_m: Distance from the target, m (posture: 0).
        orientation_error_rad: Angle from the target orientation, rad
            (posture: RMS weighted joint deviation, rad).
        met: Whether the condition is within tolerance (posture: always true,
            it is a preference, not a requirement).
        excess_m: How far the position residual exceeds its tolerance, m (>= 0).
        excess_rad: How far the orientation residual exceeds its tolerance, rad (>= 0).
    """

    index: int
    label: str
    level: int
    importance: float
    position_error_m: float
    orientation_error_rad: float
    met: bool
    excess_m: float = 0.0
    excess_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class IterationRecord:
    """One iteration of the solve (frozen).

    Attributes:
        iteration: 0-based iteration number.
        accepted: Whether the step from the previous iterate was kept.
        cost_per_level: Weighted squared error of each level, m^2, before the step.
        max_position_error_m: Largest pin/drag/balance position residual, m.
        max_orientation_error_rad: Largest orientation residual, rad.
        step: Largest joint change of the step taken, rad (m for the root).
        damping_m2: Largest lambda^2 used by any level, m^2 (singularity plus trust).
        n_clamped: Limit coordinates clamped at their bounds for this step.
        levels: How many levels took part (fewer in the final polish of higher levels).
    """

    iteration: int
    accepted: bool
    cost_per_level: tuple[float, ...]
    max_position_error_m: float
    max_orientation_error_rad: float
    step: float
    damping_m2: float
    n_clamped: int
    levels: int = 1


@dataclass(frozen=True)
class IkReport:
    """Report of one solve.

    Attributes:
        status: How the solve ended.
        iterations: Iterations run (each one Jacobian and one step).
        records: Per-iteration records (empty unless ``record_iterations``).
        start_projected: Whether the start configuration was outside the
            joint ranges and had to be moved inside first.
        cost_per_level: Final weighted cost ``0.5 |e_k|^2`` of each level, highest
            first, m^2 (what each level minimises: for an infeasible level, the
            value of its best compromise).
        residuals: One :class:`ConditionResidual` per condition, in the order given.
        unmet: The entries of ``residuals`` that are not met.
        active_limits: Names ``"Link.rotX"`` / ``"Link.angle"`` of the limit
            coordinates at a bound in the returned configuration.

    ``residuals``, ``unmet`` and ``active_limits`` are built on first access
    (the solver stores plain numbers, so a solve pays nothing for them).
    """

    status: IkStatus
    iterations: int
    records: tuple[IterationRecord, ...] = ()
    start_projected: bool = False
    cost_per_level: tuple[float, ...] = ()
    # per condition (index, label, level, importance, hard), and its (position m, orientation rad) residuals
    raw_residuals: tuple[tuple, ...] = field(default=(), repr=False)
    raw_errors: np.ndarray | None = field(default=None, repr=False)
    tolerances: tuple[float, float] = field(default=(0.0, 0.0), repr=False)
    limit_state: tuple | None = field(default=None, repr=False)

    @classmethod
    def from_values(cls, *values: object) -> IkReport:
        """A report from its field values in order, without the frozen dataclass's per-field ``__setattr__``.

        The solver makes one report per call (per mouse move in a drag); this costs a fifth of ``IkReport(...)``.
        """
        report = object.__new__(cls)
        report.__dict__.update(zip(_FIELD_NAMES, values, strict=True))
        return report

    @cached_property
    def residuals(self) -> tuple[ConditionResidual, ...]:
        """One entry per condition, in the order given."""
        tp, tr = self.tolerances
        out = []
        errors = [] if self.raw_errors is None else self.raw_errors.tolist()
        for (index, label, level, importance, hard), (pos, rot) in zip(self.raw_residuals, errors, strict=True):
            if not hard:
                out.append(ConditionResidual(index, label, level, importance, pos, rot, True))
                continue
            excess_p, excess_r = max(0.0, pos - tp), max(0.0, rot - tr)
            out.append(ConditionResidual(index, label, level, importance, pos, rot,
                                         excess_p == 0.0 and excess_r == 0.0, excess_p, excess_r))
        return tuple(out)

    @cached_property
    def unmet(self) -> tuple[ConditionResidual, ...]:
        """The residuals that are not met (with by how much: ``excess_m``, ``excess_rad``)."""
        return tuple(r for r in self.residuals if not r.met)

    @cached_property
    def active_limits(self) -> tuple[str, ...]:
        """Limit coordinates at a bound (within 1e-9 rad) in the returned configuration."""
        if self.limit_state is None:
            return ()
        c, low, high, names = self.limit_state
        return tuple(names[i] for i in np.flatnonzero((c <= low + 1e-9) | (c >= high - 1e-9)))

    @property
    def converged(self) -> bool:
        """``status is IkStatus.CONVERGED``."""
        return self.status is IkStatus.CONVERGED

    def summary(self) -> str:
        """One line: status, iterations and the worst residuals."""
        pos = max((r.position_error_m for r in self.residuals if r.label != "posture"), default=0.0)
        rot = max((r.orientation_error_rad for r in self.residuals if r.label != "posture"), default=0.0)
        unmet = ", ".join(f"{r.label} (+{r.excess_m:.1e} m, +{r.excess_rad:.1e} rad)" for r in self.unmet) or "none"
        return (f"{self.status.value} after {self.iterations} iterations; worst residual {pos:.2e} m, "
                f"{rot:.2e} rad; unmet: {unmet}")


_FIELD_NAMES = tuple(f.name for f in fields(IkReport))
