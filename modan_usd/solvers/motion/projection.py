"""Holding planted contacts and the ground: targets and the inertia-weighted projection.

Planted targets: for each point and each run of frames where it is planted,
the target is its position on the run's key frames (linearly interpolated
between them, held constant beyond them): a point under a foot that rolls
onto its toes moves a few millimetres between keys, as the keys say. A run
with no key (a detected contact of a captured motion) is put at its mean
position, moved onto its support plane.

Projection (one Gauss-Newton step, per frame): given a correction ``dx`` of
the configuration, the smallest change ``delta`` in a metric ``W`` that makes
the constraint rows hold to first order,

    min_delta 1/2 delta^T W delta   s.t.   J (dx + delta) = -e,

``delta = W^-1 J^T (J W^-1 J^T + eps I)^-1 (-e - J dx)``. For accelerations
``W = M`` (Gauss's principle: the constrained accelerations); for positions
the optimizer uses ``W = diag(M) + c I``: the full kinetic metric would repair
a sliding foot by swinging the nearly massless toe and foot links, where
``c`` (kg m^2 per rad^2, kg per m^2) makes every coordinate cost something and
the repair falls on the legs. Rows: the three
world components of every planted point (``e`` its offset from the target),
and the up component of every other ground point below the ground (``e`` its
height below it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from modan_usd.solvers.motion.contacts import ContactSchedule, runs
from modan_usd.solvers.motion.inertia_factor import InertiaFactor
from modan_usd.solvers.motion.spd_kernels import SPDFactors, regularize_diagonal


def planted_targets(schedule: ContactSchedule, p_points: np.ndarray, anchors: np.ndarray, up: np.ndarray,
                    surface_m: np.ndarray) -> np.ndarray:
    """Target position of every planted point on every frame.

    Args:
        schedule: The contact schedule.
        p_points: (F, P, 3) point positions of the motion being optimized, m.
        anchors: (F,) frames whose positions the targets follow (the keys).
        up: (3,) unit up vector.
        surface_m: (P,) support height of each point along ``up``, m.

    Returns:
        (F, P, 3) targets, NaN where a point is not planted.
    """
    planted = schedule.planted
    targets = np.full(p_points.shape, np.nan)
    frames = np.arange(planted.shape[0])
    for p in range(planted.shape[1]):
        for a, b in runs(planted[:, p]):
            run = frames[a:b]
            at = run[anchors[a:b]]
            if at.size:
                for d in range(3):
                    targets[a:b, p, d] = np.interp(run, at, p_points[at, p, d])
            else:
                mean = p_points[a:b, p].mean(axis=0)
                targets[a:b, p] = mean - (mean @ up - surface_m[p]) * up
    return targets


@dataclass(frozen=True, eq=False)
class ConstraintRows:
    """Constraint rows of the frames that have any, packed (padding rows are zero).

    Attributes:
        frames: (T,) frame indices.
        J: (T, R, nv) rows.
        error: (T, R) current errors.
    """

    frames: np.ndarray
    J: np.ndarray
    error: np.ndarray

    @property
    def worst_m(self) -> float:
        """Largest absolute error, m (0 without rows)."""
        return float(np.abs(self.error).max(initial=0.0))


def up_index(up: np.ndarray) -> int:
    """Index of the world axis ``up`` is (the up vector of a character is always a world axis)."""
    return int(np.argmax(np.abs(up)))


@njit(cache=True, nogil=True)
def _rows(J_points: np.ndarray, p_points: np.ndarray, targets: np.ndarray, frames: np.ndarray, u: int,
          ground_m: float, on_ground: np.ndarray, ground: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    F, P, _, nv = J_points.shape
    count = np.zeros(F, dtype=np.int64)
    for f in range(F):
        if not frames[f]:
            continue
        for p in range(P):
            if not np.isnan(targets[f, p, 0]):
                count[f] += 3
            elif ground and on_ground[p] and p_points[f, p, u] - ground_m < 0.0:
                count[f] += 1
    todo = np.flatnonzero(count)
    width = count.max() if F else 0
    J = np.empty((todo.size, width, nv))  # every row written once: the points' rows, then zero padding
    error = np.zeros((todo.size, width))
    for t in range(todo.size):
        f = todo[t]
        r = 0
        for p in range(P):
            if not np.isnan(targets[f, p, 0]):
                for d in range(3):
                    for c in range(nv):
                        J[t, r, c] = J_points[f, p, d, c]
                    error[t, r] = p_points[f, p, d] - targets[f, p, d]
                    r += 1
            elif ground and on_ground[p] and p_points[f, p, u] - ground_m < 0.0:
                for c in range(nv):
                    J[t, r, c] = J_points[f, p, u, c]
                error[t, r] = p_points[f, p, u] - ground_m
                r += 1
        for k in range(r, width):
            for c in range(nv):
                J[t, k, c] = 0.0
    return todo, J, error


def contact_rows(J_points: np.ndarray, p_points: np.ndarray, targets: np.ndarray, frames: np.ndarray,
                 up: np.ndarray, ground_m: float, on_ground: np.ndarray, *, ground: bool = True) -> ConstraintRows:
    """Rows for planted points (3 each) and, if ``ground``, for ground points below the ground (1 each).

    Per frame the rows follow the points' order (a planted point's three world components, or a
    ground point's up component), packed to the front; frames with fewer rows are padded with zero
    rows (one compiled pass).

    Args:
        J_points: (F, P, 3, nv) point Jacobians, world axes.
        p_points: (F, P, 3) current point positions, m.
        targets: (F, P, 3) planted targets (NaN where not planted).
        frames: (F,) mask of the frames that may change.
        up: (3,) unit up vector (a world axis).
        ground_m: Ground height, m.
        on_ground: (P,) points that may not go below the ground.
        ground: Include the ground rows.

    Returns:
        The rows, packed per frame.
    """
    todo, J, error = _rows(J_points, p_points, targets, np.ascontiguousarray(frames, dtype=bool), up_index(up),
                           float(ground_m), np.ascontiguousarray(on_ground, dtype=bool), bool(ground))
    return ConstraintRows(todo, J, error)


class Projector:
    """The step that makes ``J x = -error`` (or ``J x = 0``) with the smallest change in a metric ``W``.

    Built once per set of rows and metric; :meth:`apply` is then a few products. With the metric
    ``M`` given by its factors ``M = U D U^T`` (:mod:`.inertia_factor`) no inverse is formed:
    ``J M^-1 J^T = Z Z^T`` with the rows ``Z = J U^-T D^-1/2`` (as sparse as ``J``), and a step
    ``M^-1 J^T mu = U^-T D^-1/2 Z^T mu`` is one sweep of one vector per frame.
    """

    def __init__(self, rows: ConstraintRows, Winv: np.ndarray | InertiaFactor,
                 locked: np.ndarray | None = None) -> None:
        """Factor the step.

        Args:
            rows: The constraint rows.
            Winv: The inverse metric: the factors of ``M``, (F, nv, nv) a dense inverse (e.g. ``M^-1``),
                or (F, nv) the diagonal of a diagonal one.
            locked: (F, nv) coordinates the step must not move (joints held at a range limit): the
                metric becomes ``P W^-1 P`` with ``P`` the projection onto the others.
        """
        self.rows, self.factor, self.keep = rows, None, None
        todo = rows.frames
        if todo.size == 0:
            return
        Jb = rows.J
        R = Jb.shape[1]
        keep = ~locked[todo] if locked is not None and locked.any() and locked[todo].any() else None
        if isinstance(Winv, InertiaFactor):
            self.factor, self.keep = Winv, keep
            self.Z = Winv.half_solve_rows(Jb if keep is None else Jb * keep[:, None, :], todo)
            S = self.Z @ self.Z.transpose(0, 2, 1)
        else:
            if Winv.ndim == 2:
                self.Y = Winv[todo][:, :, None] * Jb.transpose(0, 2, 1)
                if keep is not None:
                    self.Y = self.Y * keep[..., None]
            elif keep is None:
                self.Y = Winv[todo] @ Jb.transpose(0, 2, 1)
            else:
                self.Y = (Winv[todo] * keep[:, None, :] * keep[:, :, None]) @ Jb.transpose(0, 2, 1)
            S = Jb @ self.Y
        regularize_diagonal(S, float(R))
        self.S = SPDFactors(S)

    def apply(self, x: np.ndarray, *, use_error: bool = True) -> np.ndarray:
        """Add the step to ``x`` (F, nv) in place and return it."""
        todo = self.rows.frames
        if todo.size == 0:
            return x
        rhs = -(self.rows.J @ x[todo][..., None])[..., 0]
        if use_error:
            rhs -= self.rows.error
        mu = self.S.solve(rhs)
        if self.factor is None:
            x[todo] += (self.Y @ mu[..., None])[..., 0]
            return x
        step = self.factor.back_solve_rows((mu[:, None, :] @ self.Z)[:, 0], todo)
        x[todo] += step if self.keep is None else step * self.keep
        return x


def inertia_projection(x: np.ndarray, Winv: np.ndarray | InertiaFactor, rows: ConstraintRows, *,
                       use_error: bool = True) -> np.ndarray:
    """Smallest change of ``x`` in a metric ``W`` that makes ``J x = -error`` (or ``J x = 0``).

    Args:
        x: (F, nv) tangent vectors (positions or accelerations), changed in place and returned.
        Winv: The inverse metric, as :class:`Projector` takes it.
        rows: The constraint rows.
        use_error: Aim at ``-error`` (positions) or at zero (accelerations).

    Returns:
        ``x``.
    """
    return Projector(rows, Winv).apply(x, use_error=use_error)
