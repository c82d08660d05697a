"""One prioritized SR-inverse step with the joint ranges held by clamping and re-solving.

Level by level (highest first), the level's step is solved in the null space
of the levels above (:mod:`~modan_usd.solvers.ik.sr_inverse`). The
configuration it would reach is computed exactly (``pin.integrate``) and
checked against the range box; every limit coordinate it would push out is
clamped at its bound and the level is solved again, so that the other joints
take over instead of the step being cut (Baerlocher & Boulic 2004). Clamps
found at a level bind that level and the ones below, never those above.

A clamp is a row ``L_i dq = bound_i - c_i`` (``L`` from
:meth:`~modan_usd.solvers.ik.limits.JointLimits.rows`) placed above the
level's own rows. When the level is the only one, the same clamp is applied
more cheaply as a fixed column: a revolute joint's column is removed, and a
spherical joint's three columns are first expressed in rotation-vector
increments (``omega = Jr(c) du``, ``Jr`` the right Jacobian of SO(3), so that
``dc = du`` exactly to first order) and the clamped components removed.

Clamps are warm-started from the previous iteration (those still at their
bounds; on a cold start, every coordinate resting at a bound) and released
when their Lagrange multiplier says that the bound pulls rather than pushes,
so a joint resting at its limit costs no extra solve per iteration and never
sticks there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from modan_usd.solvers.ik import kernels
from modan_usd.solvers.ik.limits import JointLimits
from modan_usd.solvers.ik.sr_inverse import DlsSolver, project_out, start_vector

# Coordinates further than this outside their range (rad) are clamped.
LIMIT_SLACK = 1e-10
# Multipliers below this (relative) do not release a clamp.
RELEASE_TOLERANCE = 1e-12

Clamps = dict[int, tuple[float, int]]  # limit coordinate -> (bound, level number)


@dataclass
class StepResult:
    """What one step produced (mutable, internal).

    Attributes:
        q_trial: (nq,) configuration reached by the unscaled step.
        c_trial: Its limit coordinates (``None`` without limits).
        y: (nv,) step in weighted coordinates ``W^(1/2) dq``.
        clamps: Clamps used (to warm-start the next step).
        lambda2: Largest damping used, m^2.
        parts: Each active level's contribution to ``y`` (they sum to ``y``); every
            partial sum was checked against the joint ranges.
    """

    q_trial: np.ndarray
    c_trial: np.ndarray | None
    y: np.ndarray
    clamps: Clamps
    lambda2: float
    parts: list[np.ndarray]


class PrioritizedStep:
    """The step of :mod:`~modan_usd.solvers.ik.prioritized` for one compiled problem."""

    def __init__(self, model: pin.Model, winv_sqrt: np.ndarray, limits: JointLimits | None,
                 level_numbers: tuple[int, ...], threshold: float, max_damping: float) -> None:
        self.model = model
        self.nv = int(model.nv)
        self.winv = winv_sqrt
        self.limits = limits
        self.level_numbers = level_numbers
        self.dls = [DlsSolver(threshold, max_damping) for _ in level_numbers]
        self._clamp_dls = DlsSolver(threshold, max_damping)
        self._max_rounds = 2 * (limits.size if limits is not None else 0) + 2
        self._chord: tuple | None = None
        self._winv_list = winv_sqrt.tolist()
        self._fix_layout: tuple | None = None
        # the single-level kernel's buffers per row count, and the fixed-column arrays of an empty clamp set
        self._buffers: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._no_clamps = (np.zeros(0, dtype=np.intp), np.ones(self.nv), np.zeros(0), np.zeros(0, dtype=np.intp),
                           np.zeros((0, 3, 3)), np.zeros(0))
        self.last_trial: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        self.last_step = 0.0
        if limits is not None:
            self._at_index = np.zeros(limits.size, dtype=np.intp)
            self._low_tol = limits.low + 1e-9
            self._high_tol = limits.high - 1e-9
            self._lo = limits.low - LIMIT_SLACK
            self._hi = limits.high + LIMIT_SLACK

    # -- helpers -----------------------------------------------------------------------------------------------
    def _trial(self, q: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        dq = np.empty(self.nv)
        self.last_step = kernels.joint_step(self.winv, y, dq)  # max |dq|, reused by the caller for the step size
        self.last_trial = (y, dq)
        q_new = pin.integrate(self.model, q, dq)
        return q_new, (self.limits.coordinates(q_new) if self.limits is not None else None)

    def _new_violations(self, c_trial: np.ndarray, taken: dict, mine: dict) -> list[int]:
        """Coordinates beyond their range by more than the slack and not clamped yet."""
        if not kernels.count_outside(c_trial, self._lo, self._hi):
            return []
        out = (c_trial < self._lo) | (c_trial > self._hi)
        return [i for i in out.nonzero()[0].tolist() if i not in taken and i not in mine]

    def _bound(self, i: int, c_trial: np.ndarray) -> float:
        high = self.limits.high_list[i]  # type: ignore[union-attr]
        return high if c_trial[i] > high else self.limits.low_list[i]  # type: ignore[union-attr]

    # -- the step ----------------------------------------------------------------------------------------------
    def step(self, q: np.ndarray, c: np.ndarray | None, mats: list[tuple[np.ndarray, np.ndarray] | None],
             mu: float, warm: Clamps) -> StepResult:
        """One step from ``q`` (limit coordinates ``c``), trust damping ``mu`` (m^2), warm clamps."""
        active = [k for k, m in enumerate(mats) if m is not None]
        self._chord = None
        if len(active) == 1 and self.limits is not None:
            return self._single_level(q, c, active[0], mats[active[0]], mu, warm)  # type: ignore[arg-type]
        return self._levels(q, c, active, mats, mu, warm)

    def _single_level(self, q: np.ndarray, c: np.ndarray, k: int, mat: tuple[np.ndarray, np.ndarray], mu: float,
                      warm: Clamps) -> StepResult:
        """Fast path for one level: clamps as fixed columns, each solve one compiled call."""
        A, e = mat
        level = self.level_numbers[k]
        dls = self.dls[k]
        mine = {i: b for i, (b, lvl) in warm.items() if lvl == level}
        if not warm:
            mine = self._guess_clamps(c)
        m = A.shape[0]
        buffers = self._buffers.get(m)
        if buffers is None:
            buffers = self._buffers[m] = (np.zeros((m, self.nv)), np.zeros((m, m)), np.zeros((m, m)))
        A2, G, L = buffers
        x = dls._warm
        x = np.array(start_vector(m)) if x is None or x.shape[0] != m else x.copy()
        released: set[int] = set()
        fixed = self._no_clamps
        for _ in range(self._max_rounds):
            fixed = self._fixed_columns(c, mine, level) if mine else self._no_clamps
            cols, keep, y_fix, sph_first, sph_Jr, sides = fixed
            y = np.empty(self.nv)
            g = np.empty(cols.shape[0])
            lam2, sigma, ok = kernels.solve_single(A, e, mu, x, dls.threshold, dls.max_damping, keep, cols, y_fix,
                                                   sph_first, sph_Jr, A2, G, L, y, g)
            dls.last_lambda2, dls.last_sigma_min = lam2, sigma
            dls._warm = x if ok else None
            if not ok:
                x = np.array(start_vector(m))
            q_trial, c_trial = self._trial(q, y)
            new = self._new_violations(c_trial, {}, mine)  # type: ignore[arg-type]
            if new:
                for i in new:
                    mine[i] = self._bound(i, c_trial)  # type: ignore[arg-type]
                continue
            if cols.shape[0] and kernels.count_pulling(sides, g, RELEASE_TOLERANCE):
                free = [i for i, side, gi in zip(mine, sides.tolist(), g.tolist(), strict=True)
                        if side * gi > RELEASE_TOLERANCE and i not in released]
                if free:
                    for i in free:
                        del mine[i]
                        released.add(i)
                    continue
            break
        self._chord = (k, m, fixed)
        layout = self._fix_layout
        if mine and layout is not None and layout[0] == tuple(mine.items()) and layout[-1][0] == level:
            clamps = dict(layout[-1][1])  # the clamp set of the last layout: its dict made once
        else:
            clamps = {i: (b, level) for i, b in mine.items()}
        return StepResult(q_trial, c_trial, y, clamps, dls.last_lambda2, [y])

    @property
    def chord_level(self) -> int | None:
        """Index of the level of the last step if it was a single-level one (see :meth:`chord`), else ``None``."""
        return None if self._chord is None else self._chord[0]

    def chord(self, e_new: np.ndarray) -> np.ndarray | None:
        """A simplified-Newton correction of the last single-level step: same Jacobian, same factorization.

        After the step ``y`` from ``q`` reached ``q (+) y`` with error ``e_new``,
        ``y + chord(e_new)`` from ``q`` is the frozen-Jacobian Newton step that
        also corrects most of the second-order error (the model's curvature,
        e.g. a joint's rotation arcs), at the cost of one back-substitution.
        Clamped coordinates do not move.

        Returns:
            (nv,) correction in weighted coordinates, or ``None`` when the last
            step was not a single-level one or the rows changed.
        """
        if self._chord is None:
            return None
        _, m, (cols, _, _, sph_first, sph_Jr, _) = self._chord
        if e_new.shape[0] != m:
            return None
        A2, _, L = self._buffers[m]
        delta = np.empty(self.nv)
        kernels.chord_single(A2, L, m, e_new, cols, sph_first, sph_Jr, delta)
        return delta

    def _guess_clamps(self, c: np.ndarray) -> dict[int, float]:
        """Cold start: every coordinate resting at a bound starts clamped there.

        A guess of the active set (the multiplier test releases the ones the
        solution pulls inwards), which saves a re-solve in the common case of
        straight knees and elbows at rest.
        """
        index = self._at_index
        n = kernels.at_bounds(c, self._low_tol, self._high_tol, index)
        if not n:
            return {}
        low_list, high_list = self.limits.low_list, self.limits.high_list  # type: ignore[union-attr]
        return {(i if i >= 0 else -1 - i): (low_list[i] if i >= 0 else high_list[-1 - i]) for i in index[:n].tolist()}

    def _fixed_columns(self, c: np.ndarray, mine: dict[int, float], level: int) -> tuple:
        """The clamped coordinates as fixed columns, for :func:`~modan_usd.solvers.ik.kernels.solve_single`.

        Returns:
            ``(cols, keep, y_fix, sph_first, sph_Jr, sides)``: the fixed columns, the (nv,) 0/1 mask of the
            free ones, the fixed weighted steps (``(bound - c_i) / w_i``, in rotation-vector increments for a
            spherical joint), the first column and right Jacobian ``Jr(c)`` of every spherical joint with a
            clamped component (its columns are expressed in ``du``, ``omega = Jr du``), and +1 / -1 for an upper /
            lower bound per clamp.
        """
        key = tuple(mine.items())
        layout = self._fix_layout
        if layout is None or layout[0] != key or layout[-1][0] != level:  # a new clamp set: its layout, made once
            layout = self._fix_layout = (key, *self._clamp_layout(mine), (level, {i: (b, level) for i, b in key}))
        _, cols, clamped, bounds, weights, sides, sph_first, sph_coord, keep, _ = layout
        y_fix = np.empty(cols.shape[0])
        sph_Jr = np.empty((sph_first.shape[0], 3, 3))
        kernels.fixed_steps(c, clamped, bounds, weights, sph_coord, y_fix, sph_Jr)
        return cols, keep, y_fix, sph_first, sph_Jr, sides

    def _clamp_layout(self, mine: dict[int, float]) -> tuple:
        """The parts of :meth:`_fixed_columns` that depend only on the clamp set (indices and bounds)."""
        limits = self.limits
        first_list, size_list, v_list, high = limits.first_list, limits.size_list, limits.v_list, limits.high_list
        winv = self._winv_list
        seen: set[int] = set()
        spheres: list[tuple[slice, int]] = []
        cols: list[int] = []
        weights: list[float] = []
        sides: list[float] = []
        for i, bound in mine.items():
            col = v_list[i]
            if size_list[i] == 3:
                first = first_list[i]
                if first not in seen:
                    seen.add(first)
                    spheres.append((slice(first, first + 3), i - (col - first)))
            w = winv[col]
            cols.append(col)
            weights.append(w)
            sides.append(1.0 if bound >= high[i] else -1.0)
        keep = np.ones(self.nv)
        keep[cols] = 0.0
        return (np.array(cols, dtype=np.intp), np.array(list(mine), dtype=np.intp), np.array(list(mine.values())),
                np.array(weights), np.array(sides), np.array([S.start for S, _ in spheres], dtype=np.intp),
                np.array([start for _, start in spheres], dtype=np.intp), keep)

    def _levels(self, q: np.ndarray, c: np.ndarray | None, active: list[int],
                mats: list[tuple[np.ndarray, np.ndarray] | None], mu: float, warm: Clamps) -> StepResult:
        """General path: strict priorities, clamps as rows above the level that caused them."""
        limits = self.limits
        y = np.zeros(self.nv)
        V: np.ndarray | None = None
        clamps: Clamps = {}
        lam2 = 0.0
        q_trial, c_trial = q, c
        parts: list[np.ndarray] = []
        for k in active:
            A, e = mats[k]  # type: ignore[misc]
            last = k == active[-1]
            level = self.level_numbers[k]
            dls = self.dls[k]
            mine = {i: b for i, (b, lvl) in warm.items() if lvl == level and i not in clamps}
            released: set[int] = set()
            for _ in range(self._max_rounds):
                Vk, y_base, block = V, y, None
                if mine:
                    block = self._clamp_block(c, mine, y, V)  # type: ignore[arg-type]
                    if block is not None:
                        y_base = y + block[2]
                        Vk = block[3] if V is None else np.vstack((V, block[3]))
                yt, Bt = dls.solve(project_out(A, Vk), e - A @ y_base, mu, want_basis=not last)
                y_try = y_base + yt
                if limits is None:
                    break
                q_trial, c_trial = self._trial(q, y_try)
                new = self._new_violations(c_trial, clamps, mine)  # type: ignore[arg-type]
                if new:
                    for i in new:
                        mine[i] = self._bound(i, c_trial)  # type: ignore[arg-type]
                    continue
                if block is not None:
                    free = [i for i in self._releasable(block, A, e, y_try, yt, dls.last_lambda2)
                            if i not in released]
                    if free:
                        for i in free:
                            del mine[i]
                            released.add(i)
                        continue
                break
            lam2 = max(lam2, dls.last_lambda2)
            parts.append(y_try - y)
            y = y_try
            clamps.update({i: (b, level) for i, b in mine.items()})
            if not last:
                V = Bt if Vk is None else np.vstack((Vk, Bt))
        if limits is None or not active:
            q_trial, c_trial = self._trial(q, y)
        return StepResult(q_trial, c_trial, y, clamps, lam2, parts)

    def capped(self, parts: list[np.ndarray], max_step: float) -> tuple[np.ndarray, bool]:
        """Scale a step so that no joint moves more than ``max_step``, the lowest levels first.

        The level scales are non-increasing from the highest level down, so the
        result is a convex combination of the start and the checked partial sums
        (the linearised joint ranges still hold), and a lower level's long step
        never shortens a higher level's.

        Returns:
            ``(y, scaled)``: the step in weighted coordinates and whether it changed.
        """
        winv = self.winv
        total = np.zeros(self.nv)
        alpha = 1.0
        scaled = False
        for part in parts:
            b = winv * part
            a_max = alpha
            up = b > 0.0
            down = b < 0.0
            if up.any():
                a_max = min(a_max, float(((max_step - total[up]) / b[up]).min()))
            if down.any():
                a_max = min(a_max, float(((max_step + total[down]) / -b[down]).min()))
            a_max = max(a_max, 0.0)
            if a_max < 1.0:
                scaled = True
            alpha = a_max
            total += alpha * b
        if not scaled:
            return sum(parts[1:], parts[0].copy()) if parts else np.zeros(self.nv), False
        return total / np.where(winv > 0.0, winv, 1.0), True

    def _clamp_block(self, c: np.ndarray, mine: dict[int, float], y: np.ndarray,
                     V: np.ndarray | None) -> tuple | None:
        """Rows that hold clamped coordinates at their bounds, in the null space of the higher levels.

        Returns:
            ``(indices, rows, y_clamp, basis, sides)``, or ``None`` when no
            clamped coordinate can move in that null space.
        """
        limits = self.limits
        idx = np.fromiter(mine, dtype=int, count=len(mine))
        bounds = np.fromiter(mine.values(), dtype=float, count=len(mine))
        Lw = limits.rows(c, idx, self.nv) * self.winv  # type: ignore[union-attr]
        Lt = project_out(Lw, V)
        if V is not None:
            keep = np.einsum("ij,ij->i", Lt, Lt) > 1e-12 * np.einsum("ij,ij->i", Lw, Lw) + 1e-24
            if not keep.all():
                if not keep.any():
                    return None
                idx, bounds, Lw, Lt = idx[keep], bounds[keep], Lw[keep], Lt[keep]
        target = bounds - c[idx] - Lw @ y
        yc, Bc = self._clamp_dls.solve(Lt, target, 0.0, want_basis=True, estimate=V is not None)
        sides = np.where(bounds >= limits.high[idx], 1.0, -1.0)  # type: ignore[union-attr]
        return idx, Lt, yc, Bc, sides

    def _releasable(self, block: tuple, A: np.ndarray, e: np.ndarray, y: np.ndarray, yt: np.ndarray,
                    lam2: float) -> list[int]:
        """Clamped coordinates whose bound pulls instead of pushes (wrong-signed multiplier)."""
        idx, Lt, _, _, sides = block
        g = A.T @ (A @ y - e)
        if lam2 > 0.0:
            g += lam2 * yt
        nu = lapack.dpotrs(self._clamp_dls.last_chol, Lt @ g, lower=1)[0]  # minus the multipliers
        return [int(i) for i in idx[sides * nu > RELEASE_TOLERANCE]]
