"""Segment meshes of a character, made with trimesh from its links.

Each link gets a capsule from its joint towards its children (the mean of
their offsets), or, for an end link, towards twice its centre of mass. The
radius follows from the link's mass and length as a cylinder of body density
(1000 kg/m^3), clamped to a sensible fraction of the length.
"""

from __future__ import annotations

import numpy as np
import trimesh

from modan_usd.character.model import Character

BODY_DENSITY_KG_M3 = 1000.0


def _align_z_to(direction: np.ndarray) -> np.ndarray:
    """Rotation matrix taking +Z onto ``direction``."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def segment_end_m(character: Character, index: int) -> np.ndarray:
    """The far end of a link's segment in its joint frame, m."""
    kids = character.children(index)
    if kids:
        return np.mean([character.links[k].T_parent_joint[:3, 3] for k in kids], axis=0)
    return 2.0 * np.asarray(character.links[index].com_m)


def segment_meshes(character: Character, *, sections: int = 12) -> list[trimesh.Trimesh]:
    """One watertight capsule per link, in that link's joint frame (m).

    Args:
        character: The character.
        sections: Capsule resolution around its axis.

    Returns:
        Meshes in link order.
    """
    meshes = []
    for i, link in enumerate(character.links):
        end = segment_end_m(character, i)
        length = float(np.linalg.norm(end))
        if length < 1e-6:
            end, length = np.array([0.0, 0.01, 0.0]), 0.01
        radius = np.sqrt(link.mass_kg / (BODY_DENSITY_KG_M3 * np.pi * length))
        radius = float(np.clip(radius, 0.08 * length, 0.6 * length))
        capsule = trimesh.creation.capsule(height=max(length - 2 * radius, 1e-4), radius=radius,
                                           count=[sections, sections])
        T = np.eye(4)
        T[:3, :3] = _align_z_to(end)
        T[:3, 3] = 0.5 * end  # trimesh's capsule is centred on the origin
        capsule.apply_transform(T)
        meshes.append(capsule)
    return meshes
