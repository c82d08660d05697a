"""Compiled ``difference`` between consecutive frames (numba): the tangent steps of the finite differences.

:func:`tangent_steps_frames` is Pinocchio's ``difference(model, q_i, q_{i+1})`` for models of free,
spherical and vector-space (revolute, prismatic) joints (:func:`.config_kernels.joint_groups`), with
Pinocchio's and Eigen's arithmetic in the same order (tested bit for bit against ``pin.difference``):
a spherical joint's ``log3(conj(q_0) q_1)`` (``quaternion::log3``), a free root's
``log6(conj(q_0) q_1, conj(q_0) (p_1 - p_0))`` (the quaternion form of ``log6``), a vector joint's
``q_1 - q_0``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from modan_usd.solvers.motion.config_kernels import _product

EPS = float(np.finfo(float).eps)
PRECISION_2 = EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion<double>::precision<2>()
PRECISION_3 = EPS ** (1.0 / 4.0)  # precision<3>()


@njit(cache=True, nogil=True, inline="always")
def _log3(x: float, y: float, z: float, w: float) -> tuple[float, float, float, float]:
    """Pinocchio's ``quaternion::log3`` of a unit quaternion: the rotation vector and the angle ``theta``."""
    norm_squared = (x * x + y * y) + z * z
    norm = math.sqrt(norm_squared + EPS * EPS)
    pos_neg = 1.0 if w >= 0.0 else -1.0
    wp, xp, yp, zp = pos_neg * w, pos_neg * x, pos_neg * y, pos_neg * z
    theta_2 = math.atan2(norm, wp)
    y_x = norm / wp
    y_x_sq = norm_squared / (wp * wp)
    if norm_squared < PRECISION_2:
        theta = 2.0 * (1.0 - y_x_sq / 3.0) * y_x
    else:
        theta = 2.0 * theta_2
    th2_2 = theta * theta / 4.0
    if norm_squared < PRECISION_2:
        inv_sinc = 2.0 * (1.0 + th2_2 / 6.0 + 7.0 / 360.0 * th2_2 * th2_2)
    else:
        inv_sinc = theta / math.sin(theta_2)
    return inv_sinc * xp, inv_sinc * yp, inv_sinc * zp, theta


@njit(cache=True, nogil=True, inline="always")
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, nogil=True)
def tangent_steps_frames(Q: np.ndarray, free: np.ndarray, sph: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = difference(q_i, q_{i+1})`` (Pinocchio's) for every ``i < F - 1``.

    Args:
        Q: (F, nq) configurations.
        free: (n, 2) ``(idx_q, idx_v)`` of the free-flyer joints.
        sph: (n, 2) those of the spherical joints.
        vec: (n, 3) ``(idx_q, idx_v, nq)`` of the vector-space joints.
        out: (F - 1, nv) written.
    """
    for i in range(Q.shape[0] - 1):
        a, b = Q[i], Q[i + 1]
        for k in range(vec.shape[0]):
            iq, iv = vec[k, 0], vec[k, 1]
            for d in range(vec[k, 2]):
                out[i, iv + d] = b[iq + d] - a[iq + d]
        for k in range(sph.shape[0]):
            iq, iv = sph[k, 0], sph[k, 1]
            x, y, z, w = _product(-a[iq], -a[iq + 1], -a[iq + 2], a[iq + 3], b[iq], b[iq + 1], b[iq + 2], b[iq + 3])
            out[i, iv], out[i, iv + 1], out[i, iv + 2], _ = _log3(x, y, z, w)
        for k in range(free.shape[0]):
            iq, iv = free[k, 0], free[k, 1]
            cx, cy, cz, cw = -a[iq + 3], -a[iq + 4], -a[iq + 5], a[iq + 6]
            v0, v1, v2 = b[iq] - a[iq], b[iq + 1] - a[iq + 1], b[iq + 2] - a[iq + 2]
            u0, u1, u2 = _cross(cx, cy, cz, v0, v1, v2)  # conj(q_0) v: Eigen's _transformVector
            u0, u1, u2 = u0 + u0, u1 + u1, u2 + u2
            c0, c1, c2 = _cross(cx, cy, cz, u0, u1, u2)
            p0, p1, p2 = (v0 + cw * u0) + c0, (v1 + cw * u1) + c1, (v2 + cw * u2) + c2
            x, y, z, w = _product(cx, cy, cz, cw, b[iq + 3], b[iq + 4], b[iq + 5], b[iq + 6])
            pos_neg = 1.0 if w >= 0.0 else -1.0
            w0, w1, w2, theta = _log3(x, y, z, w)
            t2 = (w0 * w0 + w1 * w1) + w2 * w2
            ct_2 = pos_neg * w
            st_2 = math.sqrt(((x * x + y * y) + z * z) + EPS * EPS)
            cot_th_2 = ct_2 / st_2
            th_2_squared = t2 / 4.0
            if theta <= PRECISION_3:
                beta = (1.0 / 3.0 - th_2_squared / 45.0) / 4.0
            else:
                beta = 1.0 / t2 - cot_th_2 * 0.5 / theta
            d0, d1, d2 = _cross(w0, w1, w2, p0, p1, p2)
            e0, e1, e2 = _cross(w0, w1, w2, d0, d1, d2)
            out[i, iv], out[i, iv + 1], out[i, iv + 2] = ((p0 - 0.5 * d0) + beta * e0, (p1 - 0.5 * d1) + beta * e1,
                                                          (p2 - 0.5 * d2) + beta * e2)
            out[i, iv + 3], out[i, iv + 4], out[i, iv + 5] = w0, w1, w2
