"""Compiled ``integrate`` and range clamp over frames (numba): a step's configurations in a few calls.

:func:`integrate_frames` is Pinocchio's ``integrate(model, q, dx)`` for models of free, spherical and
vector-space (revolute, prismatic) joints, with Pinocchio's and Eigen's arithmetic in the same order
(tested bit for bit against ``pin.integrate``). :func:`clamp_frames` is :func:`.joint_ranges.clamp_to_ranges`
on some frames; its one transcendental NumPy call of a different implementation than libm (``np.arctan2``,
which NumPy vectorizes on its own) is made between :func:`rotvec_parts` and it, so that the clamp is
:func:`.joint_ranges.clamp_to_ranges`'s bit for bit (tested).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numba import njit

from modan_usd.solvers.motion.layout import JointLayout

EPS = float(np.finfo(float).eps)
TAYLOR_PRECISION = EPS ** 0.25  # Pinocchio's TaylorSeriesExpansion<double>::precision<3>()
_SMALL = 1e-9  # as rotations._SMALL


def joint_groups(model: pin.Model) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(free (n, 2), spherical (n, 2), vector (n, 3))`` index rows of a model's joints.

    Rows ``(idx_q, idx_v)`` of every free-flyer and spherical joint, ``(idx_q, idx_v, nq)`` of every
    vector-space one (revolute on any axis, prismatic); None when the model has any other kind (then
    :func:`integrate_and_clamp` calls ``pin.integrate``).
    """
    free, sph, vec = [], [], []
    for joint in list(model.joints)[1:]:
        name, row = joint.shortname(), (joint.idx_q, joint.idx_v)
        if name == "JointModelFreeFlyer":
            free.append(row)
        elif name == "JointModelSpherical":
            sph.append(row)
        elif name.startswith(("JointModelRevolute", "JointModelPrismatic", "JointModelR", "JointModelP")) \
                and "Unbounded" not in name and joint.nq == joint.nv:
            vec.append((*row, joint.nq))
        else:
            return None
    return (np.array(free, dtype=np.int64).reshape(-1, 2), np.array(sph, dtype=np.int64).reshape(-1, 2),
            np.array(vec, dtype=np.int64).reshape(-1, 3))


@njit(cache=True, nogil=True, inline="always")
def _exp3(v0: float, v1: float, v2: float) -> tuple[float, float, float, float]:
    """Pinocchio's ``quaternion::exp3``: ``(sin(t/2) v/t, cos(t/2))``, ``t = sqrt(|v|^2 + eps^2)``; Taylor below."""
    t2 = v0 * v0 + v1 * v1 + v2 * v2
    if t2 > TAYLOR_PRECISION:
        t = math.sqrt(t2 + EPS * EPS)
        ha = 0.5 * t
        s = math.sin(ha)
        return s * (v0 / t), s * (v1 / t), s * (v2 / t), math.cos(ha)
    h = t2 / 4.0
    f = 0.5 * (1.0 - h / 6.0 + h * h / 120.0)
    return f * v0, f * v1, f * v2, 1.0 - h / 2.0 + h * h / 24.0


@njit(cache=True, nogil=True, inline="always")
def _product(ax: float, ay: float, az: float, aw: float, bx: float, by: float, bz: float,
             bw: float) -> tuple[float, float, float, float]:
    """Hamilton product ``a b`` in Eigen's SSE order (``Geometry_SIMD.h``'s ``quat_product``)."""
    x = (aw * bx + ay * bz) - (az * by - ax * bw)
    y = (aw * by + ay * bw) + (az * bx - ax * bz)
    z = (aw * bz - ay * bx) + (az * bw + ax * by)
    w = (aw * bw - ay * by) - (az * bz + ax * bx)
    return x, y, z, w


@njit(cache=True, nogil=True, inline="always")
def _normalize_first_order(x: float, y: float, z: float, w: float) -> tuple[float, float, float, float]:
    """Pinocchio's ``firstOrderNormalize``: ``q (3 - |q|^2) / 2`` (``|q|^2`` summed as Eigen's packets)."""
    n2 = (x * x + z * z) + (y * y + w * w)
    a = (3.0 - n2) / 2.0
    return x * a, y * a, z * a, w * a


