"""Positional response: move penetrating points out along their normals with a small change of q.

Until the posing solver takes contacts as conditions, this is the hard
response of a configuration: query the contacts at ``q``; for every point
with depth ``d > 0`` ask the point to move by ``d`` along the normal out of
the obstacle (for a link-link pair, the two points apart); stack those rows
``s_k^T J_k`` from Pinocchio's frame Jacobians and solve the weighted damped
least squares

    dq = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 e,

with ``W`` the links' stiffness weights (locked links get no motion), then
``q <- integrate(q, dq)``; repeat until the deepest point is within the
tolerance. A hand pushed into a wall is held at its surface; a body pushed
into the ground is lifted onto it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modan_usd.errors import InputError
from modan_usd.solvers.collision.contacts import ContactSet
from modan_usd.solvers.collision.kinematics import check_configurations
from modan_usd.solvers.collision.query import QueryOptions, contacts_at
from modan_usd.solvers.collision.response.jacobians import point_jacobians
from modan_usd.solvers.collision.scene import CollisionScene

ALL_POINTS = QueryOptions()
FEW_POINTS = QueryOptions(max_points_per_pair=4)  # fewer support rows keep the least-squares system small


@dataclass(frozen=True)
class ProjectionReport:
    """How one projection ended.

    Attributes:
        status: ``clear`` (nothing penetrated), ``resolved`` or ``iteration_limit``.
        iterations: Linearized steps taken.
        depth_before_m: Deepest penetration at the start, m.
        depth_after_m: Deepest penetration at the end, m.
    """

    status: str
    iterations: int
    depth_before_m: float
    depth_after_m: float


def inverse_weights(scene: CollisionScene, locked_links: Iterable[str] = ()) -> np.ndarray:
    """(nv,) inverse joint-space weights: 1 / stiffness weight per DOF, 0 for locked links."""
    kin = scene.kin
    w_inv = np.ones(kin.nv)
    locked = set(locked_links)
    for name in locked:
        kin.character.index(name)  # raises with the list of links
    for i, link in enumerate(kin.character.links):
        if kin.idx_v[i] < 0:
            continue
        iv, dof = int(kin.idx_v[i]), link.dof
        w_inv[iv:iv + dof] = 0.0 if link.name in locked else 1.0 / max(link.stiffness_weight, 1e-9)
    return w_inv


def penetrations(scene: CollisionScene, q: np.ndarray, tolerance_m: float,
                 options: QueryOptions = ALL_POINTS) -> ContactSet:
    """The contact rows of ``q`` that penetrate (negative distance)."""
    contacts = contacts_at(scene, q, tolerance_m, options)
    return contacts.select(contacts.distance < 0.0)


def project_configuration(scene: CollisionScene, q: np.ndarray, *, tolerance_m: float = 1e-4,
                          damping: float = 1e-3, max_iterations: int = 30, locked_links: Iterable[str] = (),
                          options: QueryOptions = FEW_POINTS,
                          data: pin.Data | None = None) -> tuple[np.ndarray, ProjectionReport]:
    """Remove the penetrations of one configuration with a small correction.

    Args:
        scene: The collision scene.
        q: (nq,) configuration.
        tolerance_m: Penetration accepted at the end, m (> 0).
        damping: Damping lambda of the least squares, m.
        max_iterations: Most linearized steps.
        locked_links: Links whose joints must not move (e.g. ``("Hips",)`` keeps the root).
        options: Query options (fewer support points per pair keep the system small).
        data: Optional Pinocchio workspace.

    Returns:
        The corrected configuration and a report.
    """
    if not tolerance_m > 0:
        raise InputError(f"tolerance {tolerance_m} must be > 0")
    kin = scene.kin
    q = check_configurations(kin, q)[0].copy()
    data = kin.create_data() if data is None else data
    w_inv = inverse_weights(scene, locked_links)
    n = scene.n_links
    pen = penetrations(scene, q, tolerance_m, options)
    before = float(pen.depth.max(initial=0.0))
    depth = before
    it = 0
    while depth > tolerance_m and it < max_iterations:
        it += 1
        s = -pen.normal  # move A away from B
        J = np.einsum("ki,kin->kn", s, point_jacobians(kin, q, pen.body_a, pen.point_a, data))
        link_b = pen.body_b < n
        if link_b.any():
            Jb = point_jacobians(kin, q, pen.body_b[link_b], pen.point_b[link_b], data)
            J[link_b] -= np.einsum("ki,kin->kn", s[link_b], Jb)
        e = pen.depth + 0.5 * tolerance_m
        JW = J * w_inv
        dq = JW.T @ np.linalg.solve(JW @ J.T + damping**2 * np.eye(len(e)), e)
        q = pin.integrate(kin.model, q, dq)
        pen = penetrations(scene, q, tolerance_m, options)
        depth = float(pen.depth.max(initial=0.0))
    status = "clear" if before <= tolerance_m else ("resolved" if depth <= tolerance_m else "iteration_limit")
    return q, ProjectionReport(status, it, before, depth)


def project_motion(scene: CollisionScene, Q: np.ndarray, *, carry: float = 0.8,
                   **kwargs: object) -> tuple[np.ndarray, list[ProjectionReport]]:
    """Apply :func:`project_configuration` frame by frame, carrying the correction forward.

    Each frame starts from its input configuration plus ``carry`` times the
    previous frame's correction (a tangent vector, ``pin.difference``), so a
    hand held at a wall stays held while the input keeps pushing, penetrations
    stay shallow (their normals stay meaningful even for thin triangle
    meshes), and once the contact is gone the motion returns to the input by
    a factor ``carry`` per frame.

    Args:
        scene: The collision scene.
        Q: (F, nq) configurations.
        carry: Fraction of the previous correction applied before projecting, 0..1.
        **kwargs: Options of :func:`project_configuration`.

    Returns:
        (F, nq) corrected configurations and one report per frame.
    """
    if not 0.0 <= carry <= 1.0:
        raise InputError(f"carry {carry} must be between 0 and 1")
    kin = scene.kin
    Q = check_configurations(kin, Q)
    data = kin.create_data()
    out, reports = np.empty_like(Q), []
    correction = np.zeros(kin.nv)
    for f, q in enumerate(Q):
        start = pin.integrate(kin.model, q, carry * correction) if carry > 0 else q
        out[f], report = project_configuration(scene, start, data=data, **kwargs)
        correction = pin.difference(kin.model, q, out[f])
        reports.append(report)
    return out, reports
