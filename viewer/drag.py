"""Drag to IK without a window: mouse moves (or gizmo targets) become posing-solver solves, pins held.

:class:`PoseDrag` turns a drag of one link into IK solves: a warm-started
:class:`~modan_usd.solvers.ik.DragSession` for a still frame, or one solve
per played frame (pins on their base-motion places, the rest of the body
pulled towards the base pose) while recording. Each pin carries its
priority level and importance (:class:`PinPriority`, editable in the Pins
panel); the drag itself is at level 0, importance 1.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PinPriority:
    """How strongly a pin holds in the drag IK.

    Attributes:
        level: Priority level (0 the highest, like the drag; a pin at level 1 gives way to the drag).
        importance: Weight among the conditions of its level (>= 0).
    """

    level: int = 0
    importance: float = 1.0


class PoseDrag:
    """A drag of one link, solved by the IK on every move, pinned links held.

    Still frame: a warm-started :class:`~modan_usd.solvers.ik.DragSession`
    from ``q0`` (pins stay where they are in ``q0``). Recording: call
    :meth:`solve_over` with each played frame's base pose instead; pins then
    hold their places in that pose and a :class:`~modan_usd.solvers.ik.Posture`
    pulls the other joints towards it, so the body follows the base motion.

    Args:
        kin: The kinematic model.
        q0: (nq,) pose at the start of the drag.
        link: The dragged link.
        pins: Pinned links (the dragged link itself is left free).
        options: IK options (default: at most 20 iterations per move).
        priorities: Level and importance per pinned link (default :class:`PinPriority`).
        orient: Also drive the link's orientation (a gizmo drag); it starts at the link's current one.
        stored: The stage's posing pins per link (:class:`~modan_usd.character.annotations.StoredPin`): such a
            link is held as its pin says (point on the link, position / orientation / both, the stored target if
            it has one) and only at the time codes of the pin's range; its level and importance are still
            ``priorities``' (the Pins panel's, written into the layer).
        time: Time code of a still-frame drag (which stage pins hold).
    """

    def __init__(
        self,
        kin: Any,
        q0: np.ndarray,
        link: str,
        pins: Iterable[str],
        options: Any = None,
        *,
        priorities: Mapping[str, PinPriority] | None = None,
        orient: bool = False,
        stored: Mapping[str, Any] | None = None,
        time: float = 0.0,
    ) -> None:
        from modan_usd.character.pinocchio_model import link_placements
        from modan_usd.solvers.ik import Drag, DragSession, IkOptions

        self.kin, self.link = kin, link
        self.pins = tuple(p for p in pins if p != link)
        self.priorities = dict(priorities or {})
        self.stored = dict(stored or {})
        self.options = options or IkOptions(max_iterations=20)
        names = [lk.name for lk in kin.character.links]
        self.index = names.index(link)
        self._data = kin.create_data()  # one Pinocchio workspace for every placement query of the drag
        T = link_placements(kin, q0, self._data)[self.index]
        self.start_m = T[:3, 3].copy()
        self.start_R = T[:3, :3].copy()
        self.orient = orient
        drag = Drag(link, p_world_target_m=self.start_m, R_world_target=self.start_R if orient else None)
        self.session = DragSession(kin, q0, [*self._pin_conditions(time), drag], self.options)
        self.q = np.asarray(q0, dtype=float).copy()
        self.report: Any = None

    def _pin_conditions(self, time: float) -> list[Any]:
        """The pins holding at ``time``: the viewer's own where the link is, the stage's as stored."""
        from modan_usd.solvers.ik import Pin

        out = []
        for p in self.pins:
            prio = self.priorities.get(p, PinPriority())
            extra = {"level": int(prio.level), "importance": float(prio.importance)}
            sp = self.stored.get(p)
            if sp is None:
                out.append(Pin(p, **extra))
            elif sp.active_at(time):
                out.append(Pin.from_stored(sp, **extra))
        return out

    def held_at(self, time: float) -> tuple[str, ...]:
        """The pinned links that hold at ``time`` (a stage pin only inside its time range)."""
        return tuple(p for p in self.pins if p not in self.stored or self.stored[p].active_at(time))

    def move(self, p_world_target_m: np.ndarray, R_world_target: np.ndarray | None = None) -> np.ndarray:
        """Still frame: move the target (and the orientation, for an ``orient`` drag); returns the new pose."""
        R = np.asarray(R_world_target, dtype=float) if (self.orient and R_world_target is not None) else None
        self.q, self.report = self.session.move(np.asarray(p_world_target_m, dtype=float), R)
        return self.q

    def solve_over(self, q_base: np.ndarray, offset_m: np.ndarray, time: float = 0.0) -> np.ndarray:
        """Recording: the pose at a played frame, the link moved by ``offset_m`` from its base place.

        Args:
            q_base: (nq,) the base motion at this frame.
            offset_m: (3,) where the mouse has moved the link relative to the grab, m.
            time: The frame's time code (which stage pins hold).

        Returns:
            (nq,) the pose with the pins at their base places and the posture towards ``q_base``.
        """
        from modan_usd.character.pinocchio_model import link_placements
        from modan_usd.solvers.ik import Drag, Posture, solve_ik

        p_base = link_placements(self.kin, q_base, self._data)[self.index, :3, 3]
        conditions = [
            *self._pin_conditions(time),
            Drag(self.link, p_world_target_m=p_base + offset_m),
            Posture(reference=np.asarray(q_base, dtype=float)),
        ]
        self.q, self.report = solve_ik(self.kin, q_base, conditions, self.options)
        return self.q
