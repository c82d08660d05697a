"""Compile conditions into tasks: validation, default targets, joint weights, levels.

Everything a user can get wrong is caught here and raised as one-line
:class:`~modan_usd.errors.InputError`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError, unknown_name
from modan_usd.solvers.ik.conditions import HOLDS, CenterOfMass, Condition, Drag, Pin, Posture, condition_label
from modan_usd.solvers.ik.limits import JointLimits
from modan_usd.solvers.ik.options import IkOptions
from modan_usd.solvers.ik.tasks import ComTask, FrameTask, PostureTask, Task, support_polygon

# Smallest stiffness weight used (a weight of 0 would make a joint infinitely cheap to move).
MIN_JOINT_WEIGHT = 1e-3
_FOOT_ROLES = ("foot", "toe")
_LIMITS: weakref.WeakKeyDictionary[KinematicModel, JointLimits] = weakref.WeakKeyDictionary()
_SCALE: weakref.WeakKeyDictionary[KinematicModel, np.ndarray] = weakref.WeakKeyDictionary()
_DATA_POOL: weakref.WeakKeyDictionary[KinematicModel, list[pin.Data]] = weakref.WeakKeyDictionary()


def borrow_data(kin: KinematicModel) -> pin.Data:
    """A Pinocchio workspace for ``kin`` from a per-model pool (``pin.Data(model)`` costs milliseconds).

    Give it back with :func:`return_data`; list ``pop``/``append`` keep the pool thread-safe.
    """
    pool = _DATA_POOL.get(kin)
    if pool is None:
        pool = _DATA_POOL.setdefault(kin, [])
    try:
        return pool.pop()
    except IndexError:
        return kin.create_data()


def return_data(kin: KinematicModel, data: pin.Data) -> None:
    """Put a workspace borrowed with :func:`borrow_data` back into the pool."""
    pool = _DATA_POOL.get(kin)
    if pool is not None and len(pool) < 8:
        pool.append(data)


def joint_limits(kin: KinematicModel) -> JointLimits:
    """The (cached) joint-range box of a model."""
    limits = _LIMITS.get(kin)
    if limits is None:
        limits = _LIMITS[kin] = JointLimits(kin)
    return limits


def finite_vector(value: object, size: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` entries, or a one-line :class:`InputError` naming ``what``."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {size} numbers; got {value!r}") from None
    if array.shape != (size,):
        raise InputError(f"{what} must have {size} entries; got shape {array.shape}")
    if not math.isfinite(array.sum()) and not np.isfinite(array).all():  # a finite sum says it at once
        raise InputError(f"{what} contains NaN or inf: {array.tolist()}")
    return array


def rotation_matrix(value: object, what: str) -> np.ndarray:
    """``value`` as a 3x3 rotation matrix (orthonormal to 1e-6, det +1), or a one-line :class:`InputError`."""
    try:
        R = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a 3x3 rotation matrix") from None
    if R.shape != (3, 3):
        raise InputError(f"{what} must be a 3x3 rotation matrix; got shape {R.shape}")
    if not np.isfinite(R).all():
        raise InputError(f"{what} contains NaN or inf")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0.0:
        raise InputError(f"{what} is not a rotation matrix (orthonormal, determinant +1)")
    return R


def _importance(value: object, what: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{what} importance must be a number; got {value!r}") from None
    if not math.isfinite(x) or x < 0.0:
        raise InputError(f"{what} importance must be finite and >= 0; got {value!r}")
    return x


def _level(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(f"{what} level must be an integer >= 0; got {value!r}")
    return int(value)


def validate_options(options: IkOptions) -> None:
    """Raise :class:`InputError` for unusable options."""
    if not isinstance(options.max_iterations, (int, np.integer)) or options.max_iterations < 1:
        raise InputError(f"max_iterations must be an integer >= 1; got {options.max_iterations!r}")
    for name in ("position_tolerance_m", "orientation_tolerance_rad", "step_tolerance", "rotation_length_m",
                 "singular_threshold_m", "max_step"):
        value = getattr(options, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0.0:
            raise InputError(f"{name} must be a finite number > 0; got {value!r}")
    if not math.isfinite(options.max_damping_m) or options.max_damping_m < 0.0:
        raise InputError(f"max_damping_m must be finite and >= 0; got {options.max_damping_m!r}")


def validate_configuration(kin: KinematicModel, q: object, what: str = "start configuration") -> np.ndarray:
    """A finite (nq,) configuration with unit quaternions (normalised here)."""
    q = finite_vector(q, kin.nq, what)
    return pin.normalize(kin.model, q)


def joint_space_scale(kin: KinematicModel, joint_weights: dict[str, float] | None) -> np.ndarray:
    """``W^(-1/2)`` per velocity coordinate from the stiffness weights (root: the root link's weight).

    Returns:
        (nv,) scale (read-only); 0 for a locked (infinite-weight) joint.
    """
    if not joint_weights:
        scale = _SCALE.get(kin)
        if scale is None:
            scale = _SCALE[kin] = _joint_space_scale(kin, None)
        return scale
    return _joint_space_scale(kin, joint_weights)


def _joint_space_scale(kin: KinematicModel, joint_weights: dict[str, float] | None) -> np.ndarray:
    character = kin.character
    overrides = dict(joint_weights or {})
    for name in overrides:
        character.index(name)
    scale = np.zeros(kin.nv)
    for i, link in enumerate(character.links):
        if link.dof == 0:
            continue
        weight = float(overrides.get(link.name, link.stiffness_weight))
        if math.isnan(weight) or weight < 0.0:
            raise InputError(f"joint weight of '{link.name}' must be >= 0; got {weight!r}")
        weight = max(weight, MIN_JOINT_WEIGHT)
        iv = int(kin.idx_v[i])
        scale[iv:iv + link.dof] = 0.0 if math.isinf(weight) else 1.0 / math.sqrt(weight)
    scale.setflags(write=False)
    return scale


class Problem:
    """Compiled conditions of one solve (or of one drag session).

    Attributes:
        kin: The kinematic model.
        options: The options.
        conditions: The conditions as given.
        tasks: One task per condition (also those switched off by importance 0).
        levels: Active tasks (importance > 0) grouped by level, highest priority first.
        level_numbers: The level number of each group.
        winv_sqrt: (nv,) ``W^(-1/2)``.
        limits: The joint-range box (``None`` when limits are off).
        q_start: (nq,) start configuration, inside the joint ranges.
        start_projected: Whether the given start had to be moved into range.
    """

    def __init__(self, kin: KinematicModel, q0: object, conditions: Sequence[Condition],
                 options: IkOptions | None = None, data: pin.Data | None = None) -> None:
        options = IkOptions() if options is None else options
        if not isinstance(options, IkOptions):
            raise InputError(f"options must be an IkOptions; got {type(options).__name__}")
        validate_options(options)
        if isinstance(conditions, (Pin, Drag, Posture, CenterOfMass)):
            conditions = [conditions]
        conditions = list(conditions)
        for c in conditions:
            if not isinstance(c, (Pin, Drag, Posture, CenterOfMass)):
                raise InputError(f"unknown condition {c!r}; use Pin, Drag, Posture or CenterOfMass")
        self.kin = kin
        self.options = options
        self.conditions = tuple(conditions)
        self.data = borrow_data(kin) if data is None else data
        self.limits = joint_limits(kin) if options.enforce_limits else None
        q = validate_configuration(kin, q0)
        self.start_projected = False
        if self.limits is not None:
            q, _, self.start_projected = self.limits.project(q)
        self.q_start = q
        self.winv_sqrt = joint_space_scale(kin, options.joint_weights)
        pin.framesForwardKinematics(kin.model, self.data, q)
        self.tasks: list[Task] = [self._compile(c) for c in conditions]
        self._check_conflicts()
        active = [t for t in self.tasks if t.importance > 0.0 and t.max_rows > 0]
        self.level_numbers = tuple(sorted({t.level for t in active}))
        self.levels = tuple(tuple(t for t in active if t.level == k) for k in self.level_numbers)

    def validate_start(self, q0: object) -> np.ndarray:
        """A start configuration checked, normalised and moved into the joint ranges."""
        q = validate_configuration(self.kin, q0)
        if self.limits is not None:
            q = self.limits.project(q)[0]
        return q

    # -- compilation -------------------------------------------------------------------------------------------
    def _link(self, name: object, what: str) -> int:
        if not isinstance(name, str):
            raise InputError(f"{what} link must be a link name; got {name!r}")
        names = self.kin.character.link_names
        if name not in names:
            raise unknown_name("link", name, names)
        return names.index(name)

    def _effective_importance(self, condition: Condition, link_index: int, label: str) -> float:
        value = _importance(condition.importance, label)
        return value * (self.kin.character.links[link_index].importance if link_index >= 0 else 1.0)

    def _compile(self, c: Condition) -> Task:
        label = condition_label(c)
        if isinstance(c, (Pin, Drag)):
            return self._compile_frame(c, label)
        if isinstance(c, Posture):
            return self._compile_posture(c)
        return self._compile_com(c)

    def _compile_frame(self, c: Pin | Drag, label: str) -> FrameTask:
        index = self._link(c.link, label)
        level = _level(c.level, label)
        importance = self._effective_importance(c, index, label)
        point = finite_vector(c.point_m, 3, f"{label} point_m")
        if isinstance(c, Pin):
            if c.hold not in HOLDS:
                raise InputError(f"{label} hold '{c.hold}' is not valid; valid: {', '.join(HOLDS)}")
            position, orientation = c.hold in ("position", "both"), c.hold in ("orientation", "both")
        else:
            position, orientation = True, c.R_world_target is not None
        fid = int(self.kin.frame_ids[index])
        oMf = self.data.oMf[fid]
        p_now = oMf.act(point)
        p_target = (p_now if c.p_world_target_m is None
                    else finite_vector(c.p_world_target_m, 3, f"{label} p_world_target_m"))
        R_target = (np.array(oMf.rotation) if c.R_world_target is None
                    else rotation_matrix(c.R_world_target, f"{label} R_world_target"))
        return FrameTask(self.kin.model, fid, label=label, link_index=index, point_m=point, position=position,
                         orientation=orientation, p_world_target_m=p_target, R_world_target=R_target,
                         importance=importance, level=level, rotation_length_m=self.options.rotation_length_m)

    def _compile_posture(self, c: Posture) -> PostureTask:
        level = _level(c.level, "posture")
        importance = _importance(c.importance, "posture")
        if isinstance(c.reference, str):
            if c.reference == "rest":
                q_ref = self.kin.neutral()
            elif c.reference == "start":
                q_ref = self.q_start.copy()
            else:
                raise InputError(f"posture reference '{c.reference}' is not valid; valid: rest, start, or a "
                                 f"configuration of {self.kin.nq} numbers")
        else:
            q_ref = validate_configuration(self.kin, c.reference, "posture reference")
        character = self.kin.character
        weights = dict(c.weights or {})
        for name, w in weights.items():
            self._link(name, "posture weight")
            if not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0.0:
                raise InputError(f"posture weight of '{name}' must be finite and >= 0; got {w!r}")
        dof_weights = np.zeros(self.kin.nv)
        for i, link in enumerate(character.links):
            if link.dof == 0 or (link.joint_type == "free" and not c.include_root):
                continue
            iv = int(self.kin.idx_v[i])
            dof_weights[iv:iv + link.dof] = float(weights.get(link.name, 1.0))
        return PostureTask(self.kin.nv, q_reference=q_ref, dof_weights=dof_weights, importance=importance,
                           level=level)

    def _compile_com(self, c: CenterOfMass) -> ComTask:
        label = "center of mass"
        level = _level(c.level, label)
        importance = _importance(c.importance, label)
        margin = float(c.margin_m)
        if not math.isfinite(margin) or margin < 0.0:
            raise InputError(f"center of mass margin_m must be finite and >= 0; got {c.margin_m!r}")
        character = self.kin.character
        axes = (0, 2) if character.up_axis == "Y" else (0, 1)
        if c.p_world_target_m is not None:
            target = finite_vector(c.p_world_target_m, 3, f"{label} p_world_target_m")
            task = ComTask(horizontal_axes=axes, importance=importance, level=level, target_h=target[list(axes)])
        else:
            points = self._support_points()
            if len(points) == 0:
                raise InputError("center of mass without p_world_target_m needs a pinned foot or toe link "
                                 "(a Pin holding its position)")
            polygon = support_polygon(np.array(points)[:, list(axes)], margin)
            task = ComTask(horizontal_axes=axes, importance=importance, level=level, polygon=polygon)
        return task

    def _support_points(self) -> list[np.ndarray]:
        """World points of the pinned feet at their pin targets: link origins and child-link origins."""
        character = self.kin.character
        points: list[np.ndarray] = []
        for c in self.conditions:
            if not isinstance(c, Pin) or c.hold == "orientation" or c.link not in character.link_names:
                continue
            index = character.index(c.link)
            if not character.links[index].role.startswith(_FOOT_ROLES):
                continue
            oMf = self.data.oMf[int(self.kin.frame_ids[index])]
            R = np.array(oMf.rotation) if c.R_world_target is None or c.hold == "position" else \
                rotation_matrix(c.R_world_target, f"pin {c.link} R_world_target")
            point = finite_vector(c.point_m, 3, f"pin {c.link} point_m")
            p = oMf.act(point) if c.p_world_target_m is None else finite_vector(
                c.p_world_target_m, 3, f"pin {c.link} p_world_target_m")
            origin = p - R @ point
            points.append(origin)
            for child in character.children(index):
                points.append(origin + R @ character.links[child].T_parent_joint[:3, 3])
        return points

    def _check_conflicts(self) -> None:
        """A drag and a pin (or two drags) on one point of one link must not ask for different targets."""
        frames = [(c, t) for c, t in zip(self.conditions, self.tasks, strict=True) if isinstance(c, (Pin, Drag))]
        for i, (ci, ti) in enumerate(frames):
            for cj, tj in frames[i + 1:]:
                if ci.link != cj.link or (isinstance(ci, Pin) and isinstance(cj, Pin)):
                    continue
                same_point = np.allclose(ti.point_m, tj.point_m, atol=1e-12)
                pos_clash = (ti.position and tj.position and same_point
                             and not np.allclose(ti.p_world_target_m, tj.p_world_target_m, atol=1e-9))
                rot_clash = (ti.orientation and tj.orientation
                             and not np.allclose(ti.R_world_target, tj.R_world_target, atol=1e-9))
                if pos_clash or rot_clash:
                    what = "drag and a pin" if isinstance(ci, Pin) != isinstance(cj, Pin) else "two drags"
                    raise InputError(f"a {what} on link '{ci.link}' have different targets; drag the link "
                                     "without pinning it, or pin another link")
