"""Compiled glue of one optimization pass (numba), bit for bit the NumPy expressions it replaces.

A pass makes a few dozen NumPy calls on (frames,) and (frames, nv) arrays whose overhead is more
than their arithmetic: the merit's and the record's sums of squares, the step's per-part sizes
and factors. The kernels here do each in one loop, in NumPy's order of operations:

* ``np.sum`` of a contiguous float array is a *pairwise* sum (:func:`numpy_sum`): blocks of at
  most 128 entries summed with eight partial sums (plainly below 8 entries), longer runs split in
  two halves at a multiple of 8 and added;
* ``np.sum(x, axis=-1)`` of a C-contiguous (n, K) array is that sum on each row;
* ``max`` and ``minimum`` are exact, and a product rounds once either way.

The tests compare each kernel with its NumPy expression for exact equality.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.line_search import _pairwise_sum


@njit(cache=True, nogil=True)
def numpy_sum(a: np.ndarray, start: int, n: int) -> float:
    """``np.sum(a[start:start + n])`` of non-negative contiguous 1-D ``a``, in NumPy's pairwise order.

    NumPy's recursion (a run of ``n > 128`` splits at ``half = n // 2 - (n // 2) % 8``, the halves'
    sums added) on an explicit stack: numba's cache does not load self-recursive functions.
    """
    if n <= 128:
        return _pairwise_sum(a[start:start + n], n)
    depth_max = 64  # a run halves at every level: 64 levels cover any array
    lo, size = np.empty(depth_max, dtype=np.int64), np.empty(depth_max, dtype=np.int64)
    half, left = np.empty(depth_max, dtype=np.int64), np.empty(depth_max)
    right_done = np.zeros(depth_max, dtype=np.bool_)
    lo[0], size[0], depth = start, n, 0
    value = 0.0
    descending = True
    while True:
        if descending:
            if size[depth] <= 128:  # a block: its sum goes up
                value = _pairwise_sum(a[lo[depth]:lo[depth] + size[depth]], size[depth])
                depth -= 1
                descending = False
            else:  # split: the left half first
                h = size[depth] // 2
                half[depth] = h - h % 8
                right_done[depth] = False
                lo[depth + 1], size[depth + 1] = lo[depth], half[depth]
                depth += 1
        elif depth < 0:
            return value
        elif not right_done[depth]:  # the left half's sum came up: now the right half
            left[depth], right_done[depth] = value, True
            lo[depth + 1], size[depth + 1] = lo[depth] + half[depth], size[depth] - half[depth]
            depth += 1
            descending = True
        else:  # both halves: their sum goes up
            value = left[depth] + value
            depth -= 1


@njit(cache=True, nogil=True)
def _square_sums(res: np.ndarray, excess: np.ndarray, rows: bool) -> tuple[float, float, float]:
    """The merit's three sums of squares (``rows=False``) or the record's three RMS norms (``rows=True``).

    ``rows=False``: ``np.sum(res[:, :3]**2), np.sum(res[:, 3:]**2), np.sum(excess**2)`` (each
    array's squares summed flat). ``rows=True``: ``sqrt(mean(sum(x * x, axis=-1)))`` of the same
    three arrays (row sums, then their mean).
    """
    F, nv = excess.shape
    sq = np.empty(max(F * max(nv, 3), 1))
    per_row = np.empty(max(F, 1))
    out = np.zeros(3)
    for part in range(3):
        width = nv if part == 2 else 3
        for f in range(F):
            for k in range(width):
                x = excess[f, k] if part == 2 else res[f, 3 * part + k]
                sq[f * width + k] = x * x
        if rows:
            for f in range(F):
                per_row[f] = numpy_sum(sq, f * width, width)
            out[part] = np.sqrt(numpy_sum(per_row, 0, F) / F)
        else:
            out[part] = numpy_sum(sq, 0, F * width)
    return out[0], out[1], out[2]


def _plain(res: np.ndarray, excess: np.ndarray) -> bool:
    """Whether the kernels' layout holds: C-contiguous float arrays, at least one frame."""
    return (res.shape[0] > 0 and res.dtype == np.float64 and excess.dtype == np.float64
            and res.flags.c_contiguous and excess.flags.c_contiguous)


def merit_sums(res: np.ndarray, excess: np.ndarray) -> tuple[float, float, float]:
    """``np.sum(res[:, :3]**2), np.sum(res[:, 3:]**2), np.sum(excess**2)`` bit for bit, in one pass.

    Args:
        res: (F, 6) root residual wrenches (force N, torque N m).
        excess: (F, nv) torques above the limits, N m.

    Returns:
        The three sums, N^2 and (N m)^2.
    """
    if not _plain(res, excess):
        return float(np.sum(res[:, :3] ** 2)), float(np.sum(res[:, 3:] ** 2)), float(np.sum(excess ** 2))
    return _square_sums(res, excess, False)


def rms_norms(res: np.ndarray, excess: np.ndarray) -> tuple[float, float, float]:
    """RMS over frames of the norms of ``res[:, :3]``, ``res[:, 3:]`` and ``excess`` rows, bit for bit.

    Each is ``float(np.sqrt(np.mean(np.sum(x * x, axis=-1))))``.

    Args:
        res: (F, 6) root residual wrenches (force N, torque N m).
        excess: (F, nv) torques above the limits, N m.

    Returns:
        Force (N), torque (N m) and excess (N m) RMS norms.
    """
    if not _plain(res, excess):
        return tuple(float(np.sqrt(np.mean(np.sum(x * x, axis=-1)))) for x in (res[:, :3], res[:, 3:], excess))
    return _square_sums(res, excess, True)


@njit(cache=True, nogil=True)
def _maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)``: ``a`` if ``a >= b`` or ``a`` is NaN, else ``b``."""
    return a if (a >= b or a != a) else b


@njit(cache=True, nogil=True)
def step_extents(base: np.ndarray, is_joint: np.ndarray, index: np.ndarray, count: int,
                 biggest: np.ndarray, largest: np.ndarray) -> None:
    """The largest ``|base|`` of the root's and the joints' coordinates, overall and per segment.

    ``biggest[p] = np.abs(base[:, part]).max(initial=0.0)`` and ``largest[p, s]`` the largest of
    ``np.abs(base[:, part]).max(axis=1, initial=0.0)`` over the frames of segment ``s`` (0 for none),
    ``part`` the root's columns (``p = 0``) or the joints' (``p = 1``).

    Args:
        base: (F, nv) the step.
        is_joint: (nv,) True on the joints' columns.
        index: (F,) segment of each frame, -1 for held frames.
        count: Number of segments.
        biggest: (2,) written.
        largest: (2, count) written.
    """
    biggest[:] = 0.0
    largest[:, :count] = 0.0
    for f in range(base.shape[0]):
        row = np.zeros(2)
        for c in range(base.shape[1]):
            p = 1 if is_joint[c] else 0
            row[p] = _maximum(row[p], abs(base[f, c]))
        for p in range(2):
            biggest[p] = _maximum(biggest[p], row[p])
            if index[f] >= 0:
                largest[p, index[f]] = _maximum(largest[p, index[f]], row[p])


@njit(cache=True, nogil=True)
def scaled_step(base: np.ndarray, is_joint: np.ndarray, index: np.ndarray, factors: np.ndarray,
                caps: np.ndarray, out: np.ndarray) -> None:
    """``out = base`` with each part's columns times ``np.minimum(segment factor, cap)`` (0 on held frames).

    Per frame ``f`` of segment ``s`` and part ``p`` (root 0, joints 1):
    ``out[f, c] = base[f, c] * min(factors[s, p], caps[p])``; a held frame's factor is 0.

    Args:
        base: (F, nv) the full step.
        is_joint: (nv,) True on the joints' columns.
        index: (F,) segment of each frame, -1 for held frames.
        factors: (S, 2) each segment's factors of the root's and the joints' parts.
        caps: (2,) the largest factor of each part.
        out: (F, nv) written.
    """
    for f in range(base.shape[0]):
        scale = np.empty(2)
        for p in range(2):
            a = factors[index[f], p] if index[f] >= 0 else 0.0
            scale[p] = a if (a <= caps[p] or a != a) else caps[p]
        for c in range(base.shape[1]):
            out[f, c] = base[f, c] * scale[1 if is_joint[c] else 0]


@njit(cache=True, nogil=True)
def _square_sum(x: np.ndarray) -> float:
    flat = x.ravel()
    sq = np.empty(flat.size)
    for i in range(flat.size):
        sq[i] = flat[i] * flat[i]
    return numpy_sum(sq, 0, sq.size)


def square_sum(x: np.ndarray) -> float:
    """``float(np.sum(x * x))`` bit for bit (one pass for a C-contiguous float array)."""
    if x.dtype != np.float64 or not x.flags.c_contiguous:
        return float(np.sum(x * x))
    return _square_sum(x)


@njit(cache=True, nogil=True)
def _all_finite(x: np.ndarray) -> bool:
    for v in x.ravel():
        if not np.isfinite(v):
            return False
    return True


def all_finite(x: np.ndarray) -> bool:
    """``bool(np.all(np.isfinite(x)))`` (one pass, stopping at the first non-finite entry)."""
    if x.dtype != np.float64 or not x.flags.c_contiguous:
        return bool(np.all(np.isfinite(x)))
    return _all_finite(x)
