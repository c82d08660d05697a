"""Velocities and accelerations of a sampled motion by central differences on the manifold.

With ``h = 1 / fps`` and ``d_i = q_{i+1} (-) q_i`` (Pinocchio's ``difference``:
the tangent vector, in the frame of ``q_i``, that ``integrate`` maps ``q_i``
onto ``q_{i+1}``; SE(3) log for the free root, SO(3) log for a spherical
joint, plain subtraction for an angle):

* ``v_i = (d_{i-1} + d_i) / (2 h)`` inside, ``v_0 = d_0 / h``, ``v_{F-1} = d_{F-2} / h``;
* ``a_i = (d_i - d_{i-1}) / h^2`` inside, ``a_0 = a_1``, ``a_{F-1} = a_{F-2}``.

Both are second-order accurate inside for smooth motions, exact for constant
rates and, for the angles, for quadratic motion. The accelerations are the
derivatives of Pinocchio's velocities (body twists for the root), the ones
RNEA and ABA take.

**The free root** (:func:`root_at_com`) takes its angular rows from the SO(3)
log as above, but its linear rows from the world-axis central differences
of the point of the root frame where the centre of mass is on that frame:
with ``rho_i = c_i - p_i`` (CoM minus root origin, world) and
``x_j = p_j + R_j R_i^T rho_i`` for ``j = i - 1, i, i + 1``,

    v_x = (x_{i+1} - x_{i-1}) / (2 h),   a_x = (x_{i+1} - 2 x_i + x_{i-1}) / h^2,
    v_p = v_x - w x rho_i,   a_p = a_x - alpha x rho_i - w x (w x rho_i)       (world, classical)
    v_lin = R_i^T v_p,       a_lin = R_i^T a_p - w_b x v_lin                   (body, Pinocchio's)

(``w = R_i w_b``, ``alpha = R_i alpha_b``). The SE(3) screw differences would
treat a body spinning at ``w`` with a ballistic centre of mass as accelerated
(by about ``(w h)^2`` of its centripetal term: 37 N on a 70 kg tuck turning at
12 rad/s at 30 fps); with these rows a rigid body's implied centre-of-mass
acceleration is exactly the central second difference of its CoM positions,
the one the flight metric measures, whatever its spin. With moving joints
the CoM also moves in the root frame and RNEA's implied CoM velocity and
acceleration (``pin.centerOfMass(q, v, a)``) differ a little from the CoM's
own differences; a translation of the root shifts both by itself, so the
root's linear rows then take up the difference exactly:
``v_lin += R_i^T (c'_FD - c'_RNEA)``, then ``a_lin += R_i^T (c''_FD - c''_RNEA)``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.solvers.motion.rotations import cross


def tangent_steps(kin: KinematicModel, Q: np.ndarray) -> np.ndarray:
    """Tangent steps ``d_i = q_{i+1} (-) q_i`` between consecutive frames.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations, F >= 2.

    Returns:
        (F - 1, nv) steps.
    """
    model = kin.model
    Q = np.asarray(Q, dtype=float)
    out = np.empty((Q.shape[0] - 1, kin.nv))
    rows, difference = list(Q), pin.difference  # row views, made in one call
    for i in range(Q.shape[0] - 1):
        out[i] = difference(model, rows[i], rows[i + 1])
    return out


def velocities_accelerations(kin: KinematicModel, Q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Manifold finite-difference velocities and accelerations of every frame (the root's rows from the SE(3) log).

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations, F >= 3 for accelerations (F = 2 gives zeros).
        fps: Frames per second, 1/s.

    Returns:
        ``(V, A)``, each (F, nv): rad/s or m/s, rad/s^2 or m/s^2.

    Raises:
        InputError: With fewer than 2 frames or a non-positive fps.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.shape[0] < 2:
        raise InputError(f"finite differences need at least 2 frames; got {Q.shape[0]}")
    if not np.isfinite(fps) or fps <= 0.0:
        raise InputError(f"fps {fps} must be a positive number")
    return differences_from_steps(tangent_steps(kin, Q), fps)


@njit(cache=True, nogil=True)
def _differences(D: np.ndarray, fps: float, V: np.ndarray, A: np.ndarray) -> None:
    """:func:`differences_from_steps` of (F - 1, n) steps into (F, n) ``V, A`` (F >= 3), in the NumPy order."""
    F, n = V.shape
    half = 0.5 * fps
    for j in range(n):
        V[0, j], V[F - 1, j] = D[0, j] * fps, D[F - 2, j] * fps
    for i in range(1, F - 1):
        for j in range(n):
            V[i, j] = half * (D[i - 1, j] + D[i, j])
            A[i, j] = (D[i, j] - D[i - 1, j]) * fps * fps
    for j in range(n):
        A[0, j], A[F - 1, j] = A[1, j], A[F - 2, j]


def differences_from_steps(D: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations from (F - 1, ...) steps along the first axis (module docstring rules)."""
    F = D.shape[0] + 1
    if D.ndim == 2 and F >= 3 and D.dtype == np.float64:  # one compiled pass
        V, A = np.empty((F, D.shape[1])), np.empty((F, D.shape[1]))
        _differences(np.ascontiguousarray(D), float(fps), V, A)
        return V, A
    V = np.empty((F,) + D.shape[1:])
    V[0], V[-1] = D[0] * fps, D[-1] * fps
    V[1:-1] = 0.5 * fps * (D[:-1] + D[1:])
    A = np.zeros((F,) + D.shape[1:])
    if F >= 3:
        A[1:-1] = (D[1:] - D[:-1]) * fps * fps
        A[0], A[-1] = A[1], A[-2]
    return V, A


