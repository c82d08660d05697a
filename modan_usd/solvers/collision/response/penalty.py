"""Penalty contact forces: a spring-damper along the normal and regularized Coulomb friction.

For a point penetrating by ``depth > 0`` and moving with velocity ``v``
(normal component ``v_n = n . v``, n into the link):

    f_n = max(0, k depth - c v_n)                          [N]
    f_t = -min(mu f_n, c_t |v_t|) v_t / |v_t|              [N]

``k`` in [N/m], ``c`` in [N s/m]. A body of weight ``m g`` resting on ``N``
points sinks about ``m g / (N k)``: choose ``k`` from the penetration you
accept (:func:`stiffness_for`). These forces feed an explicit integrator or
the optimizer's force estimate; :mod:`.projection` and :mod:`.dynamics`
give hard (non-penetrating) responses.
"""

from __future__ import annotations

import numpy as np


def stiffness_for(weight_n: float, points: int, depth_m: float) -> float:
    """Spring stiffness [N/m] under which ``points`` springs hold ``weight_n`` at ``depth_m``."""
    return float(weight_n) / (max(int(points), 1) * float(depth_m))


def penalty_forces(distance_m: np.ndarray, normals: np.ndarray, velocities_mps: np.ndarray, *,
                   stiffness_npm: float, damping_nspm: float, friction: float = 0.8,
                   tangential_damping_nspm: float | None = None) -> np.ndarray:
    """World forces on links at contact points.

    Args:
        distance_m: (K,) signed distances (negative: penetration), m.
        normals: (K, 3) unit normals from the obstacle into the link.
        velocities_mps: (K, 3) world velocities of the points on the link, m/s.
        stiffness_npm: Normal spring stiffness k, N/m.
        damping_nspm: Normal damping c, N s/m.
        friction: Coulomb coefficient mu.
        tangential_damping_nspm: Slope of the regularized friction, N s/m (default: ``damping_nspm``).

    Returns:
        (K, 3) forces, N (zero for points that do not penetrate).
    """
    depth = np.maximum(-np.asarray(distance_m, dtype=float), 0.0)
    normals = np.asarray(normals, dtype=float)
    v = np.asarray(velocities_mps, dtype=float)
    v_n = (v * normals).sum(-1)
    f_n = np.where(depth > 0, np.maximum(stiffness_npm * depth - damping_nspm * v_n, 0.0), 0.0)
    v_t = v - v_n[:, None] * normals
    speed = np.linalg.norm(v_t, axis=1)
    c_t = damping_nspm if tangential_damping_nspm is None else tangential_damping_nspm
    magnitude = np.minimum(friction * f_n, c_t * speed)
    direction = np.divide(v_t, speed[:, None], out=np.zeros_like(v_t), where=speed[:, None] > 0)
    return f_n[:, None] * normals - magnitude[:, None] * direction
