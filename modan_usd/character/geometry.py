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


def _sole_segment(character: Character, index: int, T_world_link: np.ndarray,
                  end_link: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """A foot or toe capsule lying on the ground at rest, from heel (or ball) to the segment end.

    Returns ``(start, end, radius)`` in the link frame, or ``None`` when the
    segment has no horizontal extent (then the default capsule is used).
    """
    up = character.up_vector
    ground = character.environment.ground_height_m
    origin = T_world_link[:3, 3]
    far = T_world_link[:3, :3] @ end_link + origin
    reach = (far - origin) - ((far - origin) @ up) * up
    if np.linalg.norm(reach) < 1e-4:
        return None
    height = float(origin @ up - ground)
    radius = float(min(radius, 0.45 * height)) if height > 1e-4 else radius
    start = origin - (origin @ up - ground - radius) * up
    if character.links[index].role.startswith("foot"):
        start = start - 0.4 * reach  # the heel lies behind the ankle
    stop = far - (far @ up - ground - radius) * up
    to_link = np.linalg.inv(T_world_link)
    return (to_link[:3, :3] @ start + to_link[:3, 3], to_link[:3, :3] @ stop + to_link[:3, 3], radius)


def _capsule(start: np.ndarray, end: np.ndarray, radius: float, sections: int) -> trimesh.Trimesh:
    axis = end - start
    length = float(np.linalg.norm(axis))
    capsule = trimesh.creation.capsule(height=max(length - 2 * radius, 1e-4), radius=radius,
                                       count=[sections, sections])
    T = np.eye(4)
    T[:3, :3] = _align_z_to(axis)
    T[:3, 3] = 0.5 * (start + end)  # trimesh's capsule is centred on the origin
    capsule.apply_transform(T)
    return capsule


def segment_meshes(character: Character, *, sections: int = 12) -> list[trimesh.Trimesh]:
    """One watertight capsule per link, in that link's joint frame (m).

    Foot and toe links (by role) lie on the ground at rest, from the heel to
    the toes, so a standing character touches the ground without sinking.

    Args:
        character: The character.
        sections: Capsule resolution around its axis.

    Returns:
        Meshes in link order.
    """
    from modan_usd.character.pinocchio_model import build_model, link_placements

    kin = build_model(character)
    T_rest = link_placements(kin, kin.neutral())
    meshes = []
    for i, link in enumerate(character.links):
        end = segment_end_m(character, i)
        length = float(np.linalg.norm(end))
        if length < 1e-6:
            end, length = np.array([0.0, 0.01, 0.0]), 0.01
        radius = np.sqrt(link.mass_kg / (BODY_DENSITY_KG_M3 * np.pi * length))
        radius = float(np.clip(radius, 0.08 * length, 0.6 * length))
        sole = None
        if link.role.startswith(("foot", "toe")):
            sole = _sole_segment(character, i, T_rest[i], end, radius)
        if sole is not None:
            meshes.append(_capsule(*sole[:2], sole[2], sections))
        else:
            meshes.append(_capsule(np.zeros(3), end, radius, sections))
    return meshes
