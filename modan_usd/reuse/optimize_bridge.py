"""The optional dynamics pass of ``--optimize``: the motion optimizer of :mod:`modan_usd.solvers.motion`, if present.

The relaxed ID/FD optimizer is built elsewhere; when it cannot be imported
(or does not offer ``optimize_motion``), :func:`optimizer_available` says
why and the commands report "not available yet" instead of failing. When it
runs, the held plants become its contact schedule (a foot plant holds the
foot's heel and ball points, a toe plant its tip and the ball points).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import ModanError
from modan_usd.reuse.plants import Plant

NOT_AVAILABLE = "the dynamics optimization is not available yet (modan_usd.solvers.motion)"


def _load() -> tuple[Any, Any, Any, Any] | str:
    try:
        from modan_usd.solvers.motion.contacts import foot_contact_points, schedule_from_intervals
        from modan_usd.solvers.motion.keyframes import Motion
        from modan_usd.solvers.motion.optimize import optimize_motion
    except Exception as exc:  # any import failure of a module still in progress means: not available
        return f"{NOT_AVAILABLE}: {type(exc).__name__}: {exc}".splitlines()[0]
    return optimize_motion, Motion, foot_contact_points, schedule_from_intervals


def optimizer_available() -> tuple[bool, str]:
    """Whether the optimizer can be used, and a one-line note."""
    loaded = _load()
    return (False, loaded) if isinstance(loaded, str) else (True, "modan_usd.solvers.motion.optimize_motion")


def _intervals(plants: list[Plant], points: list[Any], fps: float, character: Any) -> dict[str, list]:
    """Contact-point time ranges from plants.

    A foot plant holds the foot's heel and ball points, a toe plant the toe's tip and its foot's ball points.
    """
    names = {p.name for p in points}
    out: dict[str, list[tuple[float, float]]] = {}
    for plant in plants:
        span = (plant.start / fps, (plant.stop - 1) / fps)
        link = character.link(plant.link)
        foot = character.links[link.parent].name if link.role.startswith("toe") and link.parent >= 0 else plant.link
        wanted = [f"{plant.link}.tip", f"{foot}.ball_inner", f"{foot}.ball_outer"] if foot != plant.link else \
            [f"{plant.link}.{w}" for w in ("heel_inner", "heel_outer", "ball_inner", "ball_outer")]
        for name in wanted:
            if name in names:
                out.setdefault(name, []).append(span)
    return out


def optimize(kin: KinematicModel, Q: np.ndarray, fps: float, plants: list[Plant]) -> tuple[np.ndarray, str]:
    """Run the optimizer on a motion with the character's own masses, the plants as its contacts.

    Returns:
        ``(Q, message)``: the optimized motion, or the input unchanged and the reason it could not run.
    """
    loaded = _load()
    if isinstance(loaded, str):
        return Q, loaded
    optimize_motion, Motion, foot_contact_points, schedule_from_intervals = loaded
    times = np.arange(len(Q)) / fps
    try:
        points = list(foot_contact_points(kin))
        schedule = schedule_from_intervals(points, times, _intervals(plants, points, fps, kin.character))
        result = optimize_motion(kin, Motion(times, Q, np.zeros(len(Q), dtype=bool), fps), schedule)
    except (TypeError, AttributeError, ValueError, ModanError) as exc:  # an interface still changing
        return Q, f"{NOT_AVAILABLE}: {type(exc).__name__}: {exc}".splitlines()[0]
    return np.asarray(result.motion.Q), str(getattr(result, "message", "optimized"))
