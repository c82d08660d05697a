"""The dynamic state of a motion: finite differences, inverse dynamics, contact forces, torques, residual.

For configurations ``Q`` on a uniform grid and a contact schedule, per frame:
``v, a`` by manifold finite differences; ``g = M a + b`` by RNEA; contact
forces ``f`` by the pyramid distribution (:mod:`.friction`); the wanted joint
torques ``tau* = (g - J_c^T f)`` on the actuated rows, the feasible torques
``tau = clip(tau*, -tau_max, tau_max)`` and the unexplained generalized force

    Delta = g - S^T tau - J_c^T f = [root residual ; tau* - tau].

Forward dynamics of the feasible forces then gives
``a_fd = M^-1 (S^T tau + J_c^T f - b) = a - M^-1 Delta``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.contacts import ContactSchedule
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace, Sweep, root_wrench_world
from modan_usd.solvers.motion.finite_differences import motion_derivatives
from modan_usd.solvers.motion.friction import (
    Distribution,
    DistributionSettings,
    distribute,
    friction_pyramid,
    root_weights,
)
from modan_usd.solvers.motion.layout import JointLayout
from modan_usd.solvers.motion.torque_kernel import split_torques


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Dynamic state of one motion.

    Attributes:
        V: (F, nv) velocities.
        A: (F, nv) accelerations.
        sweep: The Pinocchio sweep (g, M^-1, Jacobians, placements).
        distribution: Contact forces and remainder.
        tau_wanted: (F, nv) ``tau*`` (zero on the root rows).
        tau: (F, nv) clipped torques (zero on the root rows).
        delta: (F, nv) unexplained generalized force ``Delta``.
        root_residual: (F, 6) world root residual wrench about the CoM (force N, torque N m).
        force_rows: (F, nv) coordinates whose force is fixed by the physics (root, saturated joints).
    """

    V: np.ndarray
    A: np.ndarray
    sweep: Sweep
    distribution: Distribution
    tau_wanted: np.ndarray
    tau: np.ndarray
    delta: np.ndarray
    root_residual: np.ndarray
    force_rows: np.ndarray

    @cached_property
    def torque_excess(self) -> np.ndarray:
        """(F, nv) ``tau* - tau``: torque above the limits, N m (computed once; do not write into it)."""
        return self.tau_wanted - self.tau


class Evaluator:
    """Evaluates motions of one model under one contact schedule, reusing workspaces and warm starts."""

    def __init__(self, kin: KinematicModel, layout: JointLayout, schedule: ContactSchedule,
                 settings: DistributionSettings | None = None, torque_margin: float = 0.0,
                 workspace: DynamicsWorkspace | None = None) -> None:
        """Prepare the evaluator.

        Args:
            kin: The kinematic model.
            layout: Its joint layout.
            schedule: Contact schedule (its frame count must match the motions evaluated).
            settings: Distribution weights.
            torque_margin: Clip the torques at ``(1 - margin) tau_max`` (the optimization's passes aim a
                little inside the limits, so that the relaxation's geometric approach ends inside them).
            workspace: A Pinocchio workspace to share (same model and contact points), e.g. with another
                evaluator of the same optimization, whose sweeps then reuse each other's frames.
        """
        self.torque_margin = float(torque_margin)
        self.kin, self.layout, self.schedule = kin, layout, schedule
        self.settings = settings or DistributionSettings()
        env = kin.character.environment
        up = kin.character.up_vector
        static = friction_pyramid(env.static_friction, up, self.settings.edges)
        dynamic = friction_pyramid(env.dynamic_friction, up, self.settings.edges)
        self.edge_dirs = np.where(schedule.sliding[..., None, None], dynamic, static)
        self.weights = root_weights(self.settings)
        self.workspace = workspace if workspace is not None else DynamicsWorkspace(kin, schedule.points)
        # frames of a flight (no contact on the frame and its neighbours): the root's differences are taken
        # at the centre of mass there (finite_differences.root_at_com), which a ballistic flight constrains
        air = ~schedule.active.any(axis=1)
        self.flight = air & np.concatenate([[True], air[:-1]]) & np.concatenate([air[1:], [True]])
        self._free = None

    def evaluate(self, Q: np.ndarray, fps: float, *, inertia: bool = True, slot: int = 0,
                 like: tuple[Evaluation, np.ndarray] | None = None) -> Evaluation:
        """Evaluate one motion.

        Args:
            Q: (F, nq) configurations.
            fps: Frames per second, 1/s.
            inertia: Also compute ``M`` (and on demand its factors) per frame (needed for forward dynamics).
            slot: Inertia buffer slot (see :meth:`DynamicsWorkspace.sweep`).
            like: ``(evaluation, Q)`` of the motion this evaluator evaluated last, into the same slot: a
                frame whose ``q, v, a`` equal its own there keeps its RNEA and its contact distribution
                (each depends on those alone, and its warm start is that distribution's active set), so
                only the other frames are computed (a line-search retry that changes a few segments).

        Returns:
            The evaluation.
        """
        V, A = motion_derivatives(self.kin, Q, fps, self.layout.root_q, self.layout.root_v, self.flight)
        same = None
        if like is not None and inertia:
            prev, Q_prev = like
            same = ~(np.any(Q != Q_prev, axis=1) | np.any(V != prev.V, axis=1) | np.any(A != prev.A, axis=1))
        sweep = self.workspace.sweep(Q, V, A, inertia=inertia, slot=slot,
                                     g_from=None if same is None else (same, prev.sweep.g))
        if same is None or not same.any():
            dist = distribute(sweep.g, sweep.J_points, self.schedule.active, self.edge_dirs, self.layout.root_v,
                              self.settings, self.layout.torque_limit_nm, self._free)
        else:
            dist = self._distribute_some(sweep, prev.distribution, np.flatnonzero(~same))
        self._free = dist.free_sets
        layout = self.layout
        remainder = np.ascontiguousarray(dist.remainder)
        tau_wanted, tau, delta = np.empty_like(remainder), np.empty_like(remainder), np.empty_like(remainder)
        force_rows = np.empty(remainder.shape, dtype=bool)  # root rows and saturated joints
        act = layout.actuated_v
        limit = layout.torque_limit_nm[act] * (1.0 - self.torque_margin)
        split_torques(remainder, act, limit, layout.root_v if layout.has_free_root else -1, tau_wanted, tau, delta,
                      force_rows)
        if layout.has_free_root:
            r = layout.root_v
            residual = root_wrench_world(delta[:, r:r + 6], sweep.R_root, sweep.p_root, sweep.com)
        else:
            residual = np.zeros((Q.shape[0], 6))
        return Evaluation(V, A, sweep, dist, tau_wanted, tau, delta, residual, force_rows)

    def _distribute_some(self, sweep: Sweep, prev: Distribution, frames: np.ndarray) -> Distribution:
        """``prev`` with the distribution of ``frames`` computed again (warm-started from its active sets)."""
        part = distribute(sweep.g[frames], sweep.J_points[frames], self.schedule.active[frames],
                          self.edge_dirs[frames], self.layout.root_v, self.settings, self.layout.torque_limit_nm,
                          prev.free_sets[frames])
        merged = []
        for name in ("forces_N", "generalized_N", "remainder", "free_sets", "root_columns"):
            whole = getattr(prev, name).copy()
            whole[frames] = getattr(part, name)
            merged.append(whole)
        return Distribution(*merged, sweep.J_points, prev.edge_dirs, prev.root_v, part.fallbacks)
