"""The conditions an animator places on a pose (paper 3.3): pins, drags, target angles, balance.

Every condition is a frozen description; the solver compiles it into a task
(:mod:`modan_usd.solvers.ik.tasks`). Common fields:

* ``importance`` (>= 0, default 1): scales the condition's rows in the least
  squares, so that among conflicting conditions of one level the more
  important one is met more closely. It is multiplied by the link's own
  ``Link.importance`` attribute. 0 switches the condition off (its residual is
  still reported).
* ``level`` (int >= 0, default 0 for pins, drags and balance, 1 for posture):
  strict priority. A condition of a larger level moves the body only in the
  null space of all smaller levels, so it can never disturb them.

Frames: world positions in m, rotations as 3x3 world matrices
``R_world_link``, points on a link in the link's joint frame, m.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from numpy.typing import ArrayLike

from modan_usd.character.annotations import StoredPin

Hold = Literal["position", "orientation", "both"]
HOLDS: tuple[str, ...] = ("position", "orientation", "both")


@dataclass(frozen=True)
class Pin:
    """Hold a link (or a point on it) fixed in world space.

    Attributes:
        link: Name of the pinned link.
        hold: ``"position"``, ``"orientation"`` or ``"both"`` (6-D pin).
        point_m: (3,) point on the link, in the link frame, m; the origin by default.
        p_world_target_m: (3,) world position the point is held at, m;
            ``None`` keeps the point where it is in the start configuration.
        R_world_target: (3, 3) world orientation the link is held at;
            ``None`` keeps the start orientation.
        importance: Weight among conflicting conditions of the same level (>= 0).
        level: Priority level (0 is the highest).
    """

    link: str
    hold: Hold = "both"
    point_m: ArrayLike = (0.0, 0.0, 0.0)
    p_world_target_m: ArrayLike | None = None
    R_world_target: ArrayLike | None = None
    importance: float = 1.0
    level: int = 0

    @classmethod
    def from_stored(cls, stored: StoredPin, *, level: int | None = None, importance: float | None = None) -> Pin:
        """The pin a stage pin (``ModanPin`` of kind ``pin``) describes; ``level`` / ``importance`` override its own.

        Its time range is the caller's to apply (:meth:`StoredPin.active_at`).
        """
        return cls(stored.link, stored.hold, point_m=stored.point_m, p_world_target_m=stored.p_world_target_m,
                   R_world_target=stored.R_world_target,
                   importance=stored.importance if importance is None else importance,
                   level=stored.level if level is None else level)


@dataclass(frozen=True)
class Drag:
    """Move a link (or a point on it) to a world position and optionally an orientation.

    Attributes:
        link: Name of the dragged link.
        p_world_target_m: (3,) target of the point, world frame, m.
        R_world_target: (3, 3) optional target orientation of the link.
        point_m: (3,) grabbed point, in the link frame, m.
        importance: Weight among conflicting conditions of the same level (>= 0).
        level: Priority level (0 is the highest).
    """

    link: str
    p_world_target_m: ArrayLike
    R_world_target: ArrayLike | None = None
    point_m: ArrayLike = (0.0, 0.0, 0.0)
    importance: float = 1.0
    level: int = 0


@dataclass(frozen=True)
class Posture:
    """Joints follow a reference pose (the paper's "target angles").

    The error of a joint is ``pin.difference(q, q_reference)`` on its
    velocity coordinates (a rotation vector for a spherical joint, rad).

    Attributes:
        reference: ``"rest"`` (the rest pose), ``"start"`` (the start
            configuration, e.g. the previous frame) or an (nq,) configuration.
        weights: Optional per-link weights (>= 0) keyed by link name; links
            not listed weigh 1. A larger weight pulls that joint harder.
        include_root: Whether the free root also follows the reference.
        importance: Weight of the whole posture among its level (>= 0).
        level: Priority level; 1 by default, below pins and drags.
    """

    reference: str | ArrayLike = "rest"
    weights: Mapping[str, float] | None = None
    include_root: bool = False
    importance: float = 1.0
    level: int = 1


@dataclass(frozen=True)
class CenterOfMass:
    """Keep the ground projection of the whole-body centre of mass over a point or the support polygon.

    The projection is along the character's up axis.

    Attributes:
        p_world_target_m: (3,) point whose ground projection the CoM's
            projection must sit on, m. ``None``: keep the CoM's projection
            inside the support polygon of the pinned feet (the convex hull of
            the ground projections of every pinned ``foot``/``toe`` link's
            origin and of its child links' origins, at their pin targets).
        margin_m: With the support polygon: how far inside its edges the
            projection must stay, m (>= 0).
        importance: Weight among conflicting conditions of the same level (>= 0).
        level: Priority level.
    """

    p_world_target_m: ArrayLike | None = None
    margin_m: float = 0.0
    importance: float = 1.0
    level: int = 0


Condition = Pin | Drag | Posture | CenterOfMass


def condition_label(condition: Condition) -> str:
    """Short human-readable label, e.g. ``"pin LeftFoot"``."""
    if isinstance(condition, Pin):
        return f"pin {condition.link}"
    if isinstance(condition, Drag):
        return f"drag {condition.link}"
    if isinstance(condition, Posture):
        return "posture"
    return "center of mass"
