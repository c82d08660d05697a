"""Consistency checks on an in-memory :class:`~modan_usd.character.model.Character` (no pxr).

Paper function 7, character half: every check is a pure function of the
character and returns :class:`Issue` records; nothing raises for a bad value.
The stage half (skeleton tree, link prims, authored attributes, metadata,
UsdSkel validity) lives in :mod:`modan_usd.usd.consistency`, which runs these
checks too and fills in each issue's prim path.

Conventions checked (``docs/schema.md``): masses in kg, > 0; inertia in
kg m^2 about the centre of mass, symmetric positive definite with principal
moments obeying the triangle inequality; limits in rad with ``low < high``;
the rest pose (zero rotation vector, angle 0) inside every limit, a rest pose
exactly on a bound counting as inside. Left/right asymmetry of mass, bone
length and mirrored limits beyond a relative tolerance is a warning.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from modan_usd.character.model import Character, Environment, Link
from modan_usd.character.roles import mirror_role

Severity = Literal["error", "warning"]
SEVERITIES: tuple[str, ...] = ("error", "warning")
DEFAULT_ASYMMETRY_TOLERANCE = 0.05
"""Relative left/right difference above which ``symmetry.*`` warnings are raised."""

REST_TOLERANCE_RAD = 1e-6
"""Slack for the rest pose against a bound (limits are stored as 32-bit degrees)."""
AXIS_TOLERANCE = 1e-4
"""Allowed deviation of a revolute axis norm from 1."""
TRIANGLE_TOLERANCE = 1e-6
"""Relative slack (of the largest moment) on the triangle inequality."""
MIRRORED_DOFS: frozenset[str] = frozenset({"rotY", "rotZ"})
"""Limit DOFs that change sign under the left/right mirror x -> -x (rotations about Y and Z)."""


@dataclass(frozen=True)
class Issue:
    """One finding of the consistency checker.

    Attributes:
        severity: ``"error"`` (the character is unusable or wrong) or ``"warning"``.
        code: A stable dotted code such as ``"mass.non_positive"`` (see ``docs/checker.md``).
        path: The prim path the issue is about; ``""`` until the stage layer fills it in.
        message: One line naming the value, the rule and, where there is one, the valid choices.
        link: The link the issue is about, ``""`` for stage- or character-wide issues.
    """

    severity: Severity
    code: str
    path: str
    message: str
    link: str = ""

    def to_dict(self) -> dict[str, str]:
        """The issue as a JSON-ready dictionary."""
        return asdict(self)

    def format(self) -> str:
        """One line: ``severity  code  path: message``."""
        return f"{self.severity}  {self.code}  {self.path or self.link or '-'}: {self.message}"


@dataclass(frozen=True)
class CheckReport:
    """What the checker found on one stage.

    Attributes:
        stage: The stage checked (file path or layer identifier).
        issues: Every issue, sorted by path then code.
    """

    stage: str
    issues: tuple[Issue, ...] = ()

    @property
    def errors(self) -> tuple[Issue, ...]:
        """The issues of severity ``"error"``."""
        return tuple(i for i in self.issues if i.severity == "error")

    @property
    def warnings(self) -> tuple[Issue, ...]:
        """The issues of severity ``"warning"``."""
        return tuple(i for i in self.issues if i.severity == "warning")

    @property
    def ok(self) -> bool:
        """True when there are no errors (warnings allowed)."""
        return not self.errors

    def summary(self) -> str:
        """``"N errors, M warnings"``."""
        n, m = len(self.errors), len(self.warnings)
        return f"{n} error{'s' * (n != 1)}, {m} warning{'s' * (m != 1)}"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary: stage, ok, counts, errors and warnings (lists of issue dicts)."""
        return {
            "stage": self.stage, "ok": self.ok,
            "error_count": len(self.errors), "warning_count": len(self.warnings),
            "errors": [i.to_dict() for i in self.errors], "warnings": [i.to_dict() for i in self.warnings],
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON text."""
        return json.dumps(self.to_dict(), indent=2)


def _error(code: str, message: str, link: str = "") -> Issue:
    return Issue("error", code, "", message, link)


def _warning(code: str, message: str, link: str = "") -> Issue:
    return Issue("warning", code, "", message, link)


def check_mass(link: Link) -> list[Issue]:
    """Mass and centre of mass: mass finite and > 0 kg, centre of mass finite."""
    issues = []
    if not math.isfinite(link.mass_kg):
        issues.append(_error("mass.not_finite", f"mass is {link.mass_kg} kg; must be a finite number > 0", link.name))
    elif link.mass_kg <= 0:
        issues.append(_error("mass.non_positive", f"mass is {link.mass_kg:g} kg; must be > 0", link.name))
    if not np.isfinite(link.com_m).all():
        issues.append(_error("com.not_finite", f"centre of mass {link.com_m.tolist()} m is not finite", link.name))
    return issues


def check_inertia(link: Link) -> list[Issue]:
    """Inertia tensor: finite, symmetric, positive definite, principal moments obey the triangle inequality.

    Only the first failing property is reported (a tensor that is not positive
    definite usually breaks the triangle inequality as well).
    """
    inertia = link.inertia_kgm2
    if inertia.shape != (3, 3) or not np.isfinite(inertia).all():
        return [_error("inertia.not_finite", "inertia tensor is not a finite 3x3 matrix", link.name)]
    scale = max(float(np.abs(inertia).max()), 1e-300)
    if np.abs(inertia - inertia.T).max() > 1e-9 * scale:
        return [_error("inertia.not_symmetric", "inertia tensor is not symmetric", link.name)]
    moments = np.linalg.eigvalsh(inertia)
    shown = ", ".join(f"{m:.4g}" for m in moments)
    if moments[0] <= 0:
        return [_error("inertia.not_positive_definite",
                       f"principal moments ({shown}) kg m^2 are not all > 0", link.name)]
    largest, rest = moments[2], moments[0] + moments[1]
    if largest > rest + TRIANGLE_TOLERANCE * largest:
        return [_error("inertia.triangle_inequality",
                       f"principal moments ({shown}) kg m^2 break the triangle inequality: "
                       f"{largest:.4g} > {moments[0]:.4g} + {moments[1]:.4g}", link.name)]
    return []


def check_limits(link: Link) -> list[Issue]:
    """Limits: finite, ``low < high``, and the rest pose (0) inside ``[low, high]``."""
    issues = []
    for dof, low, high in zip(link.limit_names, link.limit_low_rad, link.limit_high_rad, strict=True):
        lo, hi = math.degrees(low), math.degrees(high)
        if not (math.isfinite(low) and math.isfinite(high)):
            issues.append(_error("limit.not_finite", f"{dof} limits [{lo}, {hi}] deg are not finite", link.name))
        elif low >= high:
            issues.append(_error("limit.low_ge_high",
                                 f"{dof} limit low {lo:.6g} deg is not below high {hi:.6g} deg", link.name))
        elif low > REST_TOLERANCE_RAD or high < -REST_TOLERANCE_RAD:
            issues.append(_error("rest.outside_limits",
                                 f"rest pose ({dof} = 0 deg) is outside the limits [{lo:.6g}, {hi:.6g}] deg",
                                 link.name))
    return issues


def _non_negative(value: float, code: str, label: str, unit: str, link: str) -> list[Issue]:
    if not math.isfinite(value):
        return [_error(f"{code}.not_finite", f"{label} is {value}{unit}; must be a finite number >= 0", link)]
    if value < 0:
        return [_error(f"{code}.negative", f"{label} is {value:g}{unit}; must be >= 0", link)]
    return []


def check_weights(link: Link) -> list[Issue]:
    """Stiffness weight, importance and maximum torque: finite and >= 0."""
    return (_non_negative(link.stiffness_weight, "stiffness", "stiffness weight", "", link.name)
            + _non_negative(link.importance, "importance", "importance", "", link.name)
            + _non_negative(link.max_torque_nm, "torque", "max torque", " N m", link.name))


def check_axis(link: Link) -> list[Issue]:
    """A revolute joint's axis: finite and of unit length."""
    if link.joint_type != "revolute":
        return []
    norm = float(np.linalg.norm(link.axis)) if np.isfinite(link.axis).all() else float("nan")
    if not abs(norm - 1.0) <= AXIS_TOLERANCE:
        return [_error("axis.not_unit", f"revolute axis {link.axis.tolist()} has length {norm:.6g}; must be 1",
                       link.name)]
    return []


def check_link(link: Link) -> list[Issue]:
    """Every per-link check: mass, inertia, limits and rest pose, weights, axis."""
    return check_mass(link) + check_inertia(link) + check_limits(link) + check_weights(link) + check_axis(link)


def check_environment(env: Environment) -> list[Issue]:
    """Gravity >= 0, friction >= 0 with dynamic <= static, 0 < relaxation < 1, epsilon > 0."""
    values = {
        "gravity": env.gravity_mps2, "static friction": env.static_friction,
        "dynamic friction": env.dynamic_friction, "relaxation": env.relaxation, "epsilon": env.epsilon,
        "ground height": env.ground_height_m,
    }
    bad = [name for name, value in values.items() if not math.isfinite(value)]
    if bad:
        return [_error("environment.not_finite", f"{', '.join(bad)} must be finite numbers")]
    issues = []
    if env.gravity_mps2 < 0:
        issues.append(_error("environment.gravity_negative",
                             f"gravity is {env.gravity_mps2:g} m/s^2; must be >= 0 (it acts along minus the up axis)"))
    for name in ("static friction", "dynamic friction"):
        if values[name] < 0:
            issues.append(_error("environment.friction_negative", f"{name} is {values[name]:g}; must be >= 0"))
    if env.dynamic_friction > env.static_friction:
        issues.append(_error("environment.dynamic_above_static",
                             f"dynamic friction {env.dynamic_friction:g} exceeds static friction "
                             f"{env.static_friction:g}; must be <= static"))
    if not 0 < env.relaxation < 1:
        issues.append(_error("environment.relaxation_out_of_range",
                             f"relaxation k is {env.relaxation:g}; must be 0 < k < 1"))
    if env.epsilon <= 0:
        issues.append(_error("environment.epsilon_non_positive", f"epsilon is {env.epsilon:g}; must be > 0"))
    return issues


def _relative_difference(a: float, b: float) -> float:
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0


def mirrored_limits(link: Link) -> tuple[np.ndarray, np.ndarray]:
    """A link's limits seen from the other side: rotY and rotZ negated and swapped (mirror x -> -x), rad."""
    low, high = link.limit_low_rad.copy(), link.limit_high_rad.copy()
    for i, dof in enumerate(link.limit_names):
        if dof in MIRRORED_DOFS:
            low[i], high[i] = -link.limit_high_rad[i], -link.limit_low_rad[i]
    return low, high


def _compare_pair(left: Link, right: Link, tolerance: float) -> list[Issue]:
    """Mass, bone length and mirrored limits of a left link against its right counterpart."""
    pair = f"{left.name}/{right.name}"
    issues = []
    rel = _relative_difference(left.mass_kg, right.mass_kg)
    if rel > tolerance:
        issues.append(_warning("symmetry.mass", f"masses of {pair} differ by {rel:.1%} ({left.mass_kg:.4g} vs "
                                                f"{right.mass_kg:.4g} kg); tolerance {tolerance:.1%}", left.name))
    len_l = float(np.linalg.norm(left.T_parent_joint[:3, 3]))
    len_r = float(np.linalg.norm(right.T_parent_joint[:3, 3]))
    rel = _relative_difference(len_l, len_r)
    if rel > tolerance:
        issues.append(_warning("symmetry.length", f"bone lengths of {pair} differ by {rel:.1%} ({len_l:.4g} vs "
                                                  f"{len_r:.4g} m); tolerance {tolerance:.1%}", left.name))
    if left.joint_type != right.joint_type:
        issues.append(_warning("symmetry.joint_type",
                               f"joint types of {pair} differ ({left.joint_type} vs {right.joint_type})", left.name))
        return issues
    if not left.limit_names:
        return issues
    low_r, high_r = mirrored_limits(right)
    span = max(float((left.limit_high_rad - left.limit_low_rad).max()), float((high_r - low_r).max()))
    diff = np.maximum(np.abs(left.limit_low_rad - low_r), np.abs(left.limit_high_rad - high_r))
    worst = int(np.argmax(diff))
    if span > 0 and np.isfinite(diff).all() and diff[worst] > tolerance * span:
        issues.append(_warning(
            "symmetry.limit",
            f"{left.limit_names[worst]} limits of {pair} differ by {math.degrees(diff[worst]):.3g} deg after "
            f"mirroring (rotY, rotZ negated and swapped on the right); tolerance {tolerance:.1%} of the "
            f"{math.degrees(span):.4g} deg range", left.name))
    return issues


def check_symmetry(character: Character, *, tolerance: float = DEFAULT_ASYMMETRY_TOLERANCE,
                   links: Collection[str] | None = None) -> list[Issue]:
    """Left/right asymmetry of links paired by role (``hand_l`` with ``hand_r``): warnings only.

    Args:
        character: The character.
        tolerance: Relative tolerance: masses and bone lengths (distance of
            the joint from its parent joint) may differ by this fraction of
            the larger one, mirrored limits by this fraction of the larger
            range of motion.
        links: Only compare pairs whose both links are in this collection
            (default: every link).

    Returns:
        ``symmetry.*`` warnings, one per differing quantity and pair.
    """
    by_role = {link.role: link for link in character.links if link.role}
    issues = []
    for link in character.links:
        if not link.role.endswith("_l") or (links is not None and link.name not in links):
            continue
        other = by_role.get(mirror_role(link.role))
        if other is None:
            issues.append(_warning("symmetry.unpaired",
                                   f"role '{link.role}' has no '{mirror_role(link.role)}' counterpart", link.name))
        elif links is None or other.name in links:
            issues.extend(_compare_pair(link, other, tolerance))
    return issues


def check_character(character: Character, *, asymmetry_tolerance: float = DEFAULT_ASYMMETRY_TOLERANCE,
                    links: Collection[str] | None = None) -> list[Issue]:
    """Every character-level check: per-link values, environment, left/right symmetry.

    Args:
        character: The character.
        asymmetry_tolerance: See :func:`check_symmetry`.
        links: Names of the links whose attributes are real data (default:
            all). The stage layer passes the links that have a link prim, so a
            joint without one (neutral placeholder attributes) is reported once
            as a missing prim rather than once per placeholder value.

    Returns:
        The issues, in link order, then environment, then symmetry.
    """
    issues = []
    for link in character.links:
        if links is None or link.name in links:
            issues.extend(check_link(link))
    issues.extend(check_environment(character.environment))
    issues.extend(check_symmetry(character, tolerance=asymmetry_tolerance, links=links))
    return issues
