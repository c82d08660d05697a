"""How physical a motion is: the numbers ``modan metrics`` reports, for any motion, ours or imported.

Every metric is defined in ``docs/motion.md``; in short, with ``h = 1 / fps``:

* ``root_force_rms_N``, ``root_torque_rms_Nm``, ``root_force_max_N``: the root
  residual wrench (what the contacts cannot supply, world axes, torque about the
  centre of mass) as the RMS over frames of its force and torque norms and the
  largest force norm;
* ``skate_mm_per_frame``: the largest horizontal displacement of a planted point
  between two consecutive frames where it is planted;
* ``penetration_mm``: the deepest any ground point goes below the ground;
* ``float_mm``: the highest any active point is above its support;
* ``range_violations``: (frame, limit coordinate) pairs outside the joint range
  by more than 1e-6 rad;
* ``torque_violations``: (frame, actuated coordinate) pairs whose inverse-dynamics
  torque exceeds the limit by more than 0.01% of it;
* ``friction_violations``: (frame, point) pairs whose contact force leaves the
  Coulomb cone of its friction coefficient (or pulls);
* ``key_deviation_mm``: the largest distance between a link's joint origin at a
  key frame and the same link in the reference key pose (None without a reference);
* ``flight_com_accel_error_mps2``: over frames whose neighbours are also without
  contact, the largest ``|c''_up + g|`` of the centre of mass by central
  differences (None without such frames);
* ``jerk_rms``: RMS over frames and links of the norm of the third difference of
  the links' joint origins, ``|p_{i+3} - 3 p_{i+2} + 3 p_{i+1} - p_i| / h^3``, m/s^3.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.blas import single_blas_thread
from modan_usd.solvers.motion.contacts import (
    ContactSchedule,
    detect_contacts,
    detect_contacts_at_keys,
    ground_points,
    surface_heights,
)
from modan_usd.solvers.motion.evaluation import Evaluator
from modan_usd.solvers.motion.friction import DistributionSettings
from modan_usd.solvers.motion.geometric import link_poses
from modan_usd.solvers.motion.joint_ranges import RANGE_TOLERANCE_RAD, check_ranges
from modan_usd.solvers.motion.keyframes import Keyframes, Motion, validate_configurations
from modan_usd.solvers.motion.layout import joint_layout

#: Relative tolerance of a torque-limit check (0.01% of the limit: the optimizer's convergence level).
TORQUE_TOLERANCE = 1e-4
FRICTION_TOLERANCE = 1e-6

METRIC_KEYS: tuple[str, ...] = (
    "root_force_rms_N", "root_torque_rms_Nm", "root_force_max_N", "skate_mm_per_frame", "penetration_mm",
    "float_mm", "range_violations", "torque_violations", "friction_violations", "key_deviation_mm",
    "flight_com_accel_error_mps2", "jerk_rms",
)


@dataclass(frozen=True)
class MotionMetrics:
    """The metrics of one motion (see the module docstring for the definitions)."""

    root_force_rms_N: float
    root_torque_rms_Nm: float
    root_force_max_N: float
    skate_mm_per_frame: float
    penetration_mm: float
    float_mm: float
    range_violations: int
    torque_violations: int
    friction_violations: int
    key_deviation_mm: float | None
    flight_com_accel_error_mps2: float | None
    jerk_rms: float

    def as_dict(self) -> dict[str, float | int | None]:
        """The metrics under their JSON keys, in the documented order."""
        values = asdict(self)
        return {key: values[key] for key in METRIC_KEYS}


def friction_violations(forces_N: np.ndarray, mu: np.ndarray, up: np.ndarray) -> int:
    """Count (frame, point) forces outside ``|f_t| <= mu f_n``, ``f_n >= 0``.

    Args:
        forces_N: (F, P, 3) contact forces, world axes, N.
        mu: (F, P) friction coefficient of each.
        up: (3,) ground normal.

    Returns:
        The count (zero forces never count).
    """
    normal = forces_N @ up
    tangential = np.linalg.norm(forces_N - normal[..., None] * up, axis=-1)
    scale = np.linalg.norm(forces_N, axis=-1)
    bad = (normal < -FRICTION_TOLERANCE * (1.0 + scale)) | (
        tangential > mu * normal + FRICTION_TOLERANCE * (1.0 + scale))
    return int(np.count_nonzero(bad))


def compute_metrics(kin: KinematicModel, motion: Motion, contacts: ContactSchedule | None = None, *,
                    reference: Keyframes | None = None, forces_N: np.ndarray | None = None,
                    settings: DistributionSettings | None = None) -> MotionMetrics:
    """Measure a motion.

    Args:
        kin: The kinematic model (its environment gives gravity, friction and the ground).
        motion: The motion.
        contacts: Its contact schedule; default: detected (at the keys when it has two or more).
        reference: Key poses to measure ``key_deviation_mm`` against (matched by time).
        forces_N: (F, P, 3) contact forces to check against the friction cones (e.g. read from a
            stage); default: the forces the distribution finds, which are inside by construction.
        settings: Distribution weights.

    Returns:
        The metrics.
    """
    with single_blas_thread():
        return _measure(kin, motion, contacts, reference, forces_N, settings)


def _measure(kin: KinematicModel, motion: Motion, contacts: ContactSchedule | None, reference: Keyframes | None,
             forces_N: np.ndarray | None, settings: DistributionSettings | None) -> MotionMetrics:
    Q = validate_configurations(kin, motion.Q)
    fps, F = motion.fps, motion.n_frames
    if contacts is None:
        contacts = detect_contacts_at_keys(kin, motion.with_Q(Q)) if motion.key_indices.size >= 2 \
            else detect_contacts(kin, Q, fps)
    layout = joint_layout(kin)
    env = kin.character.environment
    up = kin.character.up_vector
    ev = Evaluator(kin, layout, contacts, settings).evaluate(Q, fps, inertia=False)
    res = ev.root_residual
    force = np.linalg.norm(res[:, :3], axis=1)
    torque = np.linalg.norm(res[:, 3:], axis=1)

    p = ev.sweep.p_points
    height = p @ up - surface_heights(kin, contacts.points)
    step = np.diff(p, axis=0)
    horizontal = np.linalg.norm(step - (step @ up)[..., None] * up, axis=-1)
    both = contacts.planted[1:] & contacts.planted[:-1]
    skate = float(horizontal[both].max(initial=0.0)) * 1000.0
    on_ground = ground_points(contacts.points)
    penetration = float(np.maximum(-height[:, on_ground], 0.0).max(initial=0.0)) * 1000.0
    floating = float(np.maximum(height[contacts.active], 0.0).max(initial=0.0)) * 1000.0

    act = layout.actuated_v
    limit = layout.torque_limit_nm[act]
    over = np.abs(ev.tau_wanted[:, act]) > limit * (1.0 + TORQUE_TOLERANCE)
    mu = np.where(contacts.sliding, env.dynamic_friction, env.static_friction)
    forces = ev.distribution.forces_N if forces_N is None else np.asarray(forces_N, dtype=float)

    flight = ~contacts.active.any(axis=1)
    inner = np.zeros(F, dtype=bool)
    inner[1:-1] = flight[1:-1] & flight[:-2] & flight[2:]
    flight_error = None
    if inner.any():
        c = ev.sweep.com @ up
        acc = (c[2:] - 2.0 * c[1:-1] + c[:-2]) * fps * fps
        flight_error = float(np.abs(acc + env.gravity_mps2)[inner[1:-1]].max())

    origins = link_poses(kin, Q)[..., :3, 3]
    jerk = 0.0
    if F >= 4:
        d3 = (origins[3:] - 3.0 * origins[2:-1] + 3.0 * origins[1:-2] - origins[:-3]) * fps ** 3
        jerk = float(np.sqrt(np.mean(np.sum(d3 * d3, axis=-1))))

    return MotionMetrics(
        root_force_rms_N=float(np.sqrt(np.mean(force ** 2))),
        root_torque_rms_Nm=float(np.sqrt(np.mean(torque ** 2))),
        root_force_max_N=float(force.max()),
        skate_mm_per_frame=skate,
        penetration_mm=penetration,
        float_mm=floating,
        range_violations=check_ranges(layout, Q, RANGE_TOLERANCE_RAD).count,
        torque_violations=int(np.count_nonzero(over)),
        friction_violations=friction_violations(forces, mu, up),
        key_deviation_mm=None if reference is None else key_deviation_mm(kin, motion.with_Q(Q), reference,
                                                                            origins),
        flight_com_accel_error_mps2=flight_error,
        jerk_rms=jerk,
    )


def key_deviation_mm(kin: KinematicModel, motion: Motion, reference: Keyframes,
                     origins: np.ndarray | None = None) -> float:
    """Largest distance, mm, between a link at a key frame of ``motion`` and in the reference key pose.

    Reference keys whose time is not a frame of the motion are ignored.
    """
    origins = link_poses(kin, motion.Q)[..., :3, 3] if origins is None else origins
    frames = np.rint((reference.times_s - motion.times_s[0]) * motion.fps).astype(int)
    ok = (frames >= 0) & (frames < motion.n_frames)
    ok &= np.abs(motion.times_s[np.clip(frames, 0, motion.n_frames - 1)] - reference.times_s) < 1e-6
    if not ok.any():
        return 0.0
    ref = link_poses(kin, validate_configurations(kin, reference.Q[ok], "reference key"))[..., :3, 3]
    return float(np.linalg.norm(origins[frames[ok]] - ref, axis=-1).max()) * 1000.0
