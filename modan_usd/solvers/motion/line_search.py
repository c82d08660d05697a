"""The line search of a pass, segment by segment.

The merit of a motion is a sum over frames,

    phi = sum_i m_i,   m_i = |F_i|^2 + |T_i / l|^2 + |w x_i / l|^2,

and ``m_i`` depends only on frames ``i - 1, i, i + 1`` (the central finite
differences; the contact distribution, the projection and the range clamp
are per frame), the end frames' on one more (``a_0 = a_1`` reads frame 2,
``a_{F-1} = a_{F-2}`` frame ``F - 3``). A step's frames therefore split into *segments* that are
nearly independent: the runs of free frames between held frames (kept keys)
and between changes of contact state (stance and flight). A step that is
good for a flight and bad for a landing should not be halved everywhere: each
segment backtracks on its own window ``m_{a-1} + ... + m_b`` (its frames ``a..b-1``
and one frame on each side, and the end frame of the motion when the run comes
within two frames of it) through its candidate factors (:class:`Backtracking`)
until its window's merit decreases, or drops its step after the last. The
pass accepts the combination once every segment is decided and the total
merit decreases.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from numba import njit

from modan_usd.solvers.motion.evaluation import Evaluation


def frame_merits(ev: Evaluation, length_scale_m: float, excess_weight: float = 1.0) -> np.ndarray:
    """(F,) ``m_i = |F_i|^2 + |T_i / l|^2 + |w x_i / l|^2``, N^2 (their sum is the merit).

    One compiled pass (:func:`_frame_merits`), bit for bit the NumPy expression
    ``sum(F^2, 1) + sum(T^2, 1) / l^2 + sum(x^2, 1) (w / l)^2``.
    """
    res = np.ascontiguousarray(ev.root_residual, dtype=float)
    excess = np.ascontiguousarray(ev.torque_excess, dtype=float)
    if excess.shape[1] > 128:  # NumPy's pairwise sum splits longer rows
        return (np.sum(res[:, :3] ** 2, axis=1) + np.sum(res[:, 3:] ** 2, axis=1) / length_scale_m**2
                + np.sum(excess**2, axis=1) * (excess_weight / length_scale_m) ** 2)
    out = np.empty(res.shape[0])
    _frame_merits(res, excess, length_scale_m**2, (excess_weight / length_scale_m) ** 2, out)
    return out


@njit(cache=True, nogil=True)
def _pairwise_sum(a: np.ndarray, n: int) -> float:
    """``np.sum`` of non-negative ``a[:n]`` (n <= 128) in NumPy's order (eight partial sums from 8 entries on)."""
    if n < 8:
        s = 0.0
        for i in range(n):
            s += a[i]
        return 0.0 + s
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
        r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[i]
        i += 1
    return 0.0 + s


@njit(cache=True, nogil=True)
def _frame_merits(res: np.ndarray, excess: np.ndarray, l2: float, k2: float, out: np.ndarray) -> None:
    """``out_i = sum(res_i[:3]^2) + sum(res_i[3:]^2) / l2 + sum(excess_i^2) k2`` (NumPy's row sums)."""
    nv = excess.shape[1]
    sq = np.empty(max(nv, 3))
    for f in range(res.shape[0]):
        for d in range(3):
            sq[d] = res[f, d] * res[f, d]
        force = _pairwise_sum(sq, 3)
        for d in range(3):
            sq[d] = res[f, 3 + d] * res[f, 3 + d]
        torque = _pairwise_sum(sq, 3)
        for j in range(nv):
            sq[j] = excess[f, j] * excess[f, j]
        out[f] = (force + torque / l2) + _pairwise_sum(sq, nv) * k2


@njit(cache=True, nogil=True)
def _windows(m: np.ndarray, low: np.ndarray, high: np.ndarray, out: np.ndarray) -> None:
    """``cs[high] - cs[low]`` with ``cs = concatenate([[0.0], cumsum(m)])`` (``cumsum`` adds in order)."""
    cs = np.empty(m.size + 1)
    cs[0] = 0.0
    if m.size:
        cs[1] = m[0]
    for i in range(1, m.size):
        cs[i + 1] = cs[i] + m[i]
    for s in range(low.size):
        out[s] = cs[high[s]] - cs[low[s]]


@dataclass(frozen=True, eq=False)
class Segments:
    """Runs of free frames that backtrack on their own.

    Attributes:
        index: (F,) segment of each frame, -1 for held frames.
        low: (S,) first frame of each segment's merit window.
        high: (S,) one past its last frame.
    """

    index: np.ndarray
    low: np.ndarray
    high: np.ndarray

    @property
    def count(self) -> int:
        """Number of segments."""
        return int(self.low.size)

    def windows(self, m: np.ndarray) -> np.ndarray:
        """(S,) sum of the frame merits ``m`` (F,) over each segment's window.

        The differences of the running sum ``concatenate([[0], cumsum(m)])`` at the window ends, in one
        compiled pass (:func:`_windows`, bit for bit that expression).
        """
        out = np.empty(self.low.size)
        _windows(np.ascontiguousarray(m, dtype=float), self.low, self.high, out)
        return out

    def per_frame(self, factors: np.ndarray) -> np.ndarray:
        """(F,) each frame's segment factor (0 on held frames)."""
        return np.where(self.index >= 0, factors[np.maximum(self.index, 0)], 0.0)


