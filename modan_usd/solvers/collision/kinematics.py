"""Link placements for many frames at once.

Pinocchio computes forward kinematics in about 5 us per frame, but reading
its ``oMf`` placements back into numpy costs about 6 us per link from Python
(measured: 170 us per frame for 21 links). Interference checking needs every
link of every frame, so this module chains the same joint transforms in numpy
over all frames at once (about 2 us per frame for 1000 frames). The result is
tested against :func:`modan_usd.character.pinocchio_model.link_placements`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError


def quat_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices of (..., 4) quaternions stored x, y, z, w (normalized first)."""
    q = quat_xyzw / np.linalg.norm(quat_xyzw, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def axis_angle_to_matrix(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices (F, 3, 3) about one unit ``axis`` by (F,) angles (Rodrigues)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angle_rad)[:, None, None], np.cos(angle_rad)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def check_configurations(kin: KinematicModel, Q: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
    """Configurations as a finite (F, nq) array.

    Raises:
        InputError: For a wrong size or non-finite values (naming the first bad frame or time).
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.ndim != 2 or Q.shape[1] != kin.nq:
        raise InputError(f"configurations must have {kin.nq} columns, got shape {Q.shape}")
    bad = ~np.isfinite(Q).all(axis=1)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        when = f"time {times[f]:g}" if times is not None else f"frame {f}"
        raise InputError(f"the configuration at {when} has non-finite values (a NaN or infinite transform); "
                         f"{int(bad.sum())} frames are affected")
    return Q


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) quaternions stored x, y, z, w."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


@dataclass(frozen=True, eq=False)
class _Layout:
    """Index arrays of a model, computed once per model."""

    quat_links: np.ndarray  # links whose rotation is a quaternion in q (spherical, free)
    quat_cols: np.ndarray  # (n, 4) columns of those quaternions
    rev_links: np.ndarray
    rev_cols: np.ndarray
    rev_axes: np.ndarray  # (n_rev, 3) unit axes
    q_rest: np.ndarray  # (n_links, 4) rest rotations of the joint frames
    rotated: np.ndarray  # (n_links,) rest rotation differs from identity
    parents: np.ndarray
    levels: tuple[tuple[np.ndarray, np.ndarray], ...]  # (links, their parents) by depth, root excluded
    p_rest: np.ndarray  # (n_links, 3) rest offsets, m


@lru_cache(maxsize=64)
def _layout(kin: KinematicModel) -> _Layout:
    from scipy.spatial.transform import Rotation

    links = kin.character.links
    quat = [(i, int(kin.idx_q[i]) + (3 if link.joint_type == "free" else 0))
            for i, link in enumerate(links) if link.joint_type in ("spherical", "free")]
    rev = [(i, int(kin.idx_q[i])) for i, link in enumerate(links) if link.joint_type == "revolute"]
    q_rest = Rotation.from_matrix(np.stack([link.T_parent_joint[:3, :3] for link in links])).as_quat()
    parents = np.array([link.parent for link in links])
    depth = np.zeros(len(links), dtype=int)
    for i in range(len(links)):
        depth[i] = 0 if parents[i] < 0 else depth[parents[i]] + 1
    levels = tuple((np.flatnonzero(depth == d), parents[depth == d]) for d in range(1, int(depth.max()) + 1))
    return _Layout(
        quat_links=np.array([i for i, _ in quat], dtype=int),
        quat_cols=np.array([c for _, c in quat], dtype=int).reshape(-1, 1) + np.arange(4),
        rev_links=np.array([i for i, _ in rev], dtype=int), rev_cols=np.array([c for _, c in rev], dtype=int),
        rev_axes=np.array([links[i].axis / np.linalg.norm(links[i].axis) for i, _ in rev]).reshape(-1, 3),
        q_rest=q_rest, rotated=~np.isclose(q_rest[:, 3], 1.0, rtol=0.0, atol=1e-15), parents=parents,
        levels=levels, p_rest=np.stack([link.T_parent_joint[:3, 3] for link in links]))


def local_quaternions(kin: KinematicModel, Q: np.ndarray) -> np.ndarray:
    """Rotation of every link's joint frame relative to its parent's, as (F, n, 4) quaternions (x, y, z, w)."""
    lay = _layout(kin)
    F, n = Q.shape[0], len(lay.parents)
    q = np.zeros((F, n, 4))
    q[..., 3] = 1.0
    if lay.quat_links.size:
        quats = Q[:, lay.quat_cols]
        q[:, lay.quat_links] = quats / np.linalg.norm(quats, axis=-1, keepdims=True)
    if lay.rev_links.size:
        half = 0.5 * Q[:, lay.rev_cols]
        q[:, lay.rev_links, :3] = np.sin(half)[..., None] * lay.rev_axes
        q[:, lay.rev_links, 3] = np.cos(half)
    if lay.rotated.any():
        q[:, lay.rotated] = quat_multiply(lay.q_rest[lay.rotated], q[:, lay.rotated])
    return q


def batch_link_frames(kin: KinematicModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations and positions of every link's joint frame in the world, for every frame.

    Rotations are chained as quaternions, one depth level of the tree at a
    time (cheaper than stacked 3x3 products in numpy), and turned into
    matrices in one call; positions follow from one batched product of each
    parent's rotation with the rest offsets.

    Args:
        kin: The kinematic model (gives the layout of ``q``).
        Q: (F, nq) or (nq,) configurations.

    Returns:
        ``(R_world_link, p_world_link)``: (F, n_links, 3, 3) and (F, n_links, 3), m.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    lay = _layout(kin)
    q = local_quaternions(kin, Q)
    for children, parents in lay.levels:
        q[:, children] = quat_multiply(q[:, parents], q[:, children])
    R = quat_to_matrix(q)
    offset = np.einsum("fnij,nj->fni", R[:, np.maximum(lay.parents, 0)], lay.p_rest)
    p = np.empty_like(offset)
    root = int(np.flatnonzero(lay.parents < 0)[0])
    p[:, root] = lay.p_rest[root]
    root_link = kin.character.links[root]
    if root_link.joint_type == "free":  # q holds the translation in the rest joint frame
        iq = int(kin.idx_q[root])
        p[:, root] += Q[:, iq:iq + 3] @ root_link.T_parent_joint[:3, :3].T
    for children, parents in lay.levels:
        p[:, children] = p[:, parents] + offset[:, children]
    return R, p


def batch_link_placements(kin: KinematicModel, Q: np.ndarray) -> np.ndarray:
    """World transforms of every link's joint frame, for every frame.

    Args:
        kin: The kinematic model (gives the layout of ``q``).
        Q: (F, nq) or (nq,) configurations.

    Returns:
        (F, n_links, 4, 4) ``T_world_link``, translations in m.
    """
    R, p = batch_link_frames(kin, Q)
    T = np.zeros(R.shape[:2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T