def root_at_com(kin: KinematicModel, Q: np.ndarray, V: np.ndarray, A: np.ndarray, fps: float,
                root_q: int, root_v: int, frames: np.ndarray | None = None) -> None:
    """Replace the free root's linear rows of ``V, A`` (F, nv) in place (module docstring, *The free root*).

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations, F >= 3.
        V: (F, nv) velocities (angular root rows already from the SO(3) log).
        A: (F, nv) accelerations (same).
        fps: Frames per second, 1/s.
        root_q: First ``q`` index of the root.
        root_v: First ``v`` index of the root.
        frames: (F,) mask of the frames to replace (default all).
    """
    model, data = kin.model, kin.create_data()
    F = Q.shape[0]
    # the root joint's world frame: its placement in the universe times the free-flyer's own pose
    joint = next(j for j in range(1, model.njoints) if model.joints[j].idx_v == root_v)
    placement = model.jointPlacements[joint]
    R = placement.rotation @ Rotation.from_quat(Q[:, root_q + 3:root_q + 7]).as_matrix()
    p = placement.translation + Q[:, root_q:root_q + 3] @ placement.rotation.T
    c = np.array([pin.centerOfMass(model, data, q) for q in Q])
    rho = c - p
    local = np.einsum("fji,fj->fi", R, rho)  # R_i^T rho_i
    # x_j for j = i-1, i, i+1 with frame i's local offset (ends: one-sided)
    lo, hi = np.maximum(np.arange(F) - 1, 0), np.minimum(np.arange(F) + 1, F - 1)
    x_lo = p[lo] + np.einsum("fij,fj->fi", R[lo], local)
    x_hi = p[hi] + np.einsum("fij,fj->fi", R[hi], local)
    v_x = (x_hi - x_lo) * fps / (hi - lo)[:, None]
    a_x = (x_hi - 2.0 * c + x_lo) * fps * fps
    a_x[0], a_x[-1] = a_x[1], a_x[-2]
    w_b, alpha_b = V[:, root_v + 3:root_v + 6], A[:, root_v + 3:root_v + 6]
    w = np.einsum("fij,fj->fi", R, w_b)
    alpha = np.einsum("fij,fj->fi", R, alpha_b)
    v_p = v_x - cross(w, rho)
    a_p = a_x - cross(alpha, rho) - cross(w, cross(w, rho))
    v_lin = np.einsum("fji,fj->fi", R, v_p)
    a_lin = np.einsum("fji,fj->fi", R, a_p) - cross(w_b, v_lin)
    at = np.ones(F, dtype=bool) if frames is None else np.asarray(frames, dtype=bool)
    V[at, root_v:root_v + 3] = v_lin[at]
    A[at, root_v:root_v + 3] = a_lin[at]
    # moving joints: the CoM also moves in the root frame, and RNEA's implied CoM velocity and acceleration
    # (from the joints' differences) differ from the CoM's own central differences; a root translation
    # shifts both by itself, so the root rows take up the difference exactly
    c_v = (c[hi] - c[lo]) * fps / (hi - lo)[:, None]
    c_a = (c[hi] - 2.0 * c + c[lo]) * fps * fps
    c_a[0], c_a[-1] = c_a[1], c_a[-2]
    for i in np.flatnonzero(at):
        pin.centerOfMass(model, data, Q[i], V[i], A[i])
        V[i, root_v:root_v + 3] += R[i].T @ (c_v[i] - data.vcom[0])
        pin.centerOfMass(model, data, Q[i], V[i], A[i])
        A[i, root_v:root_v + 3] += R[i].T @ (c_a[i] - data.acom[0])


def motion_derivatives(kin: KinematicModel, Q: np.ndarray, fps: float, root_q: int = -1, root_v: int = -1,
                       at_com: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (module docstring); the free root's linear rows at the CoM on ``at_com``.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations.
        fps: Frames per second, 1/s.
        root_q: First ``q`` index of the free root (-1: none).
        root_v: First ``v`` index of the free root (-1: none).
        at_com: (F,) frames whose root rows are taken at the CoM (default all when the root is given).
    """
    Q = np.asarray(Q, dtype=float)
    V, A = differences_from_steps(tangent_steps(kin, Q), fps)
    if root_v >= 0 and Q.shape[0] >= 3 and (at_com is None or np.any(at_com)):
        root_at_com(kin, Q, V, A, fps, root_q, root_v, at_com)
    return V, A


def point_derivatives(P: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of (F, ..., 3) point trajectories by the same central differences."""
    return differences_from_steps(np.diff(np.asarray(P, dtype=float), axis=0), fps)
