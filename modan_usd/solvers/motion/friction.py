"""Friction pyramids and the distribution of the root's generalized force over the contacts.

Contact model: each active point ``k`` can take a ground force ``f_k`` inside
the Coulomb cone ``|f_t| <= mu f_n``, ``f_n >= 0`` (``mu`` static, or dynamic
for a sliding point), approximated by the inscribed pyramid with ``E`` edges

    e_j = (n + mu (cos(2 pi j / E) t_1 + sin(2 pi j / E) t_2)) / sqrt(1 + mu^2),

so that ``f_k = sum_j c_kj e_j`` with ``c >= 0`` (any such force is inside the
true cone). The generalized contact force is ``J_c^T f`` with ``J_c`` the
point Jacobians (world axes).

Distribution, per frame, given the inverse-dynamics force ``g = M a + b``:

    min_{c >= 0}  || W (g_r - B_r c) ||^2 + lambda^2 ||c||^2

over the six root rows ``r`` (``B = J_c^T E``, one column per pyramid edge;
``W = diag(1, 1, 1, 1/l, 1/l, 1/l)``: force in N, torque in N m over a length
``l``); ``lambda`` makes the solution unique and spreads the load over the
active points. Where a joint would then need more than its limit, the frame is
solved once more with a row pulling that joint's torque to its limit, and
again with the row's aim moved inward until no joint is over (see
:func:`distribute` and :func:`_limit_rows`). The remainder ``g - J_c^T f`` on the root rows is the
**root residual** ("ghost") wrench; on the joint rows it is the joint torque
``tau``, then clipped to the limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from modan_usd.errors import InputError
from modan_usd.solvers.motion.distribution_kernel import distribute_frames, edge_forces
from modan_usd.solvers.motion.nnls import nnls_rows
from modan_usd.solvers.motion.packing import packed_order, take

#: Lowest aim of a limit row, in units of the joint's limit: an aim below zero pulls that joint's torque
#: harder than the root rows pull it over, so a limit the contacts can meet is met (2026-12-13: the
#: backflip's take-off toes stayed 60 % over with the aims held at zero or above).
AIM_FLOOR = -20.0


def friction_pyramid(mu: float, up: np.ndarray, edges: int = 4) -> np.ndarray:
    """Unit edge vectors of the pyramid inscribed in a friction cone.

    Args:
        mu: Friction coefficient (>= 0).
        up: (3,) unit normal of the ground.
        edges: Number of edges, 4 or more (4 and 8 are usual).

    Returns:
        (edges, 3) unit vectors.
    """
    if mu < 0.0 or not np.isfinite(mu):
        raise InputError(f"friction coefficient {mu} must be a non-negative number")
    if edges < 3:
        raise InputError(f"a friction pyramid needs at least 3 edges; got {edges}")
    return _pyramid(float(mu), tuple(float(x) for x in np.asarray(up, dtype=float)), int(edges)).copy()


@cache
def _pyramid(mu: float, up: tuple[float, float, float], edges: int) -> np.ndarray:
    """:func:`friction_pyramid` of checked arguments (each optimization's evaluators ask for the same two)."""
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    t1 = np.cross(up, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(up, t1)
    angles = 2.0 * np.pi * np.arange(edges) / edges
    e = up + mu * (np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2)
    return e / np.sqrt(1.0 + mu * mu)


@dataclass(frozen=True)
class DistributionSettings:
    """Weights of the distribution problem (see the module docstring).

    Attributes:
        length_scale_m: ``l``: root torque rows are divided by it, m.
        regularization: ``lambda``: Tikhonov weight on the edge coefficients.
        edges: Pyramid edges per point.
        limit_weight: Weight, per N m, of the rows that pull a joint over its limit back to it.
        limit_updates: Corrections of those rows' aims (an augmented-Lagrangian multiplier update) while
            a joint is still over its limit after the weighted solve.
        limit_tolerance: Relative excess above which a joint counts as still over.
    """

    length_scale_m: float = 1.0
    regularization: float = 1e-2
    edges: int = 4
    limit_weight: float = 1.0
    limit_updates: int = 12
    limit_tolerance: float = 1e-5


def edge_columns(J: np.ndarray, edge_dirs: np.ndarray) -> np.ndarray:
    """Generalized forces of unit forces along every pyramid edge.

    Args:
        J: (F, P, 3, k) point Jacobians restricted to k coordinates.
        edge_dirs: (F, P, E, 3) edges.

    Returns:
        (F, k, P * E): column ``p * E + e`` is ``J_p^T e_pe``.
    """
    F, P, _, k = J.shape
    cols = J.transpose(0, 1, 3, 2) @ edge_dirs.transpose(0, 1, 3, 2)  # (F, P, k, E)
    return cols.transpose(0, 2, 1, 3).reshape(F, k, P * edge_dirs.shape[2])


@dataclass(frozen=True, eq=False)
class Distribution:
    """Contact forces of every frame and what they leave over.

    Attributes:
        forces_N: (F, P, 3) contact force of each point, world axes, N.
        generalized_N: (F, nv) ``J_c^T f``.
        remainder: (F, nv) ``g - J_c^T f``: root residual on the root rows, joint torques on the others.
        free_sets: (F, P * E) active sets (variables free to be positive); warm start for the next call.
        root_columns: (F, 6, P * E) root rows of each edge's generalized force (empty without a free root).
        Jc: (F, P, 3, nv) the point Jacobians used.
        edge_dirs: (F, P, E, 3) the pyramid edges used.
        root_v: First velocity index of the root (-1: none).
        fallbacks: Frames that needed the Lawson-Hanson fallback.
    """

    forces_N: np.ndarray
    generalized_N: np.ndarray
    remainder: np.ndarray
    free_sets: np.ndarray
    root_columns: np.ndarray
    Jc: np.ndarray
    edge_dirs: np.ndarray
    root_v: int
    fallbacks: int

    def joint_columns(self, frames: np.ndarray) -> np.ndarray:
        """(n, nv - 6, P * E) the other rows of each edge's generalized force, on some frames."""
        joints = np.ones(self.Jc.shape[-1], dtype=bool)
        if self.root_v >= 0:
            joints[self.root_v:self.root_v + 6] = False
        return edge_columns(self.Jc[frames][..., joints], self.edge_dirs[frames])


def _generalized(Jc: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """``sum_p J_p^T f_p``: (F, P, 3, nv) and (F, P, 3) to (F, nv)."""
    F, P, _, nv = Jc.shape
    return (forces.reshape(F, 1, 3 * P) @ Jc.reshape(F, 3 * P, nv))[:, 0]


def _forces(c: np.ndarray, edge_dirs: np.ndarray) -> np.ndarray:
    """(F, P, 3) ``f_p = sum_e c_pe e_pe`` from (F, P E) ``c``: ``(c (1, E)) @ (edges (E, 3))`` per point."""
    F, P, E = edge_dirs.shape[:3]
    if E != 4:
        return (c.reshape(F, P, 1, E) @ edge_dirs)[:, :, 0]
    out = np.empty((F, P, 3))
    edge_forces(np.ascontiguousarray(c, dtype=float), np.ascontiguousarray(edge_dirs, dtype=float), out)
    return out


def root_weights(settings: DistributionSettings) -> np.ndarray:
    """The diagonal of ``W``: (6,)."""
    return np.array([1.0, 1.0, 1.0] + [1.0 / settings.length_scale_m] * 3)


def _limit_rows(g: np.ndarray, Jc: np.ndarray, edge_dirs: np.ndarray, Br: np.ndarray, br: np.ndarray,
                allowed: np.ndarray, free: np.ndarray, tau: np.ndarray, over: np.ndarray, limit: np.ndarray,
                settings: DistributionSettings) -> tuple[np.ndarray, np.ndarray, int]:
    """Re-solve frames whose joints exceed their limits with rows pulling those torques to an aim.

    The first solve aims at the limit itself (``limit_weight (tau_j - s_j a_j)``, ``a_j = tau_max_j``);
    the weighted least squares then stops a little over it, by a compromise with the root rows. Each
    of the ``limit_updates`` further solves moves every aim whose joint is still over (or more than
    0.1% inside after an earlier move) by a safeguarded secant step on ``|tau_j|(a_j) = tau_max_j``
    within the bracket ``AIM_FLOOR tau_max_j <= a_j <= tau_max_j`` known so far (bisection when the secant
    leaves it; an aim below zero pulls harder than the root rows, which push a toe over its limit when only
    the toe tips can give the moment a take-off asks for):
    an augmented-Lagrangian multiplier update that ends with the torque on its limit and the root
    residual taking the rest. Joints that go over on the way are added with the limit as aim. A frame
    keeps its last solve with no joint over.

    Returns:
        ``(c, free, fallbacks)`` for these frames.
    """
    n, P, E = edge_dirs.shape[0], edge_dirs.shape[1], edge_dirs.shape[2]
    cols = edge_columns(Jc, edge_dirs)
    finite = np.where(np.isfinite(limit), limit, 0.0)
    tol = settings.limit_tolerance * finite
    sign = np.sign(tau)
    aim = np.broadcast_to(finite, tau.shape).copy()
    # aims known to give |tau| under / over the limit; an aim may go below zero (a row that pulls harder than
    # the root rows: a joint the contacts can relieve ends on its limit, the root residual takes the rest)
    lo, hi = AIM_FLOOR * aim, aim.copy()
    prev_aim, prev_excess = aim.copy(), np.full_like(aim, np.nan)   # first step: aim - excess (gain 1)
    fallbacks = 0
    best_c, best_free, found = None, None, np.zeros(n, dtype=bool)
    for step in range(settings.limit_updates + 1):
        k = settings.limit_weight * over
        target = (g - sign * np.where(over, aim, 0.0)) * k
        order, _ = packed_order(over)
        c, free, more = nnls_rows(np.concatenate([Br, take(cols * k[..., None], order)], axis=1),
                                  np.concatenate([br, take(target, order)], axis=1), settings.regularization,
                                  allowed, free)
        fallbacks += more
        forces = (c.reshape(n, P, 1, E) @ edge_dirs)[:, :, 0]
        tau_now = g - _generalized(Jc, forces)
        excess = np.abs(tau_now) - limit
        still = excess > tol
        ok = ~still.any(axis=1)
        if best_c is None:
            best_c, best_free = c.copy(), free.copy()
        best_c[ok], best_free[ok], found = c[ok], free[ok], found | ok
        loose = over & (aim < finite) & (excess < -1e2 * tol)
        if step == settings.limit_updates or not (still.any() or loose.any()):
            break
        up = over & (excess > 0.0)
        hi = np.where(up, np.minimum(hi, aim), hi)
        down = over & (excess <= 0.0)
        lo = np.where(down, np.maximum(lo, aim), lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            secant = aim - excess * np.where(np.isfinite(prev_excess), (aim - prev_aim) / (excess - prev_excess), 1.0)
        prev_aim, prev_excess = aim.copy(), excess
        inside = np.isfinite(secant) & (secant > lo) & (secant < hi)
        guess = np.where(inside, secant, 0.5 * (lo + hi))
        move = (still | loose) & over
        new = still & ~over
        aim = np.where(move, guess, aim)
        sign = np.where(new, np.sign(tau_now), sign)
        aim, hi = np.where(new, finite, aim), np.where(new, finite, hi)
        over = over | still
    return np.where(found[:, None], best_c, c), np.where(found[:, None], best_free, free), fallbacks


def distribute(g: np.ndarray, Jc: np.ndarray, active: np.ndarray, edge_dirs: np.ndarray, root_v: int,
               settings: DistributionSettings, torque_limit_nm: np.ndarray | None = None,
               free0: np.ndarray | None = None, *, compiled: bool = True) -> Distribution:
    """Best contact forces inside the friction pyramids, frame by frame.

    When ``torque_limit_nm`` is given, frames where a joint would need more
    than its limit are solved again with the row ``limit_weight (tau_j - s_j
    tau_max_j)`` added for each such joint (``s_j`` its sign): among the
    distributions that explain the root equally well, one that the joints can
    carry is preferred (a foot's load moves from the weak toe to the ball).
    With ``settings.limit_updates`` > 0 the aims of those rows are then moved
    until no joint is over its limit (:func:`_limit_rows`); what the joints
    cannot carry is left to the root residual.

    Args:
        g: (F, nv) inverse-dynamics generalized forces.
        Jc: (F, P, 3, nv) point Jacobians (world axes).
        active: (F, P) True where a point may push.
        edge_dirs: (F, P, E, 3) pyramid edges of each point (per frame: static or dynamic mu).
        root_v: First velocity index of the free root (-1: none; then nothing is distributed).
        settings: Weights.
        torque_limit_nm: (nv,) joint torque limits (inf on the root rows), or None.
        free0: Warm start from a previous call.
        compiled: Without aim updates (``limit_updates = 0``, the passes' setting), solve in one compiled
            call (:mod:`.distribution_kernel`; the same steps, rounded differently) instead of in NumPy.

    Returns:
        The distribution.
    """
    F, P, _, nv = Jc.shape
    E = edge_dirs.shape[2]
    m = P * E
    if compiled and settings.limit_updates == 0 and root_v >= 0 and torque_limit_nm is not None:
        return _distribute_compiled(g, Jc, active, edge_dirs, root_v, settings, torque_limit_nm, free0)
    root = slice(root_v, root_v + 6) if root_v >= 0 else slice(0, 0)
    root_columns = np.zeros((F, 6 if root_v >= 0 else 0, m))
    allowed = np.repeat(active, E, axis=1)
    c = np.zeros((F, m))
    free = np.zeros((F, m), dtype=bool) if free0 is None else np.array(free0, dtype=bool)
    fallbacks = 0
    has = np.flatnonzero(active.any(axis=1)) if root_v >= 0 else np.zeros(0, dtype=int)
    if has.size:
        w = root_weights(settings)
        root_columns[has] = edge_columns(Jc[has][..., root], edge_dirs[has])
        Br = root_columns[has] * w[None, :, None]
        br = g[has][:, root] * w
        warm = None if free0 is None else free[has]
        c_has, free_has, fallbacks = nnls_rows(Br, br, settings.regularization, allowed[has], warm)
        if torque_limit_nm is not None:
            limit = np.where(np.isfinite(torque_limit_nm), torque_limit_nm, np.inf)
            f_has = (c_has.reshape(-1, P, 1, E) @ edge_dirs[has])[:, :, 0]
            tau = g[has] - _generalized(Jc[has], f_has)
            over = np.abs(tau) > limit
            redo = np.flatnonzero(over.any(axis=1))
            if redo.size:
                c_has[redo], free_has[redo], more = _limit_rows(
                    g[has[redo]], Jc[has[redo]], edge_dirs[has[redo]], Br[redo], br[redo], allowed[has][redo],
                    free_has[redo], tau[redo], over[redo], limit, settings)
                fallbacks += more
        c[has], free[has] = c_has, free_has
    forces = (c.reshape(F, P, 1, E) @ edge_dirs)[:, :, 0]
    generalized = _generalized(Jc, forces)
    return Distribution(forces, generalized, g - generalized, free & allowed, root_columns, Jc, edge_dirs, root_v,
                        fallbacks)


def _distribute_compiled(g: np.ndarray, Jc: np.ndarray, active: np.ndarray, edge_dirs: np.ndarray, root_v: int,
                         settings: DistributionSettings, torque_limit_nm: np.ndarray,
                         free0: np.ndarray | None) -> Distribution:
    """:func:`distribute` without aim updates in one compiled call (:mod:`.distribution_kernel`).

    Frames whose active set does not settle are solved again by the NumPy path (Lawson-Hanson fallback).
    """
    F, P, _, nv = Jc.shape
    E = edge_dirs.shape[2]
    allowed = np.repeat(active, E, axis=1)
    free = allowed.copy() if free0 is None else np.asarray(free0, dtype=bool) & allowed
    limit = np.where(np.isfinite(torque_limit_nm), torque_limit_nm, np.inf)
    root_columns = np.empty((F, 6, P * E))
    c, unsettled = distribute_frames(np.ascontiguousarray(g), np.ascontiguousarray(Jc),
                                     np.ascontiguousarray(active, dtype=bool), np.ascontiguousarray(edge_dirs),
                                     root_v, root_weights(settings), settings.regularization ** 2, limit,
                                     settings.limit_weight, free, 10, root_columns)
    fallbacks = 0
    if unsettled.any():
        redo = np.flatnonzero(unsettled)
        again = distribute(g[redo], Jc[redo], active[redo], edge_dirs[redo], root_v,
                           settings, torque_limit_nm, None if free0 is None else np.asarray(free0, dtype=bool)[redo],
                           compiled=False)
        c[redo] = 0.0
        free[redo] = again.free_sets
        fallbacks = again.fallbacks
        forces = _forces(c, edge_dirs)
        forces[redo] = again.forces_N
    else:
        forces = _forces(c, edge_dirs)
    generalized = _generalized(Jc, forces)
    return Distribution(forces, generalized, g - generalized, free & allowed, root_columns, Jc, edge_dirs, root_v,
                        fallbacks)
