"""How well a motion keeps its contacts: foot skating, floating and sinking during plants, ground penetration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.reuse.kinematics import link_positions
from modan_usd.reuse.plants import Plant
from modan_usd.reuse.ranges import range_excess_rad

SKATE_M_PER_M_LEG = 0.002 / 0.85
PENETRATION_M = 0.002


@dataclass(frozen=True)
class ContactMetrics:
    """Contact quality of a motion.

    Attributes:
        max_skate_m: Largest horizontal move of a planted link between two planted frames, m
            (beyond the move of its target, for a plant that follows a path).
        max_plant_error_m: Largest distance of a planted link from its plant target, m.
        max_penetration_m: Largest depth of a foot link below its planted height on any frame, m.
        range_excess_rad: Largest joint-range violation, rad.
        planted_frames: Link-frames held.
    """

    max_skate_m: float
    max_plant_error_m: float
    max_penetration_m: float
    range_excess_rad: float
    planted_frames: int

    def holds(self, leg_length_m: float) -> bool:
        """Whether the contacts hold.

        Skating within 2 mm per frame scaled to the leg length (2 mm for a
        0.85 m leg), no penetration beyond 2 mm, every joint in its range.
        """
        return (self.max_skate_m <= SKATE_M_PER_M_LEG * leg_length_m and self.max_penetration_m <= PENETRATION_M
                and self.range_excess_rad <= 1e-6)


def contact_metrics(kin: KinematicModel, Q: np.ndarray, plants: list[Plant] | tuple[Plant, ...],
                    clearance_m: dict[str, float]) -> ContactMetrics:
    """Measure a motion against its plants and its foot links' planted heights.

    Args:
        kin: The character's model.
        Q: (F, nq) motion.
        plants: The plants that should hold.
        clearance_m: Foot link -> the height it should not go below, m.

    Returns:
        The metrics.
    """
    ch = kin.character
    up = ch.up_vector
    names = sorted({p.link for p in plants} | set(clearance_m))
    P = link_positions(kin, Q, [ch.index(n) for n in names]) if names else np.zeros((len(Q), 0, 3))
    column = {n: k for k, n in enumerate(names)}
    skate = error = 0.0
    frames = 0
    for plant in plants:
        X = P[plant.start:plant.stop, column[plant.link]]
        target = np.array([plant.target(f) for f in range(plant.start, plant.stop)])
        frames += len(X)
        error = max(error, float(np.linalg.norm(X - target, axis=1).max()))
        step = np.diff(X - target, axis=0)  # sliding beyond what the plant itself does (nothing, or its input path)
        step -= np.outer(step @ up, up)
        if len(step):
            skate = max(skate, float(np.linalg.norm(step, axis=1).max()))
    depth = 0.0
    for name, h in clearance_m.items():
        depth = max(depth, float((h - P[:, column[name]] @ up).max()))
    return ContactMetrics(skate, error, max(0.0, depth), range_excess_rad(kin, Q), frames)
