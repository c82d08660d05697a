"""Geometry bound to links, and the links' collision shapes made from it (paper 4.1, preprocessing).

A link's geometry comes from the builder's segment capsules, from meshes
rigidly bound to its joint, or from a skinned mesh split by dominant joint
(each vertex goes to the joint with the largest skinning weight; a triangle
goes with its vertices when all three share that joint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from modan_usd.character.geometry import segment_meshes
from modan_usd.character.model import Character
from modan_usd.errors import InputError, unknown_name
from modan_usd.solvers.collision.shapes import APPROXIMATIONS, CollisionShape, make_shape


@dataclass(frozen=True, eq=False)
class LinkGeometry:
    """Points (and triangles) of one link in its joint frame, m.

    Attributes:
        points: (N, 3) points in the link's joint frame, m.
        faces: (M, 3) triangles over ``points`` (may be empty: points only).
        approximation: ``convexHull`` or ``none``.
        sources: Where the geometry came from (prim paths), for messages.
    """

    points: np.ndarray
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    approximation: str = "convexHull"
    sources: tuple[str, ...] = ()


def segment_geometry(character: Character, *, sections: int = 12) -> list[LinkGeometry]:
    """The builder's segment capsules (one per link) as link geometry."""
    return [LinkGeometry(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64), "convexHull",
                         (f"segment capsule of {link.name}",))
            for link, m in zip(character.links, segment_meshes(character, sections=sections), strict=True)]


def dominant_joints(joint_indices: np.ndarray, joint_weights: np.ndarray) -> np.ndarray:
    """Per vertex, the joint with the largest skinning weight.

    Args:
        joint_indices: (N, k) joint indices per vertex.
        joint_weights: (N, k) weights.

    Returns:
        (N,) joint index.
    """
    joint_indices = np.atleast_2d(joint_indices)
    best = np.argmax(np.atleast_2d(joint_weights), axis=1)
    return joint_indices[np.arange(len(joint_indices)), best]


def split_by_dominant_joint(points_m: np.ndarray, faces: np.ndarray, dominant: np.ndarray,
                            T_space_link: np.ndarray, source: str) -> dict[int, LinkGeometry]:
    """Split a skinned mesh into per-link geometry.

    Args:
        points_m: (N, 3) points in the common (bind) space, m.
        faces: (M, 3) triangles (may be empty).
        dominant: (N,) link index of each point.
        T_space_link: (n_links, 4, 4) each link's joint frame in that space
            at bind time (translations in m).
        source: Prim path for messages.

    Returns:
        ``{link index: LinkGeometry}`` with points in each link's joint frame;
        a triangle is kept when all its vertices go to the same link.
    """
    points_m = np.asarray(points_m, dtype=float)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    out: dict[int, LinkGeometry] = {}
    for link in np.unique(dominant):
        mask = dominant == link
        T_link_space = np.linalg.inv(T_space_link[int(link)])
        local = points_m[mask] @ T_link_space[:3, :3].T + T_link_space[:3, 3]
        remap = -np.ones(len(points_m), dtype=np.int64)
        remap[mask] = np.arange(int(mask.sum()))
        kept = faces[(dominant[faces] == link).all(axis=1)] if faces.size else faces
        out[int(link)] = LinkGeometry(local, remap[kept], "convexHull", (source,))
    return out


def merge_geometry(parts: Sequence[LinkGeometry]) -> LinkGeometry:
    """One link's geometry from several meshes; any ``none`` part makes the link a triangle mesh."""
    points, faces, offset = [], [], 0
    for part in parts:
        points.append(part.points)
        faces.append(np.asarray(part.faces, dtype=np.int64).reshape(-1, 3) + offset)
        offset += len(part.points)
    approximation = "none" if any(p.approximation == "none" for p in parts) else "convexHull"
    sources = tuple(s for p in parts for s in p.sources)
    return LinkGeometry(np.concatenate(points), np.concatenate(faces), approximation, sources)


def link_shapes(character: Character, geometry: Sequence[LinkGeometry | None] | None = None, *,
                approximations: Mapping[str, str] | None = None) -> tuple[CollisionShape | None, ...]:
    """Prepare one collision shape per link (``None`` where a link has no geometry).

    Args:
        character: The character.
        geometry: Per-link geometry in link order (default: the segment capsules).
        approximations: Per-link overrides, link name -> ``convexHull`` or
            ``none`` (the links the user marks as non-convex).

    Returns:
        Shapes in link order.

    Raises:
        InputError: For unknown link names, bad meshes (named by their
            source prim), or a ``none`` link without triangles.
    """
    geometry = segment_geometry(character) if geometry is None else list(geometry)
    if len(geometry) != len(character.links):
        raise InputError(f"got geometry for {len(geometry)} links; the character has {len(character.links)}")
    overrides = dict(approximations or {})
    for name, value in overrides.items():
        if name not in character.link_names:
            raise unknown_name("link", name, character.link_names)
        if value not in APPROXIMATIONS:
            raise InputError(f"approximation '{value}' for link '{name}' is not supported; "
                             f"valid: {', '.join(APPROXIMATIONS)}")
    shapes: list[CollisionShape | None] = []
    for link, geo in zip(character.links, geometry, strict=True):
        if geo is None:
            shapes.append(None)
            continue
        approximation = overrides.get(link.name, geo.approximation)
        where = ", ".join(geo.sources) if geo.sources else link.name
        if approximation == "none" and len(geo.faces) == 0:
            raise InputError(f"link '{link.name}' is marked 'none' (triangle mesh) but its geometry ({where}) "
                             "has no triangles of its own; use 'convexHull'")
        shapes.append(make_shape(geo.points, geo.faces, approximation, where))
    return tuple(shapes)