def segments(free: np.ndarray, in_contact: np.ndarray) -> Segments:
    """Split the free frames at held frames and where the contact state changes.

    Args:
        free: (F,) frames the optimization may change.
        in_contact: (F,) frames with an active contact.

    Returns:
        The segments; each window reaches one frame beyond its run on each side, and the end frame when
        the run comes within two frames of it.
    """
    free = np.asarray(free, dtype=bool)
    F = free.size
    joined = free[:-1] & free[1:] & (in_contact[1:] == in_contact[:-1])  # frame i and i + 1 in one run
    starts = free & ~np.concatenate([[False], joined])
    ends = free & ~np.concatenate([joined, [False]])
    index = np.where(free, np.cumsum(starts) - 1, -1)
    first, last = np.flatnonzero(starts), np.flatnonzero(ends)
    # m_i depends on frames i - 1 .. i + 1, and the end frames' on one more (a_0 = a_1, a_{F-1} = a_{F-2})
    low = np.where(first <= 2, 0, first - 1)
    high = np.where(last >= F - 3, F, last + 2)
    return Segments(index, low, high)


@cache
def _candidates(halvings: int) -> np.ndarray:
    """The (2 n + 3, 2) candidate factors of :class:`Backtracking` (read-only, shared)."""
    scales = 0.5 ** np.arange(halvings + 1)
    out = np.concatenate([np.stack([scales, scales], 1), np.stack([scales, 0 * scales], 1)], axis=1).reshape(-1, 2)
    out = np.vstack([out, [0.0, 0.0]])
    out.setflags(write=False)
    return out


class Backtracking:
    """Each segment's step factors ``(a_root, a_joints)``, tried in order until its window's merit drops.

    The candidates are ``(1, 1), (1, 0), (1/2, 1/2), (1/2, 0), ...`` down to ``2^-n``, then ``(0, 0)``
    (the segment keeps its frames): the joints' part of a step (the torque-limit correction of
    :mod:`.correction`) is computed with the root's held fixed and can undo the root's gain, so a
    segment first drops it before halving. A segment whose joints' part is negligible (``minor``)
    skips the ``(a, 0)`` candidates: each would cost an evaluation of nearly the trial just rejected.
    """

    def __init__(self, count: int, halvings: int, *, minor: np.ndarray | None = None,
                 boost: np.ndarray | None = None) -> None:
        """Start every one of ``count`` segments at its first candidate; ``halvings`` is ``n``.

        ``minor`` (S,) marks the segments that skip the ``(a, 0)`` candidates (default none). ``boost``
        (S,) >= 1 (the tail extrapolation of :mod:`.tail`): a segment with ``b > 1`` first tries
        ``(b, b)``, then the usual candidates.
        """
        self.candidates = _candidates(halvings)
        self.at = np.zeros(count, dtype=int)
        self.skip = np.zeros(count, dtype=bool) if minor is None else np.asarray(minor, dtype=bool)
        self.decided = np.zeros(count, dtype=bool)
        self.boost = np.ones(count) if boost is None else np.array(boost, dtype=float)
        self.boosted = self.boost > 1.0  # still at the stretched first try

    @property
    def factors(self) -> np.ndarray:
        """(S, 2) current ``(a_root, a_joints)`` of every segment."""
        if self.boosted.any():
            return self.candidates[self.at] * np.where(self.boosted, self.boost, 1.0)[:, None]
        return self.candidates[self.at]

    def update(self, ok: np.ndarray) -> None:
        """Segments whose window did not improve in the combination just tried move to their next candidate.

        A segment is decided while its window improves; one that stops improving when its neighbours
        change (the windows share the frames at their ends) moves on again. Each segment only moves
        forward, so the search ends.
        """
        worse = ~ok & ~self.dropped
        stretched = worse & self.boosted  # a stretched step that failed: half as stretched, then the plain ones
        self.boost[stretched] *= 0.5
        self.boosted &= self.boost > 1.0
        worse &= ~stretched
        self.at[worse] += np.where(self.skip[worse] & (self.at[worse] % 2 == 0), 2, 1)  # (a, a) -> (a / 2, a / 2)
        self.decided = ok | self.dropped

    @property
    def dropped(self) -> np.ndarray:
        """(S,) segments at their last candidate (no step)."""
        return self.at == len(self.candidates) - 1
