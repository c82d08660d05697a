"""Pose maths without GL: interpolation between samples, forward kinematics, linear blend skinning.

Conventions: column-vector 4x4 matrices; quaternions as x, y, z, w. A
UsdSkel joint-local transform is ``T @ R @ S`` (translate, rotate, scale);
between two samples UsdSkel interpolates translations and scales linearly
and rotations by the shortest-path slerp, and so does
:func:`interpolate_locals`, so a pose between samples equals UsdSkel's.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def decompose_trs(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split transforms ``T @ R @ S`` into translation, rotation and scale.

    Args:
        M: (..., 4, 4) affine transforms without shear.

    Returns:
        ``(t, q, s)``: (..., 3) translations, (..., 4) unit quaternions x, y, z, w,
        (..., 3) scales (a negative determinant flips the x scale).
    """
    A = M[..., :3, :3]
    s = np.linalg.norm(A, axis=-2)
    s = np.where(s > 0, s, 1.0)
    s[..., 0] *= np.where(np.linalg.det(A) < 0, -1.0, 1.0)
    R = A / s[..., None, :]
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(*A.shape[:-2], 4)
    return M[..., :3, 3].copy(), q, s


def compose_trs(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Inverse of :func:`decompose_trs`: (..., 4, 4) transforms ``T @ R @ S``."""
    shape = t.shape[:-1]
    R = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*shape, 3, 3)
    M = np.zeros((*shape, 4, 4))
    M[..., :3, :3] = R * s[..., None, :]
    M[..., :3, 3] = t
    M[..., 3, 3] = 1.0
    return M


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Shortest-path spherical interpolation of unit quaternions (x, y, z, w), row-wise."""
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-8
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / np.where(small, 1.0, sin))
    w1 = np.where(small, alpha, np.sin(alpha * theta) / np.where(small, 1.0, sin))
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def bracket(times: np.ndarray, t: float) -> tuple[int, int, float]:
    """Indices of the samples around ``t`` and the blend factor (held outside the range)."""
    n = len(times)
    if n == 1 or t <= times[0]:
        return 0, 0, 0.0
    if t >= times[-1]:
        return n - 1, n - 1, 0.0
    i = int(np.searchsorted(times, t, side="right")) - 1
    return i, i + 1, float((t - times[i]) / (times[i + 1] - times[i]))


def interpolate_locals(times: np.ndarray, t_local: np.ndarray, q_local: np.ndarray, s_local: np.ndarray,
                       t: float) -> np.ndarray:
    """Joint-local transforms at time ``t`` from sampled components.

    Args:
        times: (F,) increasing sample times.
        t_local: (F, J, 3) translations.
        q_local: (F, J, 4) rotations (x, y, z, w).
        s_local: (F, J, 3) scales.
        t: The time code.

    Returns:
        (J, 4, 4) local transforms.
    """
    i, k, a = bracket(times, t)
    if i == k or a == 0.0:
        return compose_trs(t_local[i], q_local[i], s_local[i])
    trans = (1 - a) * t_local[i] + a * t_local[k]
    scale = (1 - a) * s_local[i] + a * s_local[k]
    return compose_trs(trans, slerp(q_local[i], q_local[k], a), scale)


def forward_kinematics(parents: np.ndarray, T_local: np.ndarray) -> np.ndarray:
    """Skeleton-space joint transforms from local ones (parents precede children, as UsdSkel requires)."""
    out = np.empty_like(T_local)
    for j, p in enumerate(parents):
        out[j] = T_local[j] if p < 0 else out[p] @ T_local[j]
    return out


def skin_points(points: np.ndarray, joint_indices: np.ndarray, joint_weights: np.ndarray,
                palette: np.ndarray) -> np.ndarray:
    """Linear blend skinning, as UsdSkel's ``SkinPointsLBS`` (weights used as authored).

    Args:
        points: (P, 3) points in bind space (``geomBindTransform`` applied).
        joint_indices: (P, k) palette indices; -1 means the identity.
        joint_weights: (P, k) weights.
        palette: (J, 4, 4) skinning transforms.

    Returns:
        (P, 3) skinned points in skeleton space.
    """
    padded = np.concatenate([palette, np.eye(4)[None]], axis=0)
    M = np.einsum("pk,pkij->pij", joint_weights, padded[joint_indices])
    return np.einsum("pij,pj->pi", M[:, :3, :3], points) + M[:, :3, 3]


def apply(M: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 affine transform to (..., 3) points."""
    return points @ M[:3, :3].T + M[:3, 3]


def rigid_part(M: np.ndarray) -> np.ndarray:
    """Drop the (uniform) scale of (..., 4, 4) transforms: unit-length rotation columns."""
    out = np.array(M, dtype=float)
    out[..., :3, :3] /= np.linalg.norm(out[..., :3, :3], axis=-2, keepdims=True)
    return out


def interpolate_rigid(T0: np.ndarray, T1: np.ndarray, alpha: float) -> np.ndarray:
    """Blend two rigid transforms: lerp the translation, slerp the rotation."""
    if alpha == 0.0:
        return np.array(T0, dtype=float)
    q0 = Rotation.from_matrix(T0[:3, :3]).as_quat()
    q1 = Rotation.from_matrix(T1[:3, :3]).as_quat()
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(slerp(q0, q1, alpha)).as_matrix()
    out[:3, 3] = (1 - alpha) * T0[:3, 3] + alpha * T1[:3, 3]
    return out
