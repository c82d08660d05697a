r"""Compiled kernels of the posing solver's hot path (numba): frame-task rows, their Jacobian, one DLS step.

A 30 cm drag takes two Gauss-Newton steps. In NumPy each step and each error
evaluation is a few dozen calls on arrays of 3 to 18 x 54 entries, and their
fixed cost (about 1 us each, about 200 per drag) was most of the time. These
kernels do the same arithmetic as the NumPy code they replace (the reference
implementations :meth:`FrameTask.update_split` and :meth:`DlsSolver.solve` stay for the
other paths; the tests compare every kernel with Pinocchio or dense NumPy) in
one call each:

- :func:`frame_rows`: every frame task of a level: ``s_p (p_target - p)`` and
  ``s_R log3(R_target R^T)`` with ``p = t_j + R_j p_joint``, ``R = R_j R_jf``;
- :func:`frame_jacobian`: ``M (J_v - [p]x J_w)`` and ``M J_w`` rows, scaled;
- :func:`solve_single`: the single-level damped least-squares step with the
  clamped columns fixed (:mod:`~modan_usd.solvers.ik.prioritized`), the
  ``sigma_min`` estimate and the clamps' multipliers, and :func:`chord_single`,
  the chord correction from the same factorization (both in
  :mod:`~modan_usd.solvers.ik.step_kernel`, re-exported here);
- the clamps' fixed steps, the predicted decrease, the joint step and the
  range checks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from modan_usd.solvers.ik.step_kernel import chord_single, solve_single  # noqa: F401  (re-exported)


@njit(cache=True, nogil=True)
def _log3(R: np.ndarray, out: np.ndarray) -> float:
    """``out = log3(R)`` (rotation vector, rad); returns the angle. Accurate near 0 and near pi."""
    vx = R[2, 1] - R[1, 2]
    vy = R[0, 2] - R[2, 0]
    vz = R[1, 0] - R[0, 1]
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    s2 = math.sqrt(vx * vx + vy * vy + vz * vz)  # 2 sin(theta)
    theta = math.atan2(0.5 * s2, c)
    if c > -0.99:
        f = 0.5 + theta * theta / 12.0 if s2 < 1e-8 else theta / s2
        out[0], out[1], out[2] = f * vx, f * vy, f * vz
        return theta
    # near pi: (R + R^T) / 2 = c I + (1 - c) n n^T; the largest diagonal entry gives the best-conditioned n_i
    one_c = 1.0 - c
    i = 0
    if R[1, 1] > R[i, i]:
        i = 1
    if R[2, 2] > R[i, i]:
        i = 2
    ni = math.sqrt(max(0.0, (R[i, i] - c) / one_c))
    n = np.empty(3)
    for j in range(3):
        n[j] = ni if j == i else 0.5 * (R[i, j] + R[j, i]) / (one_c * ni)
    if n[0] * vx + n[1] * vy + n[2] * vz < 0.0:  # vee(R - R^T) = 2 sin(theta) n
        theta_signed = -theta
    else:
        theta_signed = theta
    out[0], out[1], out[2] = theta_signed * n[0], theta_signed * n[1], theta_signed * n[2]
    return theta


@njit(cache=True, nogil=True)
def frame_rows(table: np.ndarray, joint: np.ndarray, p_joint: np.ndarray, R_jf: np.ndarray, target_p: np.ndarray,
               target_R: np.ndarray, pos_row: np.ndarray, rot_row: np.ndarray, s_pos: np.ndarray, s_rot: np.ndarray,
               e: np.ndarray, state: np.ndarray) -> tuple:
    """Error rows of a level's frame tasks; ``state[t] = (err_pos_m, err_rot_rad, p_world (3))``.

    ``pos_row[t]`` / ``rot_row[t]`` is the first row of task ``t``'s position / orientation block in ``e``
    (-1: not held). Returns the largest position (m) and orientation (rad) residual and ``|e_frames|^2``.
    """
    max_p = 0.0
    max_r = 0.0
    sq = 0.0
    R = np.empty((3, 3))
    M = np.empty((3, 3))
    w = np.empty(3)
    for t in range(joint.shape[0]):
        row = table[joint[t]]
        for a in range(3):
            for b in range(3):
                R[a, b] = row[a + 3 * b]
        px, py, pz = row[9], row[10], row[11]
        for a in range(3):
            px += R[0, a] * p_joint[t, a]
            py += R[1, a] * p_joint[t, a]
            pz += R[2, a] * p_joint[t, a]
        state[t, 2], state[t, 3], state[t, 4] = px, py, pz
        r = pos_row[t]
        if r >= 0:
            dx, dy, dz = target_p[t, 0] - px, target_p[t, 1] - py, target_p[t, 2] - pz
            e[r], e[r + 1], e[r + 2] = s_pos[t] * dx, s_pos[t] * dy, s_pos[t] * dz
            d2 = dx * dx + dy * dy + dz * dz
            state[t, 0] = math.sqrt(d2)
            max_p = max(max_p, state[t, 0])
            sq += s_pos[t] * s_pos[t] * d2
        r = rot_row[t]
        if r >= 0:
            # M = R_target (R_j R_jf)^T = R_target R_jf^T R_j^T
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for k in range(3):
                        rk = 0.0
                        for m in range(3):
                            rk += R[b, m] * R_jf[t, m, k]
                        acc += target_R[t, a, k] * rk
                    M[a, b] = acc
            _log3(M, w)
            e[r], e[r + 1], e[r + 2] = s_rot[t] * w[0], s_rot[t] * w[1], s_rot[t] * w[2]
            w2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
            state[t, 1] = math.sqrt(w2)
            max_r = max(max_r, state[t, 1])
            sq += s_rot[t] * s_rot[t] * w2
    return max_p, max_r, sq


@njit(cache=True, nogil=True)
def frame_jacobian(J: np.ndarray, src: np.ndarray, state: np.ndarray, pos_task: np.ndarray, scale: np.ndarray,
                   out: np.ndarray) -> None:
    """Rows ``out[r] = scale[r] * (J[src[r]] - ([p]x J_w)[r])``, the first ``3 len(pos_task)`` being positions.

    ``J`` is ``data.J`` (6, nv; spatial, world axes), ``p`` of position block ``t`` is ``state[pos_task[t], 2:5]``.
    """
    n_pos = pos_task.shape[0]
    nv = J.shape[1]
    for r in range(src.shape[0]):
        s = src[r]
        if r < 3 * n_pos:
            t, a = pos_task[r // 3], r % 3
            # ([p]x J_w)[a] = p_b J_w[c] - p_c J_w[b] for (a, b, c) cyclic
            b, c = (a + 1) % 3, (a + 2) % 3
            pb, pc = state[t, 2 + b], state[t, 2 + c]
            for col in range(nv):
                out[r, col] = scale[r, col] * (J[s, col] - (pb * J[3 + c, col] - pc * J[3 + b, col]))
        else:
            for col in range(nv):
                out[r, col] = scale[r, col] * J[s, col]


@njit(cache=True, nogil=True)
def jexp3(r: np.ndarray, out: np.ndarray) -> None:
    """``out = Jr(r)``, the right Jacobian of SO(3)'s exponential (``pin.Jexp3``).

    ``Jr = I - (1 - cos t) / t^2 [r]x + (t - sin t) / t^3 [r]x^2``, by series below 1e-4 rad.
    """
    t2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    t = math.sqrt(t2)
    if t < 1e-4:
        a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        a, b = (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    x, y, z = r[0], r[1], r[2]
    # [r]x and [r]x^2 = r r^T - t^2 I
    K = ((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0))
    rr = (x, y, z)
    for i in range(3):
        for j in range(3):
            out[i, j] = (1.0 if i == j else 0.0) - a * K[i][j] + b * (rr[i] * rr[j] - (t2 if i == j else 0.0))


@njit(cache=True, nogil=True)
def fixed_steps(c: np.ndarray, clamped: np.ndarray, bounds: np.ndarray, weights: np.ndarray,
                sph_coord: np.ndarray, y_fix: np.ndarray, sph_Jr: np.ndarray) -> None:
    """Steps that put the clamped coordinates on their bounds, and the clamped spheres' ``Jr``.

    ``y_fix[k] = (bound_k - c_i) / w_i`` (0 for a locked joint); ``sph_Jr[s] = Jr(c_S)`` for each clamped
    spherical joint whose first limit coordinate is ``sph_coord[s]``.
    """
    for k in range(clamped.shape[0]):
        w = weights[k]
        y_fix[k] = (bounds[k] - c[clamped[k]]) / w if w > 0.0 else 0.0
    for s in range(sph_coord.shape[0]):
        f = sph_coord[s]
        jexp3(c[f:f + 3], sph_Jr[s])


@njit(cache=True, nogil=True)
def predicted_decrease(A: np.ndarray, e: np.ndarray, y: np.ndarray) -> float:
    """``e . (A y) - |A y|^2 / 2``: the decrease of ``|A y - e|^2 / 2`` that the linear model predicts."""
    out = 0.0
    for i in range(A.shape[0]):
        acc = 0.0
        for col in range(A.shape[1]):
            acc += A[i, col] * y[col]
        out += e[i] * acc - 0.5 * acc * acc
    return out


@njit(cache=True, nogil=True)
def joint_step(winv: np.ndarray, y: np.ndarray, dq: np.ndarray) -> float:
    """``dq = W^(-1/2) y``; returns ``max |dq|`` (rad, m for the root's translation), NaN if any entry is NaN."""
    out = 0.0
    for i in range(y.shape[0]):
        dq[i] = winv[i] * y[i]
        a = abs(dq[i])
        if a != a:
            return a
        out = max(out, a)
    return out


@njit(cache=True, nogil=True)
def at_bounds(c: np.ndarray, low: np.ndarray, high: np.ndarray, index: np.ndarray) -> int:
    """Coordinates with ``c <= low`` (written as ``i``) or ``c >= high`` (as ``-1 - i``) into ``index``; their count."""
    n = 0
    for i in range(c.shape[0]):
        if c[i] <= low[i]:
            index[n] = i
            n += 1
        elif c[i] >= high[i]:
            index[n] = -1 - i
            n += 1
    return n


@njit(cache=True, nogil=True)
def count_pulling(sides: np.ndarray, g: np.ndarray, tolerance: float) -> int:
    """Number of clamps whose bound pulls the solution inwards: ``side_k g_k > tolerance``."""
    n = 0
    for k in range(g.shape[0]):
        if sides[k] * g[k] > tolerance:
            n += 1
    return n


@njit(cache=True, nogil=True)
def count_outside(c: np.ndarray, low: np.ndarray, high: np.ndarray) -> int:
    """Number of entries of ``c`` below ``low`` or above ``high``."""
    n = 0
    for i in range(c.shape[0]):
        if c[i] < low[i] or c[i] > high[i]:
            n += 1
    return n
