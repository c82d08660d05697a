"""Extrapolating the tail of the relaxation: each segment's step is stretched to where its correction heads.

Near convergence a pass is a linear contraction: with the plain step ``k d_n``
the next unrelaxed correction of a segment is, nearly, the last one scaled,
``d_{n+1} ~ rho d_n`` (``0 < rho < 1``). The steps still to come then add up to

    k d_n (1 + rho + rho^2 + ...) = k d_n / (1 - rho),

so the segment's first candidate of the line search is its plain step times
``b = min(1 / (1 - rho), BOOST_CAP)`` (Aitken's delta-squared extrapolation,
one ratio per segment), and the usual candidates ``(1, 1), (1, 0), (1/2, 1/2),
...`` follow if that does not lower its window's merit. ``rho`` is the least
squares ratio of two successive corrections over the segment's frames,

    rho = <d_n, d_{n-1}> / |d_{n-1}|^2,

trusted only when

* the run is in its tail: ``C < TAIL_GATE * epsilon`` (far from convergence the
  corrections do not contract geometrically, and the chaotic backflip, whose
  ``C`` never falls below 5e-3, is left exactly as the plain relaxation runs it);
* the segment's previous step was its plain whole step (factor 1 on root and
  joints, not itself extrapolated: the ratio after a stretched step is not the
  contraction's);
* the two corrections point the same way, ``cos > ALIGNMENT``, and ``0 < rho < 1``.

Measured on the benchmark's 30-frame walk: 29 passes to ``C < 1e-6`` without,
17 with (docs/motion.md, "Tail extrapolation").
"""

from __future__ import annotations

import numpy as np

TAIL_GATE = 100.0  # extrapolate once C < TAIL_GATE * epsilon
BOOST_CAP = 8.0  # the largest stretch of a step (rho = 7/8)
ALIGNMENT = 0.9  # smallest cosine between two successive corrections of a segment


def tail_boost(index: np.ndarray, count: int, d_prev: np.ndarray, plain_prev: np.ndarray,
               d_now: np.ndarray) -> np.ndarray:
    """Each segment's stretch of its first step candidate.

    Args:
        index: (F,) segment of each frame, -1 for held frames.
        count: Number of segments ``S``.
        d_prev: (F, nv) the previous pass's unrelaxed correction.
        plain_prev: (S,) the previous pass took the segment's plain whole step (factor 1 on both parts).
        d_now: (F, nv) this pass's unrelaxed correction.

    Returns:
        (S,) ``b >= 1``; 1 where the segment is not in a geometric tail.
    """
    inside = index >= 0
    seg = index[inside]
    a, b = d_prev[inside], d_now[inside]
    cross = np.bincount(seg, np.einsum("ij,ij->i", a, b), count)
    before = np.bincount(seg, np.einsum("ij,ij->i", a, a), count)
    after = np.bincount(seg, np.einsum("ij,ij->i", b, b), count)
    tiny = np.finfo(float).tiny
    rho = cross / np.maximum(before, tiny)
    aligned = cross > ALIGNMENT * np.sqrt(before * after)
    trusted = plain_prev & aligned & (rho > 0.0) & (rho < 1.0)
    return np.where(trusted, np.minimum(1.0 / (1.0 - np.where(trusted, rho, 0.0)), BOOST_CAP), 1.0)
