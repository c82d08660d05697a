"""What a stage says about a motion besides its samples: pins, contacts and keys.

These are plain descriptions (no pxr); ``modan_usd.usd.annotations_io``
reads and writes them as ``ModanPin`` prims and ``ModanMotionAPI``
attributes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modan_usd.errors import InputError

PIN_KINDS = ("pin", "contact")
PIN_MODES = ("position", "orientation", "pose")
UNBOUNDED_TIME = 1e9


@dataclass(frozen=True, eq=False)
class StoredPin:
    """A pin or contact as stored on the stage.

    Attributes:
        name: Prim name under ``<SkelRoot>/Pins``.
        link: Name of the held link.
        kind: ``"pin"`` (bilateral, posing) or ``"contact"`` (ground contact, dynamics).
        mode: ``"position"``, ``"orientation"`` or ``"pose"``.
        point_m: Held point in the link frame, m.
        p_world_target_m: World target of the point, m, or ``None`` to hold
            the placement at the start of the range.
        R_world_target: World orientation target (3x3) or ``None``.
        importance: Weight among its level (>= 0).
        level: Priority level (0 highest).
        start_time: First time code held.
        end_time: Last time code held.
    """

    name: str
    link: str
    kind: str = "pin"
    mode: str = "pose"
    point_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p_world_target_m: np.ndarray | None = None
    R_world_target: np.ndarray | None = None
    importance: float = 1.0
    level: int = 0
    start_time: float = -UNBOUNDED_TIME
    end_time: float = UNBOUNDED_TIME

    def __post_init__(self) -> None:
        if self.kind not in PIN_KINDS:
            raise InputError(f"pin '{self.name}' has kind '{self.kind}'; valid: {', '.join(PIN_KINDS)}")
        if self.mode not in PIN_MODES:
            raise InputError(f"pin '{self.name}' has mode '{self.mode}'; valid: {', '.join(PIN_MODES)}")
        if not np.isfinite(self.importance) or self.importance < 0:
            raise InputError(f"pin '{self.name}' has importance {self.importance}; it must be >= 0")
        if self.level < 0:
            raise InputError(f"pin '{self.name}' has level {self.level}; it must be >= 0")
        if not self.start_time <= self.end_time:
            raise InputError(f"pin '{self.name}' ends ({self.end_time}) before it starts ({self.start_time})")
        for value in (self.point_m, self.p_world_target_m, self.R_world_target):
            if value is not None and not np.isfinite(np.asarray(value, dtype=float)).all():
                raise InputError(f"pin '{self.name}' has a non-finite point or target")

    def active_at(self, time: float) -> bool:
        """Whether the pin holds at a time code."""
        return self.start_time <= time <= self.end_time

    @property
    def hold(self) -> str:
        """The posing solver's name for the mode (``pose`` is ``both``)."""
        return "both" if self.mode == "pose" else self.mode


def validate_key_times(times: np.ndarray) -> np.ndarray:
    """Key times must be finite and strictly increasing.

    Raises:
        InputError: Naming the first offending pair.
    """
    times = np.asarray(times, dtype=float)
    if not np.isfinite(times).all():
        raise InputError("key times must be finite numbers")
    bad = np.flatnonzero(np.diff(times) <= 0)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"key times must be strictly increasing; {times[i]:g} is followed by {times[i + 1]:g}")
    return times
