"""The root rows of a pass's unrelaxed correction: the Gauss-Newton root step (see :mod:`.root_step`).

The step moves the point of the root frame at the centre of mass and turns the root about it, from the
normal equations of the root residual (:mod:`.root_normal`) plus, on frames with joints at their torque
limit, the rows of the torque above the limits (:func:`.root_step.torque_sensitivity`), solved over all
frames at once with the held frames fixed (:func:`.root_step.root_step_normal`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from modan_usd.solvers.motion.evaluation import Evaluation
from modan_usd.solvers.motion.friction import edge_columns
from modan_usd.solvers.motion.packing import packed_order
from modan_usd.solvers.motion.root_kernels import excess_rows, point_rows, shift_matrices
from modan_usd.solvers.motion.root_normal import root_normal
from modan_usd.solvers.motion.root_step import root_step_normal, torque_sensitivity

if TYPE_CHECKING:
    from modan_usd.solvers.motion.relaxation import Relaxation


def com_shift(rho: np.ndarray) -> np.ndarray:
    """(F, 6, 6) ``S = [[I, [rho]x], [0, I]]``: a point's move and a turn about it, as the root origin's.

    A move ``u_lin`` of the point at ``rho`` (F, 3, world) from the root origin and a turn ``u_ang`` about
    it move the origin by ``u_lin + rho x u_ang`` and turn it the same.
    """
    S = np.empty((rho.shape[0], 6, 6))
    shift_matrices(np.asarray(rho, dtype=float), S)
    return S


def root_correction(run: Relaxation, ev: Evaluation, saturated: np.ndarray) -> np.ndarray:
    """The root rows (F, 6, world axes) of the unrelaxed correction of ``run`` at its evaluation ``ev``.

    Args:
        run: The optimization (its options, schedule, held frames and root-step damping).
        ev: The evaluation the pass starts from.
        saturated: (F, n_joints) joints at their torque limit (the hybrid correction's force rows).
    """
    opt, sw, dist, root = run.options, ev.sweep, ev.distribution, run.root
    F, h = run.Q.shape[0], run.h
    reg = opt.distribution.regularization
    # the step moves the point of the root frame at the centre of mass and turns the root about it
    # (the root's finite differences are taken there, see finite_differences.root_at_com): the root
    # origin's change is ``S u``, ``S = [[I, [rho]x], [0, I]]``, ``rho`` the CoM seen from the origin
    rho = (sw.com - sw.p_root) * run.evaluator.flight[:, None]
    gamma = opt.proximity if opt.proximity is not None else (1e-4 if opt.keys == "keep" else 3e-3)
    gamma *= run.damping
    H, P, inner, A = (np.empty((F, 6, 6)) for _ in range(4))
    g = np.empty((F, 6))
    root_normal(sw.R_root, rho, np.ascontiguousarray(sw.M[:, root, root]), dist.root_columns,
                np.ascontiguousarray(dist.free_sets), run.evaluator.weights, reg,
                np.ascontiguousarray(ev.delta[:, root]), opt.stance_damping * run.in_contact, gamma, h,
                H, g, P, inner, A)
    frames = np.flatnonzero(saturated.any(axis=1))
    if frames.size:
        # torque-excess rows of the saturated joints, compressed to the most any frame has
        order, keep = packed_order(saturated[frames])
        scale = opt.excess_weight / run.ell
        rows = run.joint_v[order]  # each packed row's velocity index: only those rows are computed
        J_rows = np.empty((frames.size,) + dist.Jc.shape[1:3] + (rows.shape[1],))
        point_rows(dist.Jc, frames, rows, J_rows)  # the Jacobians' columns of those rows, read in place
        T_f = torque_sensitivity(sw.M, run.layout.root_v, edge_columns(J_rows, dist.edge_dirs[frames]),
                                 dist.root_columns[frames], dist.free_sets[frames], run.evaluator.weights, reg,
                                 inner=inner[frames], rows=rows, frames=frames)
        T = (T_f * (keep[..., None] * scale)) @ A[frames]
        x = np.empty(rows.shape)
        excess_rows(ev.torque_excess, frames, rows, keep, scale, x)
        Tt = T.transpose(0, 2, 1)
        H[frames] += Tt @ T / h ** 4
        g[frames] += (Tt @ x[..., None])[..., 0] / h ** 2
    u = root_step_normal(H, g, run.held, proximity=P)
    return (com_shift(rho) @ u[..., None])[..., 0]
