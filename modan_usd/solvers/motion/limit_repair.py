"""The torque-limit repair after the passes: the joints no contact acts on, brought within their limits.

The passes treat a torque above its limit as a soft cost (weight ``excess_weight`` in the merit, against
the root residual), and a joint whose subtree carries no contact (lumbar spine, shoulders, neck) can only
be relieved by a change of the motion, which the passes' per-frame hybrid step does not find (see
docs/motion.md, "The torque-limit repair"). When the final evaluation still has such a joint over its
limit, this repair runs Levenberg-Marquardt on the positions ``dx`` of the free frames around the
violations, with the planted contacts as equalities:

    min_dx  sum_f ||W (r_f + R_f dx)||^2 + (w / l)^2 sum_(f,j) (tau_fj + T_fj dx - tau*_fj)^2 + mu s dx^T M dx
    subject to  J_f dx = -e_f  (planted points),   dx_c = 0 for coordinates the range clamp stops

``r_f`` the root residual of frame ``f`` (``W`` the distribution's root weights), ``tau_fj`` the torque of
each joint no contact acts on that is above ``tau*_fj = (1 - margin)`` of its limit (same sign),
``R_f`` and ``T_fj`` their sensitivities to the positions of frames ``f - 1, f, f + 1`` (finite
differences of the passes' own evaluation over the frames around the window, three frame colours per
coordinate, so a round costs ``3 nv`` evaluations of those frames), ``J_f, e_f`` the planted points'
rows, ``M`` the kinetic metric and ``s`` the ratio of the traces (so ``mu`` is relative). The equalities
are solved exactly (the KKT system): a contact error left to the polish would come back as a per-frame
repair whose accelerations undo the step. A coordinate the range clamp stops is fixed and the step
solved again.

A step is kept when (1) the repair's merit (the first two terms over every frame and joint, excess of
joints the contacts act on included, after the contact polish) drops and (2) the final distribution's
root residual (the one the report and the metrics give, with the limit rows that keep the joints the
contacts act on within their limits) grows by at most ``guard`` (relative, squared) in that round:
without (2) a step can buy the spine's limit with a toe's, which the final distribution then pays in
residual. Otherwise ``mu`` grows tenfold (at most ``attempts`` times). The repair ends when no joint
no contact acts on is over its limit, when no attempt is kept, when ``patience`` rounds in a row found
no fewer violations, or after ``max_rounds`` rounds. Held frames never move, so kept keys stay put.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from modan_usd.solvers.motion.contacts import ContactSchedule
from modan_usd.solvers.motion.evaluation import Evaluation, Evaluator
from modan_usd.solvers.motion.options import RepairSettings
from modan_usd.solvers.motion.polish import polish
from modan_usd.solvers.motion.projection import contact_rows
from modan_usd.solvers.motion.report import RepairRecord

if TYPE_CHECKING:
    from modan_usd.solvers.motion.relaxation import Relaxation

__all__ = ["RepairRecord", "RepairSettings", "free_joint_excess", "repair_torque_limits"]


def free_joint_excess(run: Relaxation, ev: Evaluation) -> np.ndarray:
    """(F, nv) torque above the limit (N m, 0 where within) of the joints no contact force acts on.

    Over means above the limit by more than 1e-4 of it, as :func:`.metrics.compute_metrics` counts.
    """
    layout = run.layout
    act, limit = layout.actuated_v, layout.torque_limit_nm[layout.actuated_v]
    excess = np.zeros(ev.tau_wanted.shape)
    over = np.abs(ev.tau_wanted[:, act]) - limit
    excess[:, act] = np.where(over > 1e-4 * limit, over, 0.0)
    return np.where(np.abs(ev.distribution.generalized_N) <= 1e-6, excess, 0.0)


def _window(run: Relaxation, excess: np.ndarray, settings: RepairSettings) -> np.ndarray:
    """Free frames within ``window`` of a violating frame, the worst first, within ``max_span`` frames."""
    F = excess.shape[0]
    excess = excess.max(axis=1)
    chosen = np.zeros(F, dtype=bool)
    lo = hi = None
    for f in np.argsort(-excess, kind="stable"):
        if excess[f] == 0.0:
            break
        a, b = max(0, f - settings.window), min(F, f + settings.window + 1)
        if lo is not None and max(hi, b) - min(lo, a) > settings.max_span:
            continue
        chosen[a:b] = True
        lo, hi = (a, b) if lo is None else (min(lo, a), max(hi, b))
    return chosen & run.free


def pass_evaluator(run: Relaxation, schedule: ContactSchedule) -> Evaluator:
    """An evaluator like the passes' (one weighted limit solve, their torque margin) on ``schedule``."""
    return Evaluator(run.kin, run.layout, schedule, replace(run.options.distribution, limit_updates=0),
                     run.options.torque_margin)


