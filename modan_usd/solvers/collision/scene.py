"""The collision scene: a character's link shapes, the ground, environment bodies and the pairs to check.

A scene is an immutable description prepared once; queries and responses
are functions of (scene, configurations). Body indices of a contact set:
links ``0..n-1``, the ground ``n``, environment body ``k`` at ``n + 1 + k``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.collision.ground import Ground
from modan_usd.solvers.collision.kinematics import batch_link_frames
from modan_usd.solvers.collision.link_geometry import link_shapes as make_link_shapes
from modan_usd.solvers.collision.narrowphase import NarrowPhase, transform
from modan_usd.solvers.collision.pairs import candidate_pairs, names_of
from modan_usd.solvers.collision.shapes import CollisionShape, make_shape

GROUND_NAME = "ground"


@dataclass(frozen=True, eq=False)
class EnvironmentBody:
    """A static body of the environment (a USD mesh prim the user named).

    Attributes:
        name: Its name in reports (the prim path).
        shape: Its collision shape in the body frame.
        T_world_body: 4x4 placement in the world, m.
    """

    name: str
    shape: CollisionShape
    T_world_body: np.ndarray = field(default_factory=lambda: np.eye(4))

    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of its world axis-aligned box, m."""
        v = self.shape.vertices @ self.T_world_body[:3, :3].T + self.T_world_body[:3, 3]
        return v.min(0), v.max(0)


def environment_body(name: str, points_world_m: np.ndarray, faces: np.ndarray | None,
                     approximation: str = "none") -> EnvironmentBody:
    """An environment body from world-space points (m) and triangles."""
    return EnvironmentBody(name, make_shape(points_world_m, faces, approximation, name))


@dataclass(frozen=True, eq=False)
class CollisionScene:
    """Everything a query needs that does not change from frame to frame.

    Attributes:
        kin: The character's kinematic model.
        link_shapes: One shape per link (``None``: not checked).
        environment: Static environment bodies.
        ground: The ground plane, or None.
        self_pairs: (P, 2) link index pairs checked against each other.
        ignored: Link-name pairs that are not checked (besides adjacent ones).
    """

    kin: KinematicModel
    link_shapes: tuple[CollisionShape | None, ...]
    environment: tuple[EnvironmentBody, ...] = ()
    ground: Ground | None = None
    self_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    ignored: tuple[tuple[str, str], ...] = ()

    @property
    def n_links(self) -> int:
        """Number of links."""
        return len(self.link_shapes)

    @property
    def ground_index(self) -> int:
        """Body index of the ground."""
        return self.n_links

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names indexed by contact-set body indices."""
        return self.kin.character.link_names + (GROUND_NAME,) + tuple(e.name for e in self.environment)


def rest_contacts(kin: KinematicModel, shapes: Sequence[CollisionShape | None], pairs: np.ndarray,
                  clearance_m: float = 0.0) -> list[tuple[int, int]]:
    """Pairs whose shapes touch or overlap (distance <= ``clearance_m``) in the rest pose."""
    R, p = batch_link_frames(kin, kin.neutral())
    narrow = NarrowPhase(max(clearance_m, 1e-9), places="closest")
    touching = []
    for i, j in pairs:
        a, b = shapes[int(i)], shapes[int(j)]
        if narrow.pair(a, transform(R[0, i], p[0, i]), b, transform(R[0, j], p[0, j])):
            touching.append((int(i), int(j)))
    return touching


def build_scene(kin: KinematicModel, link_shapes: Sequence[CollisionShape | None] | None = None, *,
                environment: Iterable[EnvironmentBody] = (), ground: bool | Ground = True,
                self_collision: bool = True, ignore: Iterable[tuple[str, str]] = (),
                ignore_rest_contacts: bool = True) -> CollisionScene:
    """Prepare a collision scene.

    Args:
        kin: The character's kinematic model.
        link_shapes: Per-link shapes (default: convex hulls of the segment capsules).
        environment: Static bodies.
        ground: True for the character's ground (up axis, ``ground_height_m``),
            False for none, or an explicit :class:`Ground`.
        self_collision: Check link pairs against each other.
        ignore: Link-name pairs never checked.
        ignore_rest_contacts: Also ignore pairs already touching in the rest pose.

    Returns:
        The scene.
    """
    character = kin.character
    shapes = make_link_shapes(character) if link_shapes is None else tuple(link_shapes)
    if len(shapes) != len(character.links):
        raise InputError(f"got {len(shapes)} link shapes for {len(character.links)} links")
    ignore = list(ignore)
    pairs = candidate_pairs(character, shapes, ignore) if self_collision else np.zeros((0, 2), dtype=np.int64)
    if self_collision and ignore_rest_contacts and len(pairs):
        touching = set(rest_contacts(kin, shapes, pairs))
        ignore += names_of(character, sorted(touching))
        pairs = np.array([pq for pq in pairs.tolist() if tuple(pq) not in touching], dtype=np.int64).reshape(-1, 2)
    if ground is True:
        plane = Ground(np.asarray(character.up_vector, dtype=float), float(character.environment.ground_height_m))
    else:
        plane = ground or None
    names = [e.name for e in environment]
    if len(set(names)) != len(names):
        raise InputError(f"environment bodies must have distinct names; got {', '.join(names)}")
    return CollisionScene(kin, shapes, tuple(environment), plane, pairs, tuple(ignore))
