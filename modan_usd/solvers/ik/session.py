"""Interactive drags: a sequence of small target moves, each warm-started from the last solution."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.ik.conditions import Condition, Drag, Pin
from modan_usd.solvers.ik.options import IkOptions
from modan_usd.solvers.ik.problem import Problem, finite_vector, rotation_matrix
from modan_usd.solvers.ik.report import IkReport
from modan_usd.solvers.ik.solver import IkSolver
from modan_usd.solvers.ik.tasks import FrameTask


class DragSession:
    """One :class:`Drag` moved step by step (a mouse drag), each step starting from the last pose.

    Pins default to where their links are when the session starts and stay
    there for the whole drag; ``Posture(reference="start")`` refers to the
    pose the drag started from. The compiled conditions, the Pinocchio
    workspace and the solver's buffers are made once and reused by every
    :meth:`move`, so a move costs only the iterations it needs.

    Attributes:
        q: (nq,) the current pose (the last solution); may be reset.
        report: The report of the last move (``None`` before the first).
    """

    def __init__(self, kin: KinematicModel, q0: np.ndarray, conditions: Sequence[Condition],
                 options: IkOptions | None = None) -> None:
        conditions = list(conditions)
        drags = [i for i, c in enumerate(conditions) if isinstance(c, Drag)]
        if len(drags) != 1:
            raise InputError(f"a drag session needs exactly one Drag condition; got {len(drags)}")
        self._problem = Problem(kin, q0, conditions, options, data=kin.create_data())
        self._solver = IkSolver(self._problem)
        drag = conditions[drags[0]]
        self._link = drag.link
        self._drag: FrameTask = self._problem.tasks[drags[0]]  # type: ignore[assignment]
        self._pins = [t for c, t in zip(conditions, self._problem.tasks, strict=True)
                      if isinstance(c, Pin) and c.link == drag.link]
        self.q = self._problem.q_start.copy()
        self.report: IkReport | None = None

    @property
    def start(self) -> np.ndarray:
        """(nq,) the pose the session started from (inside the joint ranges)."""
        return self._problem.q_start.copy()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start a new drag from ``q`` (default: the session's start pose) with no warm-start state.

        The pins keep the targets they were given when the session was made.
        """
        self.q = self.start if q is None else self._problem.validate_start(q)
        self._solver.forget()
        self.report = None

    def move(self, p_world_target_m: np.ndarray, R_world_target: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                                                  IkReport]:
        """Move the drag target and solve from the last pose.

        Args:
            p_world_target_m: (3,) new target of the dragged point, world frame, m.
            R_world_target: (3, 3) new target orientation (only for a drag started with one).

        Returns:
            ``(q, report)`` as :func:`~modan_usd.solvers.ik.solve_ik`.

        Raises:
            InputError: For NaN/inf or badly shaped targets, or a target that
                contradicts a pin on the same link.
        """
        p = finite_vector(p_world_target_m, 3, "drag p_world_target_m")
        R = None
        if R_world_target is not None:
            if not self._drag.orientation:
                raise InputError("this drag moves a position only; start the session with R_world_target to "
                                 "drag an orientation too")
            R = rotation_matrix(R_world_target, "drag R_world_target")
        for pin_task in self._pins:
            if (pin_task.position and np.array_equal(pin_task.point_m, self._drag.point_m)
                    and not np.allclose(pin_task.p_world_target_m, p, atol=1e-9)):
                raise InputError(f"a drag and a pin on link '{self._link}' have different targets; drag the "
                                 "link without pinning it, or pin another link")
        self._drag.set_target(p, R)
        self._solver.target_moved(self._drag)
        q, report = self._solver.run(self.q)
        self.q, self.report = q, report
        return q.copy(), report
