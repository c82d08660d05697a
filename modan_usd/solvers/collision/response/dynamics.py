"""Dynamic response: the root falls and is stopped by contact impulses while the joints follow the motion.

The joints are prescribed by the input motion; the free root obeys the
Newton-Euler rows of ``M(q) a + b(q, v) = J_c^T f``:

    M_rr a_r = -b_r - M_rj a_j + J_c,r^T f          (Pinocchio CRBA and RNEA)

Each substep ``h``: the unconstrained root velocity ``v_r*`` from gravity and
the joints' motion; then contact impulses inside friction pyramids (edges
``e = n + mu t``, see :func:`~.constraints.friction_pyramid`) such that no
contact point approaches faster than its gap allows,
``e . v+ >= -d / h`` (speculative contacts: no tunnelling), or, for a
penetrating point, ``e . v+ >= erp * depth / h``. With impulse weights
``beta >= 0`` on the edges this is the convex relaxation of the frictional
contact problem (Anitescu and Potra), solved as a non-negative least-squares
problem with ``scipy.optimize.nnls``. Positions are integrated on the
configuration manifold (``pin.integrate``); any residual penetration above
the tolerance is removed by :func:`~.projection.project_configuration` on the
root alone. A dropped character lands and comes to rest on its support
points with penetration at most the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import nnls

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.collision.kinematics import check_configurations
from modan_usd.solvers.collision.query import QueryOptions, contacts_at
from modan_usd.solvers.collision.response.constraints import friction_pyramid
from modan_usd.solvers.collision.response.jacobians import point_jacobians
from modan_usd.solvers.collision.response.projection import penetrations, project_configuration
from modan_usd.solvers.collision.scene import CollisionScene


@dataclass(frozen=True)
class ResponseReport:
    """How a dynamic response ran.

    Attributes:
        status: ``settled`` (root at rest at the end) or ``moving``.
        depth_m: (F,) deepest penetration per output frame, m.
        contact_points: (F,) contact points in the last substep of each frame.
        impulse_ns: (F,) magnitude of the total contact impulse over each frame, N s.
        final_speed_mps: Root speed at the end, m/s.
    """

    status: str
    depth_m: np.ndarray
    contact_points: np.ndarray
    impulse_ns: np.ndarray
    final_speed_mps: float


def _mass_blocks(kin: KinematicModel, data: pin.Data, q: np.ndarray,
                 v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mass matrix (symmetrized: CRBA fills the upper triangle) and nonlinear effects (gravity included)."""
    M = pin.crba(kin.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return M, pin.nonLinearEffects(kin.model, data, q, v)


def contact_impulse(G: np.ndarray, Jv: np.ndarray, target: np.ndarray, normals: np.ndarray, friction: float,
                    M_rr_inv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root velocity change and contact impulses that satisfy the velocity targets.

    Args:
        G: (K, 3, 6) root columns of the contact point Jacobians.
        Jv: (K, 3) predicted contact point velocities, m/s.
        target: (K,) smallest allowed normal velocity, m/s.
        normals: (K, 3) normals into the link.
        friction: Coulomb coefficient.
        M_rr_inv: (6, 6) inverse of the root block of the mass matrix.

    Returns:
        ``(dv_root (6,), impulses (K, 3))`` in N s.
    """
    edges = friction_pyramid(normals, friction)  # (K, E, 3)
    A_e = np.einsum("kei,kij->kej", edges, G).reshape(-1, 6)  # (K E, 6)
    c = np.einsum("kei,ki->ke", edges, Jv).reshape(-1)
    g = c - np.repeat(target, edges.shape[1])
    L_half = np.linalg.cholesky(M_rr_inv)
    B = A_e @ L_half  # A = B B^T
    eps = 1e-9 * max(float(np.einsum("ij,ij->", B, B)) / len(g), 1e-12)
    M_ls = np.vstack([B.T, np.sqrt(eps) * np.eye(len(g))])
    rhs = np.concatenate([np.zeros(6), -g / np.sqrt(eps)])
    beta, _ = nnls(M_ls, rhs, maxiter=50 * len(g))
    impulses = (beta.reshape(edges.shape[:2])[..., None] * edges).sum(1)
    return M_rr_inv @ (A_e.T @ beta), impulses


def simulate_contact_response(scene: CollisionScene, Q: np.ndarray, dt_s: float, *, substeps: int = 8,
                              v0_root: np.ndarray | None = None, friction: float | None = None,
                              tolerance_m: float = 5e-4, speculative_m: float = 0.02, erp: float = 0.2,
                              max_points: int = 4, settle_speed_mps: float = 0.02) -> tuple[np.ndarray, ResponseReport]:
    """Replace the root trajectory of a motion by one that falls and lands on the environment.

    Args:
        scene: The collision scene (ground and environment bodies).
        Q: (F, nq) input motion; its joints are kept, its root only gives the start.
        dt_s: Time between frames, s.
        substeps: Integration substeps per frame.
        v0_root: (6,) initial root velocity (Pinocchio local free-flyer
            convention); default: from the first two frames.
        friction: Coulomb coefficient (default: the environment's static friction).
        tolerance_m: Penetration accepted, m.
        speculative_m: Contacts closer than this constrain the motion, m.
        erp: Fraction of a penetration removed per substep by the velocity solve.
        max_points: Support points per (link, body) used.
        settle_speed_mps: Root speed under which the result counts as settled.

    Returns:
        (F, nq) configurations and a report.
    """
    kin = scene.kin
    if kin.character.links[0].joint_type != "free":
        raise InputError("the dynamic response needs a character with a free root joint")
    if not dt_s > 0 or substeps < 1:
        raise InputError(f"dt {dt_s} must be > 0 and substeps {substeps} >= 1")
    Q = check_configurations(kin, Q)
    mu = kin.character.environment.static_friction if friction is None else float(friction)
    h = dt_s / substeps
    model, data = kin.model, kin.create_data()
    F = Q.shape[0]
    V = np.array([pin.difference(model, Q[k], Q[min(k + 1, F - 1)]) / dt_s for k in range(F)])
    A = np.vstack([np.zeros((1, kin.nv)), np.diff(V, axis=0) / dt_s])
    q, v = Q[0].copy(), V[0].copy()
    if v0_root is not None:
        v[:6] = np.asarray(v0_root, dtype=float)
    options = QueryOptions(max_points_per_pair=max_points)
    joints = [link.name for link in kin.character.links[1:]]
    out, depth, count, impulse = np.empty_like(Q), np.zeros(F), np.zeros(F, dtype=int), np.zeros(F)
    out[0] = q
    for k in range(1, F):
        for s in range(substeps):
            target_q = pin.interpolate(model, Q[k - 1], Q[k], (s + 1) / substeps)
            M, b = _mass_blocks(kin, data, q, v)
            v_pred = v.copy()
            v_pred[6:] = V[k - 1][6:]
            a_r = np.linalg.solve(M[:6, :6], -b[:6] - M[:6, 6:] @ A[k][6:])
            v_pred[:6] = v[:6] + h * a_r
            reach = speculative_m + 2.0 * h * float(np.linalg.norm(v_pred[:3]))
            contacts = contacts_at(scene, q, reach, options)
            contacts = contacts.select(contacts.body_b >= scene.n_links)  # only the environment pushes the root
            if len(contacts):
                J = point_jacobians(kin, q, contacts.body_a, contacts.point_a, data)
                normals = -contacts.normal
                d = contacts.distance
                target = np.where(d >= 0, -d / h, erp * (-d) / h)
                M_rr_inv = np.linalg.inv(M[:6, :6])
                dv, impulses = contact_impulse(J[:, :, :6], J @ v_pred, target, normals, mu, M_rr_inv)
                v_pred[:6] += dv
                impulse[k] += float(np.linalg.norm(impulses.sum(0)))
            count[k] = len(contacts)
            v = v_pred
            q = pin.integrate(model, q, v * h)
            q[7:] = target_q[7:]
        pen = penetrations(scene, q, tolerance_m, options)
        if len(pen) and pen.depth.max() > tolerance_m:
            q, _ = project_configuration(scene, q, tolerance_m=tolerance_m, locked_links=joints, options=options,
                                         data=data)
            pen = penetrations(scene, q, tolerance_m, options)
        depth[k] = float(pen.depth.max(initial=0.0))
        out[k] = q
    speed = float(np.linalg.norm(v[:3]))
    status = "settled" if speed < settle_speed_mps else "moving"
    return out, ResponseReport(status, depth, count, impulse, speed)