def repair_merit(run: Relaxation, ev: Evaluation, settings: RepairSettings) -> float:
    """``sum_f ||W r_f||^2 + (w / l)^2 sum (|tau| - (1 - margin) tau_max)_+^2`` over frames and joints, N^2."""
    layout = run.layout
    act = layout.actuated_v
    res = ev.root_residual * run.evaluator.weights
    bound = layout.torque_limit_nm[act] * (1.0 - settings.margin)
    excess = np.maximum(np.abs(ev.tau_wanted[:, act]) - bound, 0.0)
    return float(np.sum(res * res) + (settings.excess_weight / run.ell) ** 2 * np.sum(excess * excess))


def _jacobians(run: Relaxation, Q: np.ndarray, frames: np.ndarray, span: slice,
               settings: RepairSettings) -> tuple[Evaluation, np.ndarray, np.ndarray]:
    """The span's evaluation and the sensitivities of its outputs to the positions of ``frames``.

    Returns:
        ``(ev, dr, dtau)``: ``dr`` (S, 6, 3, nv) of the weighted root residual of each span frame ``f``
        to the coordinates of frames ``f - 1, f, f + 1``; ``dtau`` (S, nv, 3, nv) the same for the torques.
    """
    nv = run.kin.nv
    sched = run.schedule
    part = ContactSchedule(sched.points, sched.active[span],
                           None if sched.sliding is None else sched.sliding[span])
    evaluator = pass_evaluator(run, part)
    w = evaluator.weights
    Qs = Q[span]
    base = evaluator.evaluate(Qs, run.fps, inertia=True)
    S = Qs.shape[0]
    local = frames - span.start
    dr = np.zeros((S, 6, 3, nv))
    dtau = np.zeros((S, nv, 3, nv))
    targets = np.arange(1, S - 1)  # outputs are read inside the span (its ends use one-sided differences)
    moving = np.zeros(S, dtype=bool)
    moving[local] = True
    r0 = base.root_residual * w
    for colour in range(3):
        g = targets - 1 + (colour - (targets - 1)) % 3  # the frame of this colour among f - 1, f, f + 1
        ok = moving[g]
        f_ok, k_ok = targets[ok], (g - targets + 1)[ok]
        sel = local[local % 3 == colour]
        if sel.size == 0 or f_ok.size == 0:
            continue
        only = np.zeros(Q.shape[0], dtype=bool)
        only[sel + span.start] = True
        for c in range(nv):
            dx = np.zeros((Q.shape[0], nv))
            dx[sel + span.start, c] = settings.fd_step
            Qp = run._integrate(Q, dx, only=only)[0][span]
            ev = evaluator.evaluate(Qp, run.fps, inertia=False)
            dr[f_ok, :, k_ok, c] = (ev.root_residual[f_ok] * w - r0[f_ok]) / settings.fd_step
            dtau[f_ok, :, k_ok, c] = (ev.tau_wanted[f_ok] - base.tau_wanted[f_ok]) / settings.fd_step
    return base, dr, dtau


