"""Motion generation (paper 3.4): keyframes, geometric and dynamic interpolation, relaxed ID/FD optimization.

Public API::

    keys = Keyframes(times_s, Q_keys)
    motion = interpolate_configurations(kin, keys, fps=30, method="linear")   # or interpolate_geometric
    result = optimize_motion(kin, motion, options=OptimizeOptions(keys="keep"))
    metrics = compute_metrics(kin, result.motion, result.contacts, reference=keys)

Everything is a function of a :class:`~modan_usd.character.pinocchio_model.KinematicModel`
and arrays; nothing here reads or writes USD. See ``docs/motion.md``.
"""

from modan_usd.solvers.motion.configuration import METHODS, interpolate_configurations
from modan_usd.solvers.motion.contacts import (
    ContactPoint,
    ContactSchedule,
    contact_positions,
    detect_contacts,
    detect_contacts_at_keys,
    foot_contact_points,
    schedule_from_intervals,
)
from modan_usd.solvers.motion.dynamic_interpolation import interpolate_dynamic
from modan_usd.solvers.motion.finite_differences import velocities_accelerations
from modan_usd.solvers.motion.friction import DistributionSettings, friction_pyramid
from modan_usd.solvers.motion.geometric import (
    configurations_from_link_poses,
    interpolate_geometric,
    interpolate_link_poses,
    link_poses,
)
from modan_usd.solvers.motion.keyframes import Keyframes, Motion
from modan_usd.solvers.motion.limit_repair import RepairRecord, RepairSettings
from modan_usd.solvers.motion.metrics import METRIC_KEYS, MotionMetrics, compute_metrics
from modan_usd.solvers.motion.optimize import KEY_MODES, OptimizeOptions, optimize_motion
from modan_usd.solvers.motion.report import IterationRecord, OptimizeResult, OptimizeStatus

__all__ = [
    "KEY_MODES",
    "METHODS",
    "METRIC_KEYS",
    "ContactPoint",
    "ContactSchedule",
    "DistributionSettings",
    "IterationRecord",
    "Keyframes",
    "Motion",
    "MotionMetrics",
    "OptimizeOptions",
    "OptimizeResult",
    "OptimizeStatus",
    "RepairRecord",
    "RepairSettings",
    "compute_metrics",
    "configurations_from_link_poses",
    "contact_positions",
    "detect_contacts",
    "detect_contacts_at_keys",
    "foot_contact_points",
    "friction_pyramid",
    "interpolate_configurations",
    "interpolate_dynamic",
    "interpolate_geometric",
    "interpolate_link_poses",
    "link_poses",
    "optimize_motion",
    "schedule_from_intervals",
    "velocities_accelerations",
]
