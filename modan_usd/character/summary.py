"""A character's key numbers: DOF, mass, height, centre of mass (what ``modan info`` shows)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from modan_usd.character.geometry import segment_end_m
from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import build_model, link_placements


def rest_points_world_m(character: Character) -> np.ndarray:
    """Joint origins and segment ends at rest, world frame, (2n, 3) m."""
    kin = build_model(character)
    T = link_placements(kin, kin.neutral())
    ends = np.stack([segment_end_m(character, i) for i in range(len(character.links))])
    far = np.einsum("nij,nj->ni", T[:, :3, :3], ends) + T[:, :3, 3]
    return np.vstack([T[:, :3, 3], far])


def height_m(character: Character) -> float:
    """Extent of the rest pose along the up axis (joints and segment ends), m."""
    up = rest_points_world_m(character) @ character.up_vector
    return float(up.max() - min(up.min(), character.environment.ground_height_m))


def summarize(character: Character) -> dict[str, Any]:
    """Key numbers of a character, JSON-ready."""
    kin = build_model(character)
    data = kin.create_data()
    com = pin.centerOfMass(kin.model, data, kin.neutral())
    return {
        "name": character.name,
        "preset": character.preset,
        "dof": character.dof,
        "links": len(character.links),
        "total_mass_kg": round(character.total_mass_kg, 6),
        "height_m": round(height_m(character), 6),
        "center_of_mass_m": [round(float(c), 6) for c in com],
        "up_axis": character.up_axis,
        "joint_types": {t: sum(link.joint_type == t for link in character.links)
                        for t in ("free", "spherical", "revolute", "fixed")},
        "link_names": list(character.link_names),
    }