def _rows(run: Relaxation, base: Evaluation, dr: np.ndarray, dtau: np.ndarray, span: slice, frames: np.ndarray,
          settings: RepairSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linearized rows of the round (see the module docstring), dense.

    Returns:
        ``(A, b, C, d)``: least-squares rows ``A dx ~ b`` (root residual and torque bounds) and the
        planted points' ``C dx = d``.
    """
    nv, S = run.kin.nv, dr.shape[0]
    local = frames - span.start
    index = -np.ones(S, dtype=np.int64)
    index[local] = np.arange(local.size)
    n = local.size * nv
    layout = run.layout
    act = layout.actuated_v
    bound = np.zeros(nv)
    bound[act] = layout.torque_limit_nm[act] * (1.0 - settings.margin)
    tau = base.tau_wanted
    rows = (np.abs(tau) > bound) & (bound > 0.0) & (np.abs(base.distribution.generalized_N) <= 1e-6)
    scale = settings.excess_weight / run.ell
    blocks, rhs = [], []
    r0 = base.root_residual * run.evaluator.weights
    for f in range(1, S - 1):
        near = [(k, index[f - 1 + k]) for k in range(3) if index[f - 1 + k] >= 0]
        if not near:
            continue
        joints = np.flatnonzero(rows[f])
        A = np.zeros((6 + joints.size, n))
        for k, i in near:
            A[:6, i * nv:(i + 1) * nv] = dr[f, :, k]
            A[6:, i * nv:(i + 1) * nv] = scale * dtau[f, joints, k]
        blocks.append(A)
        rhs.append(np.concatenate([-r0[f], scale * (np.sign(tau[f, joints]) * bound[joints] - tau[f, joints])]))
    moving = np.zeros(S, dtype=bool)
    moving[local] = True
    sw = base.sweep
    contacts = contact_rows(sw.J_points, sw.p_points, run.targets[span], moving, run.up, run.ground,
                            run.on_ground, ground=False)
    C = np.zeros((contacts.frames.size * contacts.J.shape[1], n))
    for k, f in enumerate(contacts.frames):
        rows_k = slice(k * contacts.J.shape[1], (k + 1) * contacts.J.shape[1])
        C[rows_k, index[f] * nv:(index[f] + 1) * nv] = contacts.J[k]
    return np.vstack(blocks), np.concatenate(rhs), C, -contacts.error.ravel()


def _step(H: np.ndarray, g: np.ndarray, C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``argmin x^T H x / 2 - g^T x`` subject to ``C x = d``: the KKT system with ``-eps I`` in its corner.

    The corner makes it solvable where the planted points' rows are dependent (three per point, several
    points on one rigid foot): it is the penalty ``||C x - d||^2 / (2 eps)``, ``eps`` 1e-10 over ``H``'s
    mean diagonal, so the equalities hold to about 1e-10 of ``H``'s scale.
    """
    n, m = H.shape[0], C.shape[0]
    eps = 1e-10 / (np.trace(H) / n)
    K = np.zeros((n + m, n + m))
    K[:n, :n], K[:n, n:], K[n:, :n] = H, C.T, C
    K[np.arange(n, n + m), np.arange(n, n + m)] = -eps
    with warnings.catch_warnings():  # the corner makes it ill-conditioned by design, not singular
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        return scipy.linalg.solve(K, np.concatenate([g, d]), assume_a="sym")[:n]


def repair_torque_limits(run: Relaxation, Q: np.ndarray, settings: RepairSettings | None = None,
                         progress: Callable[[RepairRecord], None] | None = None
                         ) -> tuple[np.ndarray, tuple[RepairRecord, ...]]:
    """Bring the joints no contact acts on within their torque limits (see the module docstring).

    Args:
        run: The finished optimization (its evaluators, schedule, targets and held frames).
        Q: (F, nq) its polished motion.
        settings: Settings.
        progress: Called with every round record as it is made.

    Returns:
        The repaired motion (``Q`` itself when nothing was over or no step helped) and the round log.
    """
    settings = settings or RepairSettings()
    F, nv = Q.shape[0], run.kin.nv
    weights = run.evaluator.weights
    records: list[RepairRecord] = []
    merit = repair_merit(run, run.evaluator.evaluate(Q, run.fps, inertia=False), settings)
    mu, fewest, since = 1e-3, np.inf, 0
    final = run.final_evaluator.evaluate(Q, run.fps, inertia=False)
    for rnd in range(1, settings.max_rounds + 1):
        excess = free_joint_excess(run, final)
        frames = np.flatnonzero(_window(run, excess, settings))
        count = int(np.count_nonzero(excess))
        fewest, since = (count, 0) if count < fewest else (fewest, since + 1)
        if count == 0 or frames.size == 0 or since >= settings.patience:
            break
        final_sq = float(np.sum((final.root_residual * weights) ** 2))
        span = slice(max(0, int(frames[0]) - 2), min(F, int(frames[-1]) + 3))
        base, dr, dtau = _jacobians(run, Q, frames, span, settings)
        A, b, C, d = _rows(run, base, dr, dtau, span, frames, settings)
        n = frames.size * nv
        metric = np.zeros((n, n))
        for i, f in enumerate(frames - span.start):
            metric[i * nv:(i + 1) * nv, i * nv:(i + 1) * nv] = base.sweep.M[f]
        metric[np.arange(n), np.arange(n)] += 1e-6
        AtA, Atb = A.T @ A, A.T @ b
        relative = np.trace(AtA) / np.trace(metric)
        kept = 0.0
        for _ in range(settings.attempts):
            H = AtA + mu * relative * metric
            x, locked = _step(H, Atb, C, d), np.zeros(n, dtype=bool)
            for _sweep in range(settings.clamp_sweeps):  # fix what the range clamp stops, solve again
                dx = np.zeros((F, nv))
                dx[frames] = x.reshape(frames.size, nv)
                stopped = run._integrate(Q, dx)[1][frames].ravel() & ~locked & (x != 0.0)
                if not stopped.any():
                    break
                locked |= stopped
                E = np.zeros((int(locked.sum()), n))
                E[np.arange(E.shape[0]), np.flatnonzero(locked)] = 1.0
                x = _step(H, Atb, np.vstack([C, E]), np.concatenate([d, np.zeros(E.shape[0])]))
            dx = np.zeros((F, nv))
            dx[frames] = x.reshape(frames.size, nv)
            trial = polish(run, run._integrate(Q, dx)[0], lock=True)
            if np.all(np.isfinite(trial)):
                phi = repair_merit(run, run.evaluator.evaluate(trial, run.fps, inertia=False), settings)
                if phi < merit:
                    judged = run.final_evaluator.evaluate(trial, run.fps, inertia=False)
                    residual = judged.root_residual * weights
                    if float(np.sum(residual * residual)) <= (1.0 + settings.guard) * final_sq:
                        kept = mu
                        break
            mu *= 10.0
        force = np.linalg.norm(final.root_residual[:, :3], axis=1)
        torque = np.linalg.norm(final.root_residual[:, 3:], axis=1)
        records.append(RepairRecord(rnd, count, float(excess.max()), int(frames.size), merit, kept,
                                    float(np.sqrt(np.mean(force ** 2))), float(np.sqrt(np.mean(torque ** 2)))))
        if progress is not None:
            progress(records[-1])
        if kept == 0.0:
            break
        Q, merit, mu, final = trial, phi, max(mu / 3.0, 1e-6), judged  # the next round starts from its judgement
    return Q, tuple(records)
