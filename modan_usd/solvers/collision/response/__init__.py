"""Collision response: contacts for the optimizer, penalty forces, positional projection, root dynamics."""

from modan_usd.solvers.collision.response.constraints import (
    ContactConstraints,
    contacts_to_constraints,
    friction_pyramid,
)
from modan_usd.solvers.collision.response.dynamics import ResponseReport, simulate_contact_response
from modan_usd.solvers.collision.response.jacobians import generalized_forces, point_jacobians
from modan_usd.solvers.collision.response.penalty import penalty_forces, stiffness_for
from modan_usd.solvers.collision.response.projection import (
    ProjectionReport,
    penetrations,
    project_configuration,
    project_motion,
)

__all__ = [
    "ContactConstraints",
    "ProjectionReport",
    "ResponseReport",
    "contacts_to_constraints",
    "friction_pyramid",
    "generalized_forces",
    "penalty_forces",
    "penetrations",
    "point_jacobians",
    "project_configuration",
    "project_motion",
    "simulate_contact_response",
    "stiffness_for",
]
