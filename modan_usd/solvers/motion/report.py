"""What the dynamics optimization returns: status, per-iteration log and per-frame outputs."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from modan_usd.solvers.motion.contacts import ContactSchedule
from modan_usd.solvers.motion.keyframes import Motion


class OptimizeStatus(Enum):
    """How an optimization ended."""

    CONVERGED = "converged"
    """The unrelaxed correction fell below epsilon and the contacts hold the motion."""
    ITERATION_LIMIT = "iteration_limit"
    """``max_iter`` passes ran without reaching epsilon."""
    DIVERGED = "diverged"
    """The correction grew without bound or stopped being finite; the best iterate is returned."""
    INFEASIBLE = "infeasible"
    """The correction settled but some frames still need a root residual wrench above the tolerance."""


@dataclass(frozen=True)
class RepairRecord:
    """One round of the torque-limit repair (:mod:`.limit_repair`) (measured on the motion the round started from).

    Attributes:
        round: 1-based round number.
        violations: (frame, joint) pairs over their limit on joints no contact acts on.
        excess_max_Nm: Largest torque above a limit among them, N m.
        frames: Free frames the round may move.
        merit: The repair's merit before the round, N^2.
        damping: ``mu`` of the kept step (0: no step kept, the repair ended).
        residual_rms_force_N: RMS over frames of the final distribution's root residual force, N.
        residual_rms_torque_Nm: The same for its torque about the CoM, N m.
    """

    round: int
    violations: int
    excess_max_Nm: float
    frames: int
    merit: float
    damping: float
    residual_rms_force_N: float
    residual_rms_torque_Nm: float


@dataclass(frozen=True)
class IterationRecord:
    """One pass of the optimization (measured on the motion the pass started from).

    Attributes:
        iteration: 1-based pass number.
        correction_sq: Sum of squares of the unrelaxed position correction (m^2 and rad^2) over the frames the
            pass may move: without the segments the previous pass dropped or moved by at most 1/16 of their
            relaxed step (``stuck_correction_sq``).
        step: Fraction of the unrelaxed correction applied (``k`` times the largest line-search factor, which the
            tail extrapolation of :mod:`.tail` can make above 1; 0: rejected).
        merit: Merit before the pass (see :func:`modan_usd.solvers.motion.optimize.merit`), N^2.
        residual_rms_force_N: RMS over frames of the root residual force norm, N.
        residual_rms_torque_Nm: RMS over frames of the root residual torque norm (about the CoM), N m.
        torque_excess_rms_Nm: RMS over frames of the norm of the torque above the limits, N m.
        contact_error_m: Largest planted-contact or ground error before the pass's projection, m.
        stuck_correction_sq: The same sum over those segments (no factor of their step lowered their
            window's merit, or only a factor of at most 1/16), which does not count towards epsilon.
    """

    iteration: int
    correction_sq: float
    step: float
    merit: float
    residual_rms_force_N: float
    residual_rms_torque_Nm: float
    torque_excess_rms_Nm: float
    contact_error_m: float
    stuck_correction_sq: float = 0.0


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """The optimized motion and everything measured on it.

    Attributes:
        motion: The optimized motion (same frames and keys as the input).
        status: How the run ended.
        message: One line saying so, with the numbers.
        iterations: The frozen per-iteration log.
        contacts: The contact schedule used (detected or given).
        tau_Nm: (F, nv) joint torques (clipped to the limits; zero on the root rows).
        contact_forces_N: (F, P, 3) contact force of each point, world axes, N.
        root_residual: (F, 6) root residual wrench, world axes: force (N), torque about the CoM (N m).
        infeasible_frames: Frames whose residual exceeds the tolerance at the end.
        repairs: The torque-limit repair's rounds after the passes (empty when it did not run).
    """

    motion: Motion
    status: OptimizeStatus
    message: str
    iterations: tuple[IterationRecord, ...]
    contacts: ContactSchedule
    tau_Nm: np.ndarray
    contact_forces_N: np.ndarray
    root_residual: np.ndarray
    infeasible_frames: tuple[int, ...]
    repairs: tuple[RepairRecord, ...] = ()

    @property
    def converged(self) -> bool:
        """True when the status is :attr:`OptimizeStatus.CONVERGED`."""
        return self.status is OptimizeStatus.CONVERGED
