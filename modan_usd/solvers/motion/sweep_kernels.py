"""Compiled elementwise glue of the Pinocchio sweep (numba), see :mod:`.dynamics`.

Each kernel replaces a dozen NumPy calls and their temporaries per sweep with one loop over the
frames; the docstrings give the arithmetic and the tests compare with Pinocchio's own accessors.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.small_products import fma, gemv_row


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
            # one output row at a time, a select instead of a branch: the loops vectorize (each entry's
            # arithmetic is the same)
            Jb, on = J[b], support[k]
            for c in range(nv):
                J_out[b, k, 0, c] = Jb[0, c] - (p1 * Jb[5, c] - p2 * Jb[4, c]) if on[c] else 0.0
            for c in range(nv):
                J_out[b, k, 1, c] = Jb[1, c] - (p2 * Jb[3, c] - p0 * Jb[5, c]) if on[c] else 0.0
            for c in range(nv):
                J_out[b, k, 2, c] = Jb[2, c] - (p0 * Jb[4, c] - p1 * Jb[3, c]) if on[c] else 0.0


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


@njit(cache=True, nogil=True)
def rotated_quaternion_matrices(T: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(n, 3, 3) ``T R(q)`` for a (3, 3) ``T`` and (n, 4) unit quaternions, as ``T @ quaternion_matrices(quat)``.

    Each entry ``fma(T_i2, R_2j, fma(T_i1, R_1j, T_i0 R_0j))``: NumPy's ``dgemm`` of 3 x 3 blocks (tested bit for bit).
    """
    R = quaternion_matrices(quat)
    out = np.empty_like(R)
    for b in range(R.shape[0]):
        for i in range(3):
            for j in range(3):
                out[b, i, j] = fma(T[i, 2], R[b, 2, j], fma(T[i, 1], R[b, 1, j], T[i, 0] * R[b, 0, j]))
    return out


@njit(cache=True, nogil=True)
def root_placements(T: np.ndarray, t: np.ndarray, Q: np.ndarray, frames: np.ndarray, R_out: np.ndarray,
                    p_out: np.ndarray) -> None:
    """A free root's world rotation and position on some frames, written in place.

    ``R_out[f] = T R(q_f)`` (:func:`rotated_quaternion_matrices` of ``Q[f, 3:7]``) and
    ``p_out[f] = t + T Q[f, 0:3]``, each entry of the product ``fma(x_2, T_j2, fma(x_1, T_j1, x_0 T_j0))``
    as NumPy's ``Q[:, 0:3] @ T.T`` (``dgemm``) rounds it (tested bit for bit).

    Args:
        T: (3, 3) rotation of the root joint's placement.
        t: (3,) its translation, m.
        Q: (F, nq) configurations (the root's position, then its quaternion x, y, z, w, first).
        frames: Frame indices to compute.
        R_out: (F, 3, 3) written on ``frames``.
        p_out: (F, 3) written on ``frames``, m.
    """
    R = np.empty((3, 3))
    for f in frames:
        x, y, z, w = Q[f, 3], Q[f, 4], Q[f, 5], Q[f, 6]
        R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
        R[0, 1] = 2.0 * (x * y - z * w)
        R[0, 2] = 2.0 * (x * z + y * w)
        R[1, 0] = 2.0 * (x * y + z * w)
        R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
        R[1, 2] = 2.0 * (y * z - x * w)
        R[2, 0] = 2.0 * (x * z - y * w)
        R[2, 1] = 2.0 * (y * z + x * w)
        R[2, 2] = 1.0 - 2.0 * (x * x + y * y)
        for i in range(3):
            for j in range(3):
                R_out[f, i, j] = fma(T[i, 2], R[2, j], fma(T[i, 1], R[1, j], T[i, 0] * R[0, j]))
        x0, x1, x2 = Q[f, 0], Q[f, 1], Q[f, 2]
        for j in range(3):
            p_out[f, j] = t[j] + fma(x2, T[j, 2], fma(x1, T[j, 1], x0 * T[j, 0]))


@njit(cache=True, nogil=True)
def root_com(M: np.ndarray, R_root: np.ndarray, p_root: np.ndarray, root_v: int, frames: np.ndarray,
             com: np.ndarray) -> None:
    """Centre of mass of some frames from the root block of ``M`` (``M[3:6, 0:3] = m [c]x``, root frame).

    ``com = p + R c`` with ``c = (M_53, M_32, M_40) / M_00`` (root rows; ``R c`` as NumPy's ``@``,
    :mod:`.small_products`).

    Args:
        M: (F, nv, nv) joint-space inertia.
        R_root: (F, 3, 3) root rotations.
        p_root: (F, 3) root positions, m.
        root_v: First velocity index of the free root.
        frames: Frame indices to compute.
        com: (F, 3) written on ``frames``, m.
    """
    r = root_v
    for f in frames:
        mass = M[f, r, r]
        c0, c1, c2 = M[f, r + 5, r + 1] / mass, M[f, r + 3, r + 2] / mass, M[f, r + 4, r] / mass
        for i in range(3):
            com[f, i] = p_root[f, i] + gemv_row(R_root[f, i, 0], R_root[f, i, 1], R_root[f, i, 2], c0, c1, c2)


@njit(cache=True, nogil=True)
def root_wrench(rows: np.ndarray, R_root: np.ndarray, p_root: np.ndarray, com: np.ndarray,
                out: np.ndarray) -> None:
    """:func:`.dynamics.root_wrench_world` in one pass (``R x`` as NumPy's ``@``, the cross product as ``np.cross``)."""
    for f in range(rows.shape[0]):
        R = R_root[f]
        force = np.empty(3)
        for i in range(3):
            force[i] = gemv_row(R[i, 0], R[i, 1], R[i, 2], rows[f, 0], rows[f, 1], rows[f, 2])
            out[f, i] = force[i]
        d0, d1, d2 = p_root[f, 0] - com[f, 0], p_root[f, 1] - com[f, 1], p_root[f, 2] - com[f, 2]
        moment = (d1 * force[2] - d2 * force[1], d2 * force[0] - d0 * force[2], d0 * force[1] - d1 * force[0])
        for i in range(3):
            out[f, 3 + i] = gemv_row(R[i, 0], R[i, 1], R[i, 2], rows[f, 3], rows[f, 4], rows[f, 5]) + moment[i]

