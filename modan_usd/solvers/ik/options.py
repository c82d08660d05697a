"""Options of the one-operation posing solver."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TextIO


@dataclass(frozen=True)
class IkOptions:
    """Tolerances, damping and iteration limits of :func:`~modan_usd.solvers.ik.solve_ik`.

    Attributes:
        max_iterations: Most Gauss-Newton iterations (accepted or rejected).
        position_tolerance_m: A pin, drag or balance condition is met when
            its position residual is at most this, m.
        orientation_tolerance_rad: ... and its orientation residual at most this, rad.
        step_tolerance: The solve is stationary when the largest joint step
            is below this, rad (or m for the root translation).
        rotation_length_m: Length that turns orientation rows (rad) into
            position-like rows (m): 1 rad of orientation error costs as much
            as this many metres of position error.
        singular_threshold_m: Smallest singular value (of the weighted,
            projected task Jacobian, m per unit weighted joint step) below
            which damping switches on.
        max_damping_m: Damping factor lambda reached at an exact singularity, m.
        max_step: Largest joint change of one iteration, rad (m for the root
            translation); longer steps are scaled down as a whole.
        enforce_limits: Hold the joint ranges (always on unless switched off).
        joint_weights: Optional per-link stiffness weights overriding the
            character's ``Link.stiffness_weight`` (larger moves less;
            ``float("inf")`` locks the joint).
        record_iterations: Keep one frozen record per iteration in the report.
        log: Optional text stream that receives one line per iteration.
    """

    max_iterations: int = 60
    position_tolerance_m: float = 1e-5
    orientation_tolerance_rad: float = 1e-4
    step_tolerance: float = 1e-6
    rotation_length_m: float = 1.0
    singular_threshold_m: float = 0.05
    max_damping_m: float = 0.05
    max_step: float = 0.6
    enforce_limits: bool = True
    joint_weights: Mapping[str, float] | None = None
    record_iterations: bool = True
    log: TextIO | None = None
