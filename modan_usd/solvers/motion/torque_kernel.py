"""Compiled torque split of an evaluation (numba): wanted, feasible and unexplained generalized forces.

One pass over the frames instead of a dozen NumPy calls and temporaries per evaluation
(:meth:`.evaluation.Evaluator.evaluate`); tested bit for bit against the NumPy expressions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def split_torques(remainder: np.ndarray, actuated: np.ndarray, limit: np.ndarray, root_v: int, tau_wanted: np.ndarray,
                  tau: np.ndarray, delta: np.ndarray, force_rows: np.ndarray) -> None:
    """``tau* = remainder`` on the actuated rows, ``tau = clip(tau*, -limit, limit)``, ``Delta = remainder - tau``.

    ``tau*`` and ``tau`` are zero on the other rows; ``force_rows`` marks the saturated joints
    (``|tau*| > |tau|``) and the six rows from ``root_v`` (none when ``root_v < 0``). The clip is
    NumPy's (``min(max(x, -l), l)``, NaN kept).

    Args:
        remainder: (F, nv) generalized force the contacts leave to the joints and the root.
        actuated: (K,) velocity indices of the actuated coordinates.
        limit: (K,) their torque limits, N m.
        root_v: First velocity index of the free root, or -1.
        tau_wanted: (F, nv) written.
        tau: (F, nv) written.
        delta: (F, nv) written.
        force_rows: (F, nv) bool, written.
    """
    F, nv = remainder.shape
    for f in range(F):
        for c in range(nv):
            tau_wanted[f, c] = 0.0
            tau[f, c] = 0.0
            force_rows[f, c] = False
        for k in range(actuated.shape[0]):
            c = actuated[k]
            x = remainder[f, c]
            lo, hi = -limit[k], limit[k]
            t = x
            if not math.isnan(t):
                t = t if t > lo else lo
                t = t if t < hi else hi
            tau_wanted[f, c] = x
            tau[f, c] = t
            force_rows[f, c] = abs(x) > abs(t)
        for c in range(nv):
            delta[f, c] = remainder[f, c] - tau[f, c]
        if root_v >= 0:
            for c in range(root_v, root_v + 6):
                force_rows[f, c] = True
