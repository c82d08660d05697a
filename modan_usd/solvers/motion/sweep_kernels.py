"""Compiled elementwise glue of the Pinocchio sweep (numba), see :mod:`.dynamics`.

Each kernel replaces a dozen NumPy calls and their temporaries per sweep with one loop over the
frames; the docstrings give the arithmetic and the tests compare with Pinocchio's own accessors.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def contact_points(J: np.ndarray, links: np.ndarray, point_link: np.ndarray, point_local: np.ndarray,
                   support: np.ndarray, frames: np.ndarray, J_out: np.ndarray, p_out: np.ndarray) -> None:
    """Contact-point positions and Jacobians (world axes) of some frames, from the joint Jacobians and placements.

    For a point at ``x`` in the frame of its link (placed on its joint, world placement ``(R, t)``):
    ``p = R x + t`` and, on the support columns of the link's joint, ``J_p = J_lin - p x w`` with
    ``J_lin, w`` the linear and angular rows of ``data.J`` (the velocity, in world axes, of the point
    of the body at the world origin, and the angular velocity); zero elsewhere. This equals
    Pinocchio's ``LOCAL_WORLD_ALIGNED`` link Jacobian shifted to the point,
    ``J_link,lin - [R x]_x J_link,ang`` (tested to round-off).

    Args:
        J: (F, 6, nv) joint Jacobians ``data.J`` of each frame's configuration.
        links: (F, n, 12) placements (``R`` column-major, then ``t``) from :func:`.se3_table.joint_table`.
        point_link: (P,) row of ``links`` of each point's link.
        point_local: (P, 3) each point in its link frame, m.
        support: (P, nv) the columns of each point's link chain.
        frames: Frame indices to compute.
        J_out: (F, P, 3, nv) written on ``frames``.
        p_out: (F, P, 3) written on ``frames``, m.
    """
    nv = J.shape[2]
    P = point_link.shape[0]
    for b in frames:
        for k in range(P):
            row = links[b, point_link[k]]
            x0, x1, x2 = point_local[k, 0], point_local[k, 1], point_local[k, 2]
            p0 = row[0] * x0 + row[3] * x1 + row[6] * x2 + row[9]
            p1 = row[1] * x0 + row[4] * x1 + row[7] * x2 + row[10]
            p2 = row[2] * x0 + row[5] * x1 + row[8] * x2 + row[11]
            p_out[b, k, 0], p_out[b, k, 1], p_out[b, k, 2] = p0, p1, p2
            for c in range(nv):
                if not support[k, c]:
                    J_out[b, k, 0, c] = 0.0
                    J_out[b, k, 1, c] = 0.0
                    J_out[b, k, 2, c] = 0.0
                    continue
                w0, w1, w2 = J[b, 3, c], J[b, 4, c], J[b, 5, c]
                J_out[b, k, 0, c] = J[b, 0, c] - (p1 * w2 - p2 * w1)
                J_out[b, k, 1, c] = J[b, 1, c] - (p2 * w0 - p0 * w2)
                J_out[b, k, 2, c] = J[b, 2, c] - (p0 * w1 - p1 * w0)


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
