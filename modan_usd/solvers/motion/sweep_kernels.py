"""Compiled elementwise glue of the Pinocchio sweep (numba), see :mod:`.dynamics`.

Each kernel does, value for value, the arithmetic of the NumPy expressions it replaces (products,
differences and sums in the same order, no fused multiply-add, no reassociation), so its results
are the same bits; it only saves the temporaries and the dozen calls those expressions cost per
sweep.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def point_link_jacobians(J: np.ndarray, p: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Each contact point's link Jacobian (``LOCAL_WORLD_ALIGNED``) from the joint Jacobians, as Pinocchio does.

    On the support columns of the link's joint: the angular rows of ``J`` as they are, the linear
    rows minus ``p x w`` (``w`` the angular column, ``p`` the link origin); zero elsewhere
    (``pin.getFrameJacobian`` of a frame placed on its joint, bit for bit).

    Args:
        J: (n, 6, nv) joint Jacobians ``data.J`` (world axes at the origin) of n configurations.
        p: (n, P, 3) link origin of each point, world, m.
        support: (P, nv) the columns of each point's link chain.

    Returns:
        (n, P, 6, nv).
    """
    n, _, nv = J.shape
    P = p.shape[1]
    out = np.zeros((n, P, 6, nv))
    for b in range(n):
        for k in range(P):
            p0, p1, p2 = p[b, k, 0], p[b, k, 1], p[b, k, 2]
            for c in range(nv):
                if not support[k, c]:
                    continue
                w0, w1, w2 = J[b, 3, c], J[b, 4, c], J[b, 5, c]
                out[b, k, 0, c] = J[b, 0, c] - (p1 * w2 - p2 * w1)
                out[b, k, 1, c] = J[b, 1, c] - (p2 * w0 - p0 * w2)
                out[b, k, 2, c] = J[b, 2, c] - (p0 * w1 - p1 * w0)
                out[b, k, 3, c] = w0
                out[b, k, 4, c] = w1
                out[b, k, 5, c] = w2
    return out


@njit(cache=True, nogil=True)
def quaternion_matrices(quat: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) unit quaternions (x, y, z, w), as :func:`.rotations.quat_to_matrix`."""
    n = quat.shape[0]
    R = np.empty((n, 3, 3))
    for b in range(n):
        x, y, z, w = quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3]
        R[b, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
        R[b, 0, 1] = 2.0 * (x * y - z * w)
        R[b, 0, 2] = 2.0 * (x * z + y * w)
        R[b, 1, 0] = 2.0 * (x * y + z * w)
        R[b, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
        R[b, 1, 2] = 2.0 * (y * z - x * w)
        R[b, 2, 0] = 2.0 * (x * z - y * w)
        R[b, 2, 1] = 2.0 * (y * z + x * w)
        R[b, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R