@njit(cache=True, nogil=True)
def integrate_frames(Q: np.ndarray, dx: np.ndarray, frames: np.ndarray, free: np.ndarray, sph: np.ndarray,
                     vec: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = integrate(q_i, dx_i)`` (Pinocchio's) for ``i`` in ``frames``; other rows untouched.

    Vector joints ``q + v``. Spherical: ``q exp3(w)`` first-order normalized. Free (``v`` linear in the
    root frame, then angular ``w``): ``exp6(v, w) = (v + a w x v + b w x (w x v), exp3(w))`` with
    ``t = sqrt(|w|^2 + eps^2)``, ``a = (1 - cos t) / t^2``, ``b = (t - sin t) / t^3`` (Taylor ``1/2 - t^2/24``,
    ``1/6 - t^2/120`` below ``t < eps^(1/4)``); the position ``p + q * p_exp`` (Eigen's
    ``v + 2 w u + qv x 2 u``, ``u = qv x v``), the orientation ``q q_exp``, negated when ``q . q_out < 0``,
    then first-order normalized.
    """
    for i in frames:
        for k in range(vec.shape[0]):
            iq, iv = vec[k, 0], vec[k, 1]
            for c in range(vec[k, 2]):
                out[i, iq + c] = Q[i, iq + c] + dx[i, iv + c]
        for k in range(sph.shape[0]):
            iq, iv = sph[k, 0], sph[k, 1]
            ex, ey, ez, ew = _exp3(dx[i, iv], dx[i, iv + 1], dx[i, iv + 2])
            x, y, z, w = _product(Q[i, iq], Q[i, iq + 1], Q[i, iq + 2], Q[i, iq + 3], ex, ey, ez, ew)
            out[i, iq], out[i, iq + 1], out[i, iq + 2], out[i, iq + 3] = _normalize_first_order(x, y, z, w)
        for k in range(free.shape[0]):
            iq, iv = free[k, 0], free[k, 1]
            v0, v1, v2 = dx[i, iv], dx[i, iv + 1], dx[i, iv + 2]
            w0, w1, w2 = dx[i, iv + 3], dx[i, iv + 4], dx[i, iv + 5]
            t2 = (w0 * w0 + w1 * w1 + w2 * w2) + EPS * EPS
            t = math.sqrt(t2)
            st, ct = math.sin(t), math.cos(t)
            inv_t2 = 1.0 / t2
            if t < TAYLOR_PRECISION:
                a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
            else:
                a, b = (1.0 - ct) * inv_t2, (t - st) * inv_t2 / t
            c0, c1, c2 = w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0
            d0, d1, d2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
            p0, p1, p2 = v0 + a * c0 + b * d0, v1 + a * c1 + b * d1, v2 + a * c2 + b * d2
            qx, qy, qz, qw = Q[i, iq + 3], Q[i, iq + 4], Q[i, iq + 5], Q[i, iq + 6]
            u0, u1, u2 = qy * p2 - qz * p1, qz * p0 - qx * p2, qx * p1 - qy * p0
            u0, u1, u2 = u0 + u0, u1 + u1, u2 + u2
            out[i, iq] = (p0 + qw * u0 + (qy * u2 - qz * u1)) + Q[i, iq]
            out[i, iq + 1] = (p1 + qw * u1 + (qz * u0 - qx * u2)) + Q[i, iq + 1]
            out[i, iq + 2] = (p2 + qw * u2 + (qx * u1 - qy * u0)) + Q[i, iq + 2]
            ex, ey, ez, ew = _exp3(w0, w1, w2)
            x, y, z, w = _product(qx, qy, qz, qw, ex, ey, ez, ew)
            if (x * qx + z * qz) + (y * qy + w * qw) < 0.0:
                x, y, z, w = -x, -y, -z, -w
            out[i, iq + 3], out[i, iq + 4], out[i, iq + 5], out[i, iq + 6] = _normalize_first_order(x, y, z, w)


@njit(cache=True, nogil=True)
def rotvec_parts(Q: np.ndarray, frames: np.ndarray, sph_q: np.ndarray, xyz: np.ndarray, s: np.ndarray,
                 w: np.ndarray) -> None:
    """Each spherical quaternion's ``xyz = sign(w) q_v``, ``s = |xyz|`` and ``|w|``, row ``r`` for ``frames[r]``.

    :func:`.rotations.quat_to_rotvec` up to its angle ``2 atan2(s, |w|)`` (norms summed as NumPy's).
    """
    for r in range(frames.shape[0]):
        i = frames[r]
        for k in range(sph_q.shape[0]):
            iq = sph_q[k]
            sign = -1.0 if Q[i, iq + 3] < 0.0 else 1.0
            x, y, z = Q[i, iq] * sign, Q[i, iq + 1] * sign, Q[i, iq + 2] * sign
            xyz[r, k, 0], xyz[r, k, 1], xyz[r, k, 2] = x, y, z
            s[r, k] = math.sqrt((x * x + y * y) + z * z)
            w[r, k] = abs(Q[i, iq + 3])


@njit(cache=True, nogil=True)
def clamp_frames(Q: np.ndarray, frames: np.ndarray, xyz: np.ndarray, s: np.ndarray, w: np.ndarray,
                 angle: np.ndarray, sph_q: np.ndarray, sph_v: np.ndarray, sph_low: np.ndarray, sph_high: np.ndarray,
                 rev_q: np.ndarray, rev_v: np.ndarray, rev_low: np.ndarray, rev_high: np.ndarray,
                 clamped: np.ndarray) -> None:
    """:func:`.joint_ranges.clamp_to_ranges` in place on ``frames`` (rows of ``clamped`` rewritten).

    Spherical: ``r = xyz angle / s`` (``2 xyz / |w|`` when ``s <= 1e-9``); a joint with a component
    outside ``[low, high]`` gets the quaternion ``(r_c sin(|r_c|/2) / |r_c|, cos(|r_c|/2))`` of the
    clipped ``r_c`` (``0.5 - |r_c|^2 / 48`` for the sine's factor below 1e-9) and its three rows clamped.
    Revolute: the angle clipped, its row clamped when it moved.
    """
    for r in range(frames.shape[0]):
        i = frames[r]
        clamped[i, :] = False
        for k in range(sph_q.shape[0]):
            factor = angle[r, k] / s[r, k] if s[r, k] > _SMALL else 2.0 / max(w[r, k], _SMALL)
            c = np.empty(3)
            out = False
            for j in range(3):
                rv = xyz[r, k, j] * factor
                c[j] = sph_low[k, j] if rv < sph_low[k, j] else (sph_high[k, j] if rv > sph_high[k, j] else rv)
                out |= c[j] != rv
            if not out:
                continue
            a = math.sqrt((c[0] * c[0] + c[1] * c[1]) + c[2] * c[2])
            half = 0.5 * a
            f = math.sin(half) / a if a > _SMALL else 0.5 - a * a / 48.0
            iq = sph_q[k]
            Q[i, iq], Q[i, iq + 1], Q[i, iq + 2], Q[i, iq + 3] = c[0] * f, c[1] * f, c[2] * f, math.cos(half)
            clamped[i, sph_v[k]] = clamped[i, sph_v[k] + 1] = clamped[i, sph_v[k] + 2] = True
        for k in range(rev_q.shape[0]):
            q = Q[i, rev_q[k]]
            c0 = rev_low[k] if q < rev_low[k] else (rev_high[k] if q > rev_high[k] else q)
            Q[i, rev_q[k]] = c0
            clamped[i, rev_v[k]] = c0 != q


def integrate_and_clamp(layout: JointLayout, model: pin.Model, groups: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
                        Q: np.ndarray, dx: np.ndarray, frames: np.ndarray, out: np.ndarray,
                        clamped: np.ndarray) -> None:
    """``out[i] = clamp(integrate(q_i, dx_i))`` and ``clamped[i]`` its clamp mask, for ``i`` in ``frames``, in place.

    Args:
        layout: The model's joint layout (ranges).
        model: The Pinocchio model.
        groups: :func:`joint_groups` of the model.
        Q: (F, nq) configurations.
        dx: (F, nv) steps (Pinocchio's tangent: a free root's rows in its own frame).
        frames: (n,) frame indices (int64).
        out: (F, nq) written on ``frames``.
        clamped: (F, nv) bool, written on ``frames``.
    """
    if groups is None:
        for i in frames.tolist():
            out[i] = pin.integrate(model, Q[i], dx[i])
    else:
        integrate_frames(Q, dx, frames, *groups, out)
    S = layout.sph_q.shape[0]
    xyz, s, w = np.empty((frames.size, S, 3)), np.empty((frames.size, S)), np.empty((frames.size, S))
    rotvec_parts(out, frames, layout.sph_q, xyz, s, w)
    angle = 2.0 * np.arctan2(s, w)  # NumPy's own (vectorized) arctan2, as clamp_to_ranges
    clamp_frames(out, frames, xyz, s, w, angle, layout.sph_q, layout.sph_v, layout.sph_low_rad, layout.sph_high_rad,
                 layout.rev_q, layout.rev_v, layout.rev_low_rad, layout.rev_high_rad, clamped)
