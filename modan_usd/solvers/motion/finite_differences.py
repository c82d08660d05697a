"""Velocities and accelerations of a sampled motion by central differences on the manifold.

With ``h = 1 / fps`` and ``d_i = q_{i+1} (-) q_i`` (Pinocchio's ``difference``:
the tangent vector, in the frame of ``q_i``, that ``integrate`` maps ``q_i``
onto ``q_{i+1}``; SE(3) log for the free root, SO(3) log for a spherical
joint, plain subtraction for an angle):

* ``v_i = (d_{i-1} + d_i) / (2 h)`` inside, ``v_0 = d_0 / h``, ``v_{F-1} = d_{F-2} / h``;
* ``a_i = (d_i - d_{i-1}) / h^2`` inside, ``a_0 = a_1``, ``a_{F-1} = a_{F-2}``.

Both are second-order accurate inside for smooth motions, exact for constant
body velocities and, for the angles and a non-rotating root, for quadratic
motion. The accelerations are the derivatives of Pinocchio's velocities
(body twists for the root), the ones RNEA and ABA take.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError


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
    for i in range(Q.shape[0] - 1):
        out[i] = pin.difference(model, Q[i], Q[i + 1])
    return out


def velocities_accelerations(kin: KinematicModel, Q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Manifold finite-difference velocities and accelerations of every frame.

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


def differences_from_steps(D: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations from (F - 1, ...) steps along the first axis (module docstring rules)."""
    F = D.shape[0] + 1
    V = np.empty((F,) + D.shape[1:])
    V[0], V[-1] = D[0] * fps, D[-1] * fps
    V[1:-1] = 0.5 * fps * (D[:-1] + D[1:])
    A = np.zeros((F,) + D.shape[1:])
    if F >= 3:
        A[1:-1] = (D[1:] - D[:-1]) * fps * fps
        A[0], A[-1] = A[1], A[-2]
    return V, A


def point_derivatives(P: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of (F, ..., 3) point trajectories by the same central differences."""
    return differences_from_steps(np.diff(np.asarray(P, dtype=float), axis=0), fps)
