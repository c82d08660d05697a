"""The state of one relaxed optimization and its pass (see :mod:`.optimize` for the algorithm)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.config_kernels import integrate_and_clamp, joint_groups
from modan_usd.solvers.motion.contacts import (
    ContactSchedule,
    contact_positions,
    detect_contacts,
    detect_contacts_at_keys,
    ground_points,
    surface_heights,
)
from modan_usd.solvers.motion.correction import acceleration_correction
from modan_usd.solvers.motion.evaluation import Evaluation, Evaluator
from modan_usd.solvers.motion.integration import HeldIntegrator
from modan_usd.solvers.motion.keyframes import Motion, validate_configurations
from modan_usd.solvers.motion.layout import joint_layout
from modan_usd.solvers.motion.line_search import Backtracking, frame_merits, segments
from modan_usd.solvers.motion.options import OptimizeOptions
from modan_usd.solvers.motion.pass_kernels import (
    all_finite,
    merit_sums,
    rms_norms,
    scaled_step,
    square_sum,
    step_extents,
)
from modan_usd.solvers.motion.polish import polish
from modan_usd.solvers.motion.projection import Projector, contact_rows, planted_targets
from modan_usd.solvers.motion.report import IterationRecord
from modan_usd.solvers.motion.root_correction import root_correction
from modan_usd.solvers.motion.tail import TAIL_GATE, tail_boost

MINOR_JOINT_SHARE = 0.01  # largest joint change over largest root change below which a segment skips (a, 0)
# Levenberg-Marquardt on the root step: a pass whose step lowers the merit at no factor multiplies the root
# step's proximity weight by DAMPING_UP (up to DAMPING_CAP, then the run ends); an accepted pass divides it by
# DAMPING_DOWN (a slow release: a run that just needed the damping soon needs it again)
DAMPING_UP, DAMPING_DOWN, DAMPING_CAP = 100.0, 2.0, 1e6
# a segment whose accepted factor is at most this (at most 1/32 of its correction taken with k = 1/2) is stuck
# like a dropped one: what its correction asks for cannot be taken, so it does not hold the run open
STUCK_FACTOR = 1.0 / 16.0


def merit(ev: Evaluation, length_scale_m: float, excess_weight: float = 1.0) -> float:
    """What the line search decreases: ``sum_i |F_i|^2 + |T_i / l|^2 + |w x_i / l|^2`` over frames, N^2.

    ``F, T`` the root residual force and torque, ``x`` the torque above the limits, ``w`` its weight.
    """
    force, torque, over = merit_sums(ev.root_residual, ev.torque_excess)  # NumPy's np.sum of each, bit for bit
    return float(force + torque / length_scale_m ** 2 + over * (excess_weight / length_scale_m) ** 2)


@dataclass(frozen=True)
class PassOutcome:
    """What one pass did.

    Attributes:
        record: The iteration record (None when the pass stopped before making one).
        settled: The correction is below epsilon, or no step lowered the merit.
        diverged: The correction stopped being finite.
    """

    record: IterationRecord | None
    settled: bool = False
    diverged: bool = False


class Relaxation:
    """One optimization: the fixed data (schedule, targets, integrator, workspaces) and the current motion."""

    def __init__(self, kin: KinematicModel, motion: Motion, contacts: ContactSchedule | None,
                 options: OptimizeOptions, relaxation: float) -> None:
        """Prepare the optimization and evaluate the (polished) start.

        Args:
            kin: The kinematic model.
            motion: The motion to optimize.
            contacts: The contact schedule, or None to detect it.
            options: Settings (already checked).
            relaxation: ``k``.
        """
        self.kin, self.options, self.k = kin, options, relaxation
        Q = validate_configurations(kin, motion.Q)
        self.fps, F = motion.fps, motion.n_frames
        if contacts is None:
            contacts = detect_contacts_at_keys(kin, motion.with_Q(Q)) if motion.key_indices.size >= 2 \
                else detect_contacts(kin, Q, self.fps)
        if contacts.n_frames != F:
            raise InputError(f"contact schedule has {contacts.n_frames} frames; the motion has {F}")
        self.schedule = contacts
        self.layout = layout = joint_layout(kin)
        self._groups = joint_groups(kin.model)  # the joints of the compiled integrate
        character = kin.character
        self.up, self.ground = character.up_vector, character.environment.ground_height_m
        weight = character.total_mass_kg * character.environment.gravity_mps2
        self.tol_f = 0.01 * weight if options.residual_tolerance_force_N is None \
            else options.residual_tolerance_force_N
        self.tol_t = 0.01 * weight if options.residual_tolerance_torque_Nm is None \
            else options.residual_tolerance_torque_Nm
        self.held = motion.key_mask.copy() if options.keys == "keep" else np.zeros(F, dtype=bool)
        self.free = ~self.held
        self.integrator = HeldIntegrator(self.held, smallest=options.joint_proximity)
        self.joint_weights = np.where(self.held, options.held_weight, 1.0)
        self.in_contact = contacts.active.any(axis=1)
        self.segments = segments(self.free, self.in_contact)
        # passes use the single weighted limit solve (smooth in the motion, fast); the final evaluation
        # (and compute_metrics) also moves the limit rows' aims until no joint is over (friction._limit_rows)
        self.evaluator = Evaluator(kin, layout, contacts, replace(options.distribution, limit_updates=0),
                                   options.torque_margin)
        self.final_evaluator = Evaluator(kin, layout, contacts, options.distribution,
                                         workspace=self.evaluator.workspace)
        self.on_ground = ground_points(contacts.points)
        at_keys = contact_positions(kin, Q, contacts.points, data=self.evaluator.workspace.data)  # no new pin.Data
        self.targets = planted_targets(contacts, at_keys, motion.key_mask,
                                       self.up, surface_heights(kin, contacts.points))
        self.h = 1.0 / self.fps
        self.ell = options.distribution.length_scale_m
        self.root = slice(layout.root_v, layout.root_v + 6) if layout.has_free_root else slice(0, 0)
        self.joints = np.ones(kin.nv, dtype=bool)
        self.joints[self.root] = False
        self.joint_v = np.flatnonzero(self.joints)
        self.Q = polish(self, Q)
        self.slot = 0
        self.ev = self.evaluator.evaluate(self.Q, self.fps, slot=self.slot)
        self.phi = merit(self.ev, self.ell, options.excess_weight)
        self.damping = 1.0  # multiplies the root step's proximity: Levenberg-Marquardt on passes that fail
        self.stuck = np.zeros(F, dtype=bool)  # frames of the segments the last pass dropped or barely moved
        self._stuck_sq = 0.0  # this pass's correction over those frames (for the record)
        self._last_step = None  # (unrelaxed correction, (S,) plain whole step taken) of the last accepted pass
        self.repairs = ()  # the torque-limit repair's rounds (see :mod:`.limit_repair`), filled by finish
        self._merits = (self.ev, frame_merits(self.ev, self.ell, options.excess_weight))  # of the last trial

    # ----------------------------------------------------------------- the unrelaxed correction

    def correction(self, ev: Evaluation, projector: Projector) -> np.ndarray:
        """The unrelaxed position correction ``dx*`` (F, nv): root rows in world axes.

        ``projector`` holds the contact rows of the same evaluation (for the record); joint
        corrections keep the planted points of every frame, held ones included, still (``J da = 0``).
        """
        kin, opt, F, h = self.kin, self.options, self.Q.shape[0], self.h
        sw = ev.sweep
        saturated = ev.force_rows & self.joints
        dx = np.zeros((F, kin.nv))
        if opt.dynamics == "forward" or saturated.any():
            rows = ev.force_rows if opt.dynamics == "forward" else saturated
            planted = contact_rows(sw.J_points, sw.p_points, self.targets, np.ones(F, dtype=bool), self.up,
                                   self.ground, self.on_ground, ground=False)
            da = acceleration_correction(ev.delta, sw.M, sw.factor, rows, planted, opt.dynamics)
            dx = self.integrator.solve(h * h * da, self.joint_weights)
        if self.layout.has_free_root:
            dx[:, self.root] = root_correction(self, ev, saturated[:, self.joints])
        return dx

    # ----------------------------------------------------------------- applying a step

    def _to_local(self, dx: np.ndarray, R_root: np.ndarray) -> np.ndarray:
        """Root rows from world axes to the root frame (Pinocchio's tangent), in place."""
        if self.layout.has_free_root:
            r = self.layout.root_v
            for s in (slice(r, r + 3), slice(r + 3, r + 6)):
                dx[:, s] = (R_root.transpose(0, 2, 1) @ dx[:, s, None])[..., 0]
        return dx

    def _integrate(self, Q: np.ndarray, dx: np.ndarray, *, only: np.ndarray | None = None,
                   rest: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``integrate(q_i, dx_i)`` on free frames, then the range clamp; also which coordinates it clamped.

        With ``only`` (F,) and ``rest = (Q_out, clamped)`` of an earlier call whose ``dx`` agreed outside
        ``only``, only those frames are computed (each frame's result depends on its own ``q, dx`` alone).
        """
        frames = np.flatnonzero(self.free if only is None else self.free & only)
        out = Q.copy() if rest is None else rest[0].copy()
        clamped = np.zeros((Q.shape[0], self.kin.nv), dtype=bool) if rest is None else rest[1].copy()
        integrate_and_clamp(self.layout, self.kin.model, self._groups, Q, dx, frames, out, clamped)
        return out, clamped

    def _projector(self, sw, locked: np.ndarray | None = None) -> Projector:
        rows = contact_rows(sw.J_points, sw.p_points, self.targets, self.free, self.up, self.ground, self.on_ground)
        metric = sw.factor if self.options.projection_stiffness is None \
            else 1.0 / (np.einsum("fii->fi", sw.M) + self.options.projection_stiffness)
        return Projector(rows, metric, locked)

    def iterate(self, it: int, eps: float) -> PassOutcome:
        """One pass: correction, relaxed and projected step, line search on the merit.

        Args:
            it: The pass number (for the record).
            eps: Stop threshold on the unrelaxed correction.

        Returns:
            What happened; the state moves to the accepted motion.
        """
        opt, ev = self.options, self.ev
        projector = self._projector(ev.sweep, self.locked)
        dx_full = self.correction(ev, projector)
        total = square_sum(dx_full)
        if not np.isfinite(total):
            return PassOutcome(None, diverged=True)
        # a segment the last pass dropped is at a minimum of its window's merit along its correction, one it
        # moved by at most STUCK_FACTOR nearly so: what it still asks for cannot be taken, so it does not hold
        # the run open (it is still recorded)
        corr = float(np.sum(dx_full[~self.stuck] ** 2)) if self.stuck.any() else total
        self._stuck_sq = total - corr
        if corr < eps and self.damping == 1.0:  # a damped correction is small because it is damped
            return PassOutcome(self._record(it, corr, 0.0, projector.rows.worst_m), settled=True)
        # every segment of free frames backtracks on its own window of the merit (see :mod:`.line_search`)
        seg = self.segments
        base = self.k * dx_full
        last_step, self._last_step = self._last_step, None
        boost = None  # the tail extrapolation (see :mod:`.tail`)
        if opt.tail_extrapolation and last_step is not None and total < TAIL_GATE * eps:
            boost = tail_boost(seg.index, seg.count, last_step[0], last_step[1], dx_full)
        parts = (~self.joints, self.joints)
        caps, sizes = [], []
        extents, largest = np.empty(2), np.empty((2, seg.count))  # each part's largest |base|: overall, per segment
        step_extents(base, self.joints, seg.index, seg.count, extents, largest)
        for j in range(2):
            biggest = float(extents[j])
            caps.append(opt.max_step / biggest if biggest > opt.max_step else np.inf)
            sizes.append(largest[j] * min(caps[-1], 1.0))
        # a segment whose joints' part is at most 1 % of its root's does not try the step without it
        search = Backtracking(seg.count, opt.line_search_steps, minor=sizes[1] <= MINOR_JOINT_SHARE * sizes[0],
                              boost=boost)
        now = seg.windows(self._merits[1] if self._merits[0] is ev else frame_merits(ev, self.ell, opt.excess_weight))
        last = None  # (factors, Q, clamped, evaluation) of the last finite try: a retry redoes the segments that moved
        while True:
            factors = search.factors
            step = np.empty_like(base)  # each part of each segment's frames times min(its factor, the part's cap)
            scaled_step(base, self.joints, seg.index, factors, np.array(caps), step)
            moved = None if last is None else seg.per_frame(np.any(factors != last[0], axis=1) * 1.0) > 0.0
            Q_try, clamped = self._integrate(self.Q, projector.apply(self._to_local(step, ev.sweep.R_root)),
                                             only=moved, rest=None if last is None else last[1:3])
            # a dropped segment keeps its frames as they are (not even the projection's contact repair)
            if search.dropped.any():
                still = seg.per_frame(search.dropped.astype(float)) > 0.0
                Q_try[still], clamped[still] = self.Q[still], self.locked[still]
            else:
                still = np.zeros(self.Q.shape[0], dtype=bool)
            if all_finite(Q_try):
                ev_try = self.evaluator.evaluate(Q_try, self.fps, slot=1 - self.slot,
                                                 like=None if last is None else (last[3], last[1]))
                last = (factors, Q_try, clamped, ev_try)
                phi_try = merit(ev_try, self.ell, opt.excess_weight)
                self._merits = (ev_try, frame_merits(ev_try, self.ell, opt.excess_weight))
                ok = seg.windows(self._merits[1]) < now
            else:
                phi_try, ok = np.inf, np.zeros(seg.count, dtype=bool)
            if phi_try < self.phi and (ok | search.dropped).all() and factors.any():
                record = self._record(it, corr, float(factors[:, 0].max()) * self.k, projector.rows.worst_m)
                self.Q, self.ev, self.phi, self.slot = Q_try, ev_try, phi_try, 1 - self.slot
                self.locked = clamped
                self.stuck = still | (seg.index >= 0) & (seg.per_frame(factors.max(axis=1)) <= STUCK_FACTOR)
                self._last_step = (dx_full, (factors[:, 0] == 1.0) & (factors[:, 1] == 1.0))
                self.damping = max(1.0, self.damping / DAMPING_DOWN)
                return PassOutcome(record)
            previous = search.factors
            search.update(ok)
            if (search.factors == previous).all():  # nothing moved: the same combination again
                break
        # no combination of segment steps lowered the merit: the plain global search (one factor for all)
        alpha = 1.0
        for _ in range(opt.line_search_steps + 1):
            step = base.copy()
            for j, part in enumerate(parts):
                step[:, part] *= min(alpha, caps[j])
            Q_try, clamped = self._integrate(self.Q, projector.apply(self._to_local(step, ev.sweep.R_root)))
            if np.all(np.isfinite(Q_try)):
                ev_try = self.evaluator.evaluate(Q_try, self.fps, slot=1 - self.slot)
                phi_try = merit(ev_try, self.ell, opt.excess_weight)
                if phi_try < self.phi:
                    record = self._record(it, corr, alpha * self.k, projector.rows.worst_m)
                    self.Q, self.ev, self.phi, self.slot = Q_try, ev_try, phi_try, 1 - self.slot
                    self.locked, self.stuck = clamped, np.zeros_like(self.stuck)
                    self.damping = max(1.0, self.damping / DAMPING_DOWN)
                    return PassOutcome(record)
            alpha *= 0.5
        # no step lowered the merit: keep the motion and damp the next root step (a shorter step, turned
        # towards the merit's descent), until the damping reaches its cap
        if self.damping < DAMPING_CAP:
            self.damping *= DAMPING_UP
            return PassOutcome(self._record(it, corr, 0.0, projector.rows.worst_m))
        return PassOutcome(self._record(it, corr, 0.0, projector.rows.worst_m), settled=True)

    def _record(self, it: int, corr: float, step: float, contact_error: float) -> IterationRecord:
        force, torque, over = rms_norms(self.ev.root_residual, self.ev.torque_excess)
        return IterationRecord(it, corr, step, self.phi, force, torque, over, contact_error, self._stuck_sq)
