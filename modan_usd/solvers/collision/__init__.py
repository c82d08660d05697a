"""Interference checking (paper function 4): collision shapes, distance queries, contact sets, response.

Typical use::

    scene = build_scene(kin, link_shapes(character, geometry), environment=[...])
    contacts, report = query_motion(scene, Q, threshold_m=0.01)
    constraints = contacts_to_constraints(contacts, *batch_link_frames(kin, Q))

See ``docs/collision.md``.
"""

from modan_usd.solvers.collision.contacts import ContactSet
from modan_usd.solvers.collision.ground import Ground
from modan_usd.solvers.collision.kinematics import batch_link_frames, batch_link_placements
from modan_usd.solvers.collision.link_geometry import LinkGeometry, link_shapes, segment_geometry
from modan_usd.solvers.collision.query import QueryOptions, QueryReport, contacts_at, query_motion, query_placements
from modan_usd.solvers.collision.scene import CollisionScene, EnvironmentBody, build_scene, environment_body
from modan_usd.solvers.collision.shapes import APPROXIMATIONS, CollisionShape, make_shape

__all__ = [
    "APPROXIMATIONS",
    "CollisionScene",
    "CollisionShape",
    "ContactSet",
    "EnvironmentBody",
    "Ground",
    "LinkGeometry",
    "QueryOptions",
    "QueryReport",
    "batch_link_frames",
    "batch_link_placements",
    "build_scene",
    "contacts_at",
    "environment_body",
    "link_shapes",
    "make_shape",
    "query_motion",
    "query_placements",
    "segment_geometry",
]
