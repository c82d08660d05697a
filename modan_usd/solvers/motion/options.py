"""Settings of the relaxed dynamics optimization (see :mod:`.optimize` for the algorithm)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.correction import DYNAMICS_MODES
from modan_usd.solvers.motion.friction import DistributionSettings
from modan_usd.solvers.motion.keyframes import Motion

KEY_MODES: tuple[str, ...] = ("keep", "replace")


@dataclass(frozen=True)
class RepairSettings:
    """Settings of :func:`.limit_repair.repair_torque_limits`.

    Attributes:
        enabled: Run the repair when a joint no contact acts on ends over its limit.
        window: Free frames on each side of a violating frame that may move.
        max_span: Most frames one round evaluates (the worst violations first).
        excess_weight: ``w``: one N m over a bound counts as ``w`` N of root residual (the passes use 3).
        margin: The rows aim at ``(1 - margin)`` of the limit.
        max_rounds: Most rounds.
        patience: Rounds without fewer violations after which the repair stops.
        attempts: Most tenfold increases of ``mu`` in one round.
        fd_step: Finite-difference step, m or rad.
        guard: Largest relative growth of the final root residual's sum of squares a kept step may cause.
        clamp_sweeps: Most re-solves with the coordinates the range clamp stopped fixed.
    """

    enabled: bool = True
    window: int = 3
    max_span: int = 48
    excess_weight: float = 30.0
    margin: float = 3e-3
    max_rounds: int = 40
    patience: int = 6
    attempts: int = 6
    fd_step: float = 1e-6
    guard: float = 0.05
    clamp_sweeps: int = 4


@dataclass(frozen=True)
class OptimizeOptions:
    """Settings of :func:`optimize_motion`.

    Attributes:
        relaxation: ``k`` in (0, 1); None takes the character environment's.
        epsilon: Threshold on ``C`` (>= 0); None takes the environment's.
        max_iter: Most passes.
        keys: ``"keep"`` holds every key frame; ``"replace"`` lets keys move.
        held_weight: Weight of held frames' own acceleration rows in the integration (>= 0).
        stance_damping: ``beta`` of the root step (see :mod:`.root_step`), >= 0.
        proximity: ``gamma`` of the root step, >= 0; None: 1e-4 when keys are kept (the held keys
            anchor the motion), 3e-3 when they may move (then it anchors the motion).
        joint_proximity: ``mu`` of the joints' integration (see :mod:`.integration`), > 0.
        excess_weight: Weight of torque above the limits against root residual, in the merit and
            the root step (1: one N m over a limit counts as one N of residual).
        projection_stiffness: None: the position projection uses the kinetic metric ``M``; a number ``c``
            uses ``diag(M) + c`` instead (see :mod:`.projection`).
        dynamics: ``"hybrid"`` or ``"forward"`` (see :mod:`.correction`).
        torque_margin: The passes clip the joint torques at ``(1 - margin)`` of their limits (relative,
            >= 0): the relaxation approaches a limit geometrically and stops once the correction is
            below epsilon, so aiming a little inside ends inside.
        max_step: Trust region: the largest change of one coordinate in one pass (m or rad).
        distribution: Contact-force distribution weights.
        residual_tolerance_force_N: Largest root residual force a frame may keep to count as feasible;
            None: 1% of the body weight.
        residual_tolerance_torque_Nm: Same for the torque; None: 1% of the body weight times 1 m.
        line_search_steps: Most halvings of a step that does not lower the merit.
        contact_tolerance_m: Contact error the final polish aims for, m.
        polish_steps: Most projection-and-clamp steps of the final polish.
        limit_repair: The torque-limit repair after the passes (see :mod:`.limit_repair`).
        tail_extrapolation: Near convergence, stretch each segment's first step candidate to where its
            geometrically shrinking corrections head (see :mod:`.tail`); False: the plain relaxation.
    """

    relaxation: float | None = None
    epsilon: float | None = None
    max_iter: int = 100
    keys: str = "keep"
    held_weight: float = 1.0
    stance_damping: float = 0.01
    proximity: float | None = None
    joint_proximity: float = 1e-2
    excess_weight: float = 3.0
    projection_stiffness: float | None = None
    dynamics: str = "hybrid"
    torque_margin: float = 1e-3
    max_step: float = 0.05
    distribution: DistributionSettings = field(default_factory=DistributionSettings)
    residual_tolerance_force_N: float | None = None
    residual_tolerance_torque_Nm: float | None = None
    line_search_steps: int = 4
    contact_tolerance_m: float = 1e-5
    polish_steps: int = 5
    limit_repair: RepairSettings = field(default_factory=RepairSettings)
    tail_extrapolation: bool = True


def check_options(kin: KinematicModel, motion: Motion, options: OptimizeOptions) -> tuple[float, float]:
    """Validate the settings against the motion; return ``(k, epsilon)`` (environment defaults filled in).

    Raises:
        InputError: One line naming the bad setting and its valid range.
    """
    env = kin.character.environment
    k = env.relaxation if options.relaxation is None else float(options.relaxation)
    eps = env.epsilon if options.epsilon is None else float(options.epsilon)
    if not (np.isfinite(k) and 0.0 < k < 1.0):
        raise InputError(f"relaxation k={k:g} must be strictly between 0 and 1")
    if not np.isfinite(eps) or eps < 0.0:
        raise InputError(f"epsilon {eps:g} must be a non-negative number")
    if options.max_iter < 1:
        raise InputError(f"max_iter {options.max_iter} must be >= 1")
    if options.keys not in KEY_MODES:
        raise InputError(f"keys '{options.keys}' does not exist; key modes are: {', '.join(KEY_MODES)}")
    if options.dynamics not in DYNAMICS_MODES:
        raise InputError(f"dynamics '{options.dynamics}' does not exist; modes are: {', '.join(DYNAMICS_MODES)}")
    _check_numbers(options)
    repair = options.limit_repair
    if repair.window < 1 or repair.max_span < 3 or repair.max_rounds < 0 or repair.attempts < 1 \
            or repair.clamp_sweeps < 0 or repair.patience < 1:
        raise InputError("limit_repair: window >= 1, max_span >= 3, max_rounds >= 0, attempts >= 1, "
                         "clamp_sweeps >= 0 and patience >= 1 are needed")
    if not (0.0 <= repair.margin < 1.0 and repair.excess_weight > 0.0 and repair.fd_step > 0.0
            and repair.guard >= 0.0):
        raise InputError(f"limit_repair: margin {repair.margin:g} must be in [0, 1), excess_weight "
                         f"{repair.excess_weight:g} and fd_step {repair.fd_step:g} > 0, guard {repair.guard:g} >= 0")
    if motion.n_frames < 3:
        raise InputError(f"optimization needs at least 3 frames; got {motion.n_frames}")
    return k, eps


def _check_numbers(options: OptimizeOptions) -> None:
    """Every weight, tolerance and count of the settings in its range (NaN is in none)."""
    at_least_zero = {"held_weight": options.held_weight, "stance_damping": options.stance_damping,
                     "excess_weight": options.excess_weight, "proximity": options.proximity,
                     "projection_stiffness": options.projection_stiffness}
    above_zero = {"joint_proximity": options.joint_proximity, "contact_tolerance_m": options.contact_tolerance_m,
                  "max_step": options.max_step, "residual_tolerance_force_N": options.residual_tolerance_force_N,
                  "residual_tolerance_torque_Nm": options.residual_tolerance_torque_Nm}
    for name, value in at_least_zero.items():
        if value is not None and not (np.isfinite(value) and value >= 0.0):
            raise InputError(f"{name} {value:g} must be a finite number >= 0")
    for name, value in above_zero.items():
        if value is not None and not (np.isfinite(value) and value > 0.0):
            raise InputError(f"{name} {value:g} must be a finite number > 0")
    if not (np.isfinite(options.torque_margin) and 0.0 <= options.torque_margin < 1.0):
        raise InputError(f"torque_margin {options.torque_margin:g} must be in [0, 1)")
    for name, count in (("line_search_steps", options.line_search_steps), ("polish_steps", options.polish_steps)):
        if count < 0:
            raise InputError(f"{name} {count} must be >= 0")
    dist = options.distribution
    if not (np.isfinite(dist.length_scale_m) and dist.length_scale_m > 0.0 and np.isfinite(dist.regularization)
            and dist.regularization > 0.0 and dist.edges >= 3 and np.isfinite(dist.limit_weight)
            and dist.limit_weight >= 0.0 and dist.limit_updates >= 0 and np.isfinite(dist.limit_tolerance)
            and dist.limit_tolerance >= 0.0):
        raise InputError("distribution: length_scale_m and regularization must be finite and > 0, edges >= 3, "
                         "limit_weight and limit_tolerance finite and >= 0, limit_updates >= 0")
