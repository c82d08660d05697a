"""The contact polish: the planted points put on their targets, the ground points above the ground.

:func:`polish` repeats the inertia-weighted contact projection
(:mod:`.projection`) and the joint-range clamp until the contacts hold to
``contact_tolerance_m``: before the first pass, after the last, and after each
step of the torque-limit repair (:mod:`.limit_repair`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from modan_usd.solvers.motion.relaxation import Relaxation


def polish(run: Relaxation, Q: np.ndarray, *, lock: bool = False) -> np.ndarray:
    """Repeat the contact projection and the range clamp until the contacts hold.

    Args:
        run: The optimization (its evaluator's workspace, projector, integration and options).
        Q: (F, nq) configurations.
        lock: Lock the joints the clamp stopped at a range limit out of the next projections (the
            final polish: a foot whose ankle is at its limit is then put flat by the knee and hip).
            Such a repair can be near-singular, so each frame's step is then scaled to at most
            ``max_step`` per coordinate. Without it every projection may use every joint.

    Returns:
        The configurations with the smallest contact error seen.
    """
    zeros = np.zeros((Q.shape[0], run.kin.nv))
    locked = np.zeros_like(zeros, dtype=bool)
    best = (np.inf, Q)
    for step in range(run.options.polish_steps + 1):
        sw = run.evaluator.workspace.sweep(Q, zeros, zeros, forces=False)  # positions only: no RNEA
        projector = run._projector(sw, locked)
        worst = projector.rows.worst_m
        if worst < best[0]:
            best = (worst, Q)
        if worst <= run.options.contact_tolerance_m or step == run.options.polish_steps:
            break
        dx = projector.apply(zeros.copy())
        if lock:
            biggest = np.abs(dx).max(axis=1, initial=0.0)
            dx *= np.minimum(1.0, run.options.max_step / np.maximum(biggest, 1e-300))[:, None]
        Q, clamped = run._integrate(Q, dx)
        if lock:
            locked |= clamped
    run.locked = np.zeros_like(locked)
    return best[1]
