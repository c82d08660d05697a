"""Contacts as the motion optimizer consumes them: points on links, normals, friction, a schedule.

The dynamics optimizer (``modan_usd.solvers.motion``) explains the root's
generalized force with contact forces inside friction cones. This module
turns a :class:`~modan_usd.solvers.collision.contacts.ContactSet` into
exactly that input: for every contact point, the link it lies on, the point
in the link's joint frame (so a Pinocchio frame Jacobian can be formed at
it), the world normal pointing *into the link* (the direction of the force
the obstacle exerts on it), the signed distance and the friction
coefficient; plus a per-frame, per-link contact schedule and the edge
vectors of a pyramid approximation of each friction cone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.solvers.collision.contacts import ContactSet


@dataclass(frozen=True, eq=False)
class ContactConstraints:
    """Contact points of a motion, one row per point acting on one link (SI units).

    Attributes:
        n_frames: Frames of the motion.
        n_links: Links of the character.
        body_names: Names of all bodies (links, ``ground``, environment).
        frame: (K,) frame index.
        link: (K,) link the point lies on.
        other: (K,) body index of what it touches.
        point_link_m: (K, 3) the point in the link's joint frame, m.
        point_world_m: (K, 3) the point in the world, m.
        normal_world: (K, 3) unit normal from the obstacle into the link.
        distance_m: (K,) signed distance (negative: penetration), m.
        friction: (K,) Coulomb friction coefficient.
    """

    n_frames: int
    n_links: int
    body_names: tuple[str, ...]
    frame: np.ndarray
    link: np.ndarray
    other: np.ndarray
    point_link_m: np.ndarray
    point_world_m: np.ndarray
    normal_world: np.ndarray
    distance_m: np.ndarray
    friction: np.ndarray

    def __len__(self) -> int:
        return int(self.frame.size)

    def at_frame(self, f: int) -> ContactConstraints:
        """The rows of frame ``f``."""
        lo, hi = np.searchsorted(self.frame, [f, f + 1])
        s = slice(int(lo), int(hi))
        return ContactConstraints(self.n_frames, self.n_links, self.body_names, self.frame[s], self.link[s],
                                  self.other[s], self.point_link_m[s], self.point_world_m[s], self.normal_world[s],
                                  self.distance_m[s], self.friction[s])

    def schedule(self, max_distance_m: float = 0.0) -> np.ndarray:
        """(n_frames, n_links) True where a link has a point within ``max_distance_m`` (touching or closer)."""
        out = np.zeros((self.n_frames, self.n_links), dtype=bool)
        close = self.distance_m <= max_distance_m
        out[self.frame[close], self.link[close]] = True
        return out


def contacts_to_constraints(contacts: ContactSet, R: np.ndarray, p: np.ndarray, *, friction: float = 0.8,
                            include_self: bool = False, max_distance_m: float = np.inf) -> ContactConstraints:
    """Turn a contact set into optimizer contacts.

    Args:
        contacts: The contact set of a query.
        R: (F, n, 3, 3) link rotations of the queried frames.
        p: (F, n, 3) link positions, m.
        friction: Coulomb coefficient (``Environment.static_friction``).
        include_self: Also emit link-link contacts (two rows, one per link,
            with opposite normals); by default only the environment and the
            ground push on the character.
        max_distance_m: Drop points farther than this, m.

    Returns:
        The constraints, sorted by frame.
    """
    n_links = R.shape[1]
    keep = contacts.distance <= max_distance_m
    external = keep & (contacts.body_b >= n_links)
    rows = [(contacts.frame[external], contacts.body_a[external], contacts.body_b[external],
             contacts.point_a[external], -contacts.normal[external], contacts.distance[external])]
    if include_self:
        internal = keep & (contacts.body_b < n_links)
        sel = (contacts.frame[internal], contacts.body_a[internal], contacts.body_b[internal],
               contacts.point_a[internal], contacts.point_b[internal], contacts.normal[internal],
               contacts.distance[internal])
        f, a, b, pa, pb, n, d = sel
        rows.append((f, a, b, pa, -n, d))
        rows.append((f, b, a, pb, n, d))
    frame, link, other, point, normal, distance = (np.concatenate(parts) for parts in zip(*rows, strict=True))
    order = np.argsort(frame, kind="stable")
    frame, link, other, point, normal, distance = (x[order] for x in (frame, link, other, point, normal, distance))
    local = np.einsum("kji,kj->ki", R[frame, link], point - p[frame, link])
    return ContactConstraints(contacts.n_frames, n_links, contacts.body_names, frame, link, other, local, point,
                              normal, distance, np.full(frame.size, float(friction)))


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents per (K, 3) unit normal, forming right-handed frames."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(normals, t1)


def friction_pyramid(normals: np.ndarray, friction: np.ndarray | float, edges: int = 4) -> np.ndarray:
    """Edge vectors of an inscribed friction pyramid per contact.

    A force inside the pyramid is a non-negative combination of its edges, so
    finding contact forces becomes a non-negative least-squares problem.

    Args:
        normals: (K, 3) unit normals (into the link).
        friction: Coulomb coefficient(s), scalar or (K,).
        edges: Number of pyramid edges (>= 3).

    Returns:
        (K, edges, 3) edge vectors ``n + mu (cos a t1 + sin a t2)``: the edges lie
        on the cone, so the pyramid is inscribed in it.
    """
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    mu = np.broadcast_to(np.asarray(friction, dtype=float), (normals.shape[0],))
    t1, t2 = tangent_basis(normals)
    angle = 2 * np.pi * np.arange(edges) / edges
    tangential = np.cos(angle)[None, :, None] * t1[:, None] + np.sin(angle)[None, :, None] * t2[:, None]
    return normals[:, None] + mu[:, None, None] * tangential
