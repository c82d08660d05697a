"""The sweep's two buffer slots and the compiled bookkeeping between them (numba), see :mod:`.dynamics`.

A frame whose ``q`` one slot last saw is *kept* there; a frame the other slot last saw is *pulled*
from it. What a pass reads of a trial's sweep at once (the contact points, the root placements, the
centre of mass) is copied at the sweep; ``M``, its factors and ``M^-1`` only when that sweep's inertia
is first read (:meth:`SlotBuffers.settle`), since a trial the line search rejects never needs them.
A slot's pending pulls are settled before the slot they come from is swept again, so at most one
slot has any; a pull is a plain copy, so a frame's arrays are bit for bit the ones computing them
again would give.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def plan_frames(Q: np.ndarray, here: np.ndarray, other: np.ndarray, has_other: bool, other_inverted: np.ndarray,
                other_factored: np.ndarray, inverted: np.ndarray, factored: np.ndarray, pull_M: np.ndarray,
                pull_U: np.ndarray, pull_Minv: np.ndarray, fresh: np.ndarray, pulled: np.ndarray) -> tuple[int, int]:
    """Sort the frames of a sweep into kept, pulled and fresh ones, and mark what the slot owes.

    A frame is kept when ``Q[f] == here[f]`` (every coordinate, NaN never equal), pulled when not
    kept and ``Q[f] == other[f]`` (with ``has_other``), fresh otherwise. A fresh frame is neither
    inverted nor factored and owes nothing; a pulled one takes the other slot's flags and owes its
    ``M`` and, where the other slot has them, its factors and inverse; a kept frame is left as it is.

    Args:
        Q: (F, nq) configurations.
        here: (F, nq) those this slot last saw.
        other: (F, nq) those the other slot last saw (read with ``has_other`` only).
        has_other: Whether the other slot exists.
        other_inverted: (F,) the other slot's frames with ``M^-1``.
        other_factored: (F,) the other slot's frames with factors.
        inverted: (F,) this slot's, updated.
        factored: (F,) this slot's, updated.
        pull_M: (F,) frames whose ``M`` is still to copy from the other slot, updated.
        pull_U: (F,) frames whose factors are, updated.
        pull_Minv: (F,) frames whose ``M^-1`` is, updated.
        fresh: (F,) the fresh frames, ascending, written on the first ``n_fresh``.
        pulled: (F,) the pulled frames, ascending, written on the first ``n_pulled``.

    Returns:
        ``(n_fresh, n_pulled)``.
    """
    n_fresh, n_pulled = 0, 0
    for f in range(Q.shape[0]):
        same = True
        for k in range(Q.shape[1]):
            same &= Q[f, k] == here[f, k]
        if same:
            continue
        copy = has_other
        if copy:
            for k in range(Q.shape[1]):
                copy &= Q[f, k] == other[f, k]
        if copy:
            pulled[n_pulled] = f
            n_pulled += 1
            inverted[f], factored[f] = other_inverted[f], other_factored[f]
            pull_M[f], pull_U[f], pull_Minv[f] = True, other_factored[f], other_inverted[f]
        else:
            fresh[n_fresh] = f
            n_fresh += 1
            inverted[f], factored[f] = False, False
            pull_M[f], pull_U[f], pull_Minv[f] = False, False, False
    return n_fresh, n_pulled


@njit(cache=True, nogil=True)
def pull_points(frames: np.ndarray, J_src: np.ndarray, p_src: np.ndarray, R_src: np.ndarray, t_src: np.ndarray,
                com_src: np.ndarray, J: np.ndarray, p: np.ndarray, R: np.ndarray, t: np.ndarray,
                com: np.ndarray) -> None:
    """Copy the contact points, root placements and centres of mass of ``frames`` from the other slot."""
    for f in frames:
        J[f] = J_src[f]
        p[f] = p_src[f]
        R[f] = R_src[f]
        t[f] = t_src[f]
        com[f] = com_src[f]


@njit(cache=True, nogil=True)
def pull_inertia(M_src: np.ndarray, U_src: np.ndarray, D_src: np.ndarray, Minv_src: np.ndarray, M: np.ndarray,
                 U: np.ndarray, D: np.ndarray, Minv: np.ndarray, pull_M: np.ndarray, pull_U: np.ndarray,
                 pull_Minv: np.ndarray) -> None:
    """Copy what the flags say a slot still owes from the other slot (``M``, ``U`` and ``D``, ``M^-1``); clear them."""
    for f in range(pull_M.shape[0]):
        if pull_M[f]:
            M[f] = M_src[f]
        if pull_U[f]:
            U[f] = U_src[f]
            D[f] = D_src[f]
        if pull_Minv[f]:
            Minv[f] = Minv_src[f]
        pull_M[f], pull_U[f], pull_Minv[f] = False, False, False


@njit(cache=True, nogil=True)
def store_rows(Q: np.ndarray, Q_rad: np.ndarray, fresh: np.ndarray, pulled: np.ndarray) -> None:
    """``Q_rad[f] = Q[f]`` on the fresh and the pulled frames."""
    for f in fresh:
        Q_rad[f] = Q[f]
    for f in pulled:
        Q_rad[f] = Q[f]


@njit(cache=True, nogil=True)
def missing_frames(Q: np.ndarray, Q_rad: np.ndarray, done: np.ndarray, todo: np.ndarray) -> int:
    """The frames not ``done`` into ``todo`` (ascending) and their count; -1 unless ``(Q == Q_rad).all()``."""
    for f in range(Q.shape[0]):
        for k in range(Q.shape[1]):
            if not Q[f, k] == Q_rad[f, k]:
                return -1
    n = 0
    for f in range(done.shape[0]):
        if not done[f]:
            todo[n] = f
            n += 1
    return n


class SlotBuffers:
    """One slot's reused arrays and the configurations (``Q_rad``, NaN = none) they were computed at.

    ``J_joints`` and ``P_joints`` hold each frame's joint Jacobians ``data.J`` (world axes at the origin)
    and joint placements (:func:`.joint_table` rows), from which the contact points' follow;
    ``inverted`` marks the frames whose ``Minv`` is computed, ``factored`` those whose ``U, D`` are;
    ``pull_M``, ``pull_U`` and ``pull_Minv`` those whose ``M``, factors, ``M^-1`` are still in the other
    slot (``source``), copied by :meth:`settle`.
    """

    def __init__(self, F: int, nq: int, nv: int, nj: int, P: int, *, inertia: bool = True) -> None:
        self.Q_rad = np.full((F, nq), np.nan)
        n = nv if inertia else 0
        self.M, self.Minv = np.empty((F, n, n)), np.empty((F, n, n))
        self.inverted = np.zeros(F, dtype=bool)
        self.U, self.D = np.broadcast_to(np.eye(n), (F, n, n)).copy(), np.empty((F, n))
        self.factored = np.zeros(F, dtype=bool)
        self.J_joints, self.P_joints = np.empty((F, 6, nv)), np.empty((F, nj, 12))
        self.J_points, self.p_points = np.empty((F, P, 3, nv)), np.empty((F, P, 3))
        self.R_root, self.p_root, self.com = np.empty((F, 3, 3)), np.empty((F, 3)), np.empty((F, 3))
        self.pull_M, self.pull_U, self.pull_Minv = (np.zeros(F, dtype=bool) for _ in range(3))
        self.fresh, self.pulled, self.todo = (np.empty(F, dtype=np.int64) for _ in range(3))  # frame lists
        self.source: SlotBuffers | None = None  # the slot the pending pulls come from (None: nothing pending)

    def plan(self, Q: np.ndarray, other: SlotBuffers | None) -> tuple[np.ndarray, np.ndarray]:
        """The fresh and the pulled frames of a sweep of ``Q`` into this slot (:func:`plan_frames`)."""
        there = self if other is None else other
        n_fresh, n_pulled = plan_frames(Q, self.Q_rad, there.Q_rad, other is not None, there.inverted,
                                        there.factored, self.inverted, self.factored, self.pull_M, self.pull_U,
                                        self.pull_Minv, self.fresh, self.pulled)
        if n_pulled:
            self.source = other
        return self.fresh[:n_fresh], self.pulled[:n_pulled]

    def settle(self) -> None:
        """Copy the pending pulls (``M``, factors, ``M^-1``) from the other slot."""
        src = self.source
        if src is not None:
            self.source = None
            pull_inertia(src.M, src.U, src.D, src.Minv, self.M, self.U, self.D, self.Minv, self.pull_M,
                         self.pull_U, self.pull_Minv)

    def drop_inverse(self, frames: np.ndarray | slice) -> None:
        """Mark some frames neither inverted nor factored (nor owed either)."""
        self.inverted[frames] = False
        self.factored[frames] = False
        self.pull_U[frames] = False
        self.pull_Minv[frames] = False
