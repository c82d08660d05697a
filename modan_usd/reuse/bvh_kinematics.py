"""Forward kinematics of a BVH file on its own terms (numpy only, no Pinocchio), over all frames.

BVH conventions: a joint's local transform is ``Trans(t) Rot``, where ``t``
is its ``OFFSET`` with any position channel replacing the matching
component, and ``Rot`` is the product of the rotation channels in file order
(``Zrotation Yrotation Xrotation`` gives ``Rz Ry Rx``: intrinsic rotations, the
first listed outermost), angles in degrees. A point ``x`` of a joint's frame
is ``T_parent_joint x`` in its parent's frame. At zero channels every joint
frame is aligned with the file's world axes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.reuse.bvh import Bvh

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _axis_matrices(angles_rad: np.ndarray, axis: str) -> np.ndarray:
    """(F, 3, 3) rotations about one coordinate axis."""
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    R = np.zeros((len(angles_rad), 3, 3))
    a = _AXIS[axis.upper()]
    b, d = (a + 1) % 3, (a + 2) % 3
    R[:, a, a] = 1.0
    R[:, b, b] = c
    R[:, d, d] = c
    R[:, b, d] = -s
    R[:, d, b] = s
    return R


def euler_matrices(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices of intrinsic Euler angles (BVH order).

    Args:
        angles_deg: (F, k) angles in degrees, one column per axis of ``order``.
        order: Axes in file order, e.g. ``"ZYX"`` (repeats allowed; ``""``: identity).

    Returns:
        (F, 3, 3) ``R = R_order[0] R_order[1] ...``.
    """
    angles = np.radians(np.asarray(angles_deg, dtype=float))
    angles = angles.reshape(len(angles), len(order))
    R = np.tile(np.eye(3), (len(angles), 1, 1))
    for k, axis in enumerate(order):
        R = R @ _axis_matrices(angles[:, k], axis)
    return R


def euler_quaternions(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Quaternions (x, y, z, w) of intrinsic Euler angles, the same rotations as :func:`euler_matrices`."""
    half = 0.5 * np.radians(np.asarray(angles_deg, dtype=float))
    half = half.reshape(len(half), len(order))
    q = np.zeros((len(half), 4))
    q[:, 3] = 1.0
    for k, axis in enumerate(order):
        e = np.zeros_like(q)
        e[:, _AXIS[axis.upper()]] = np.sin(half[:, k])
        e[:, 3] = np.cos(half[:, k])
        q = quaternion_product(q, e)
    return q


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product of x, y, z, w quaternions (the rotation ``a`` then ``b`` in ``a``'s frame)."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=1)


def matrices_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (degrees, BVH order) of rotation matrices, unwrapped over frames.

    Args:
        R: (F, 3, 3) rotations.
        order: Three distinct axes, e.g. ``"ZXY"``.

    Returns:
        (F, 3) angles in degrees; consecutive frames differ by less than 180 degrees per angle.
    """
    angles = Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler(order.upper(), degrees=True)
    return np.degrees(np.unwrap(np.radians(angles), axis=0))


def _local(bvh: Bvh, rotations: Callable[[np.ndarray, str], np.ndarray], identity: np.ndarray,
           ) -> tuple[np.ndarray, np.ndarray]:
    F, n = bvh.n_frames, len(bvh.joints)
    R = np.empty((F, n, *identity.shape))
    t = np.empty((F, n, 3))
    starts = bvh.channel_starts
    for i, joint in enumerate(bvh.joints):
        t[:, i] = joint.offset
        rot_cols, rot_order = [], ""
        for k, name in enumerate(joint.channels):
            column = bvh.motion[:, starts[i] + k]
            if name.endswith("position"):
                t[:, i, _AXIS[name[0]]] = column
            else:
                rot_cols.append(column)
                rot_order += name[0]
        R[:, i] = rotations(np.stack(rot_cols, axis=1), rot_order) if rot_order else identity
    return R, t


def local_transforms(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Joint-local rotations and translations of every frame.

    Returns:
        ``(R, t)``: (F, n, 3, 3) rotations and (F, n, 3) translations in file units.
    """
    return _local(bvh, euler_matrices, np.eye(3))


def local_quaternions(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`local_transforms` with rotations as (F, n, 4) x, y, z, w quaternions."""
    return _local(bvh, euler_quaternions, np.array([0.0, 0.0, 0.0, 1.0]))


def world_transforms(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint in every frame.

    Returns:
        ``(R_world, p_world)``: (F, n, 3, 3) and (F, n, 3), file units.
    """
    R, t = local_transforms(bvh)
    Rw = np.empty_like(R)
    pw = np.empty_like(t)
    for i, joint in enumerate(bvh.joints):
        if joint.parent < 0:
            Rw[:, i], pw[:, i] = R[:, i], t[:, i]
        else:
            p = joint.parent
            Rw[:, i] = Rw[:, p] @ R[:, i]
            pw[:, i] = pw[:, p] + np.einsum("fij,fj->fi", Rw[:, p], t[:, i])
    return Rw, pw


def end_site_positions(bvh: Bvh, R_world: np.ndarray, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions of every ``End Site``.

    Args:
        bvh: The file.
        R_world: (F, n, 3, 3) from :func:`world_transforms`.
        p_world: (F, n, 3) from :func:`world_transforms`.

    Returns:
        ``(owners, positions)``: (k,) joint index of each end site and (F, k, 3) positions, file units.
    """
    owners = [i for i, j in enumerate(bvh.joints) for _ in range(len(j.end_sites))]
    if not owners:
        return np.zeros(0, dtype=int), np.zeros((bvh.n_frames, 0, 3))
    offsets = np.concatenate([j.end_sites for j in bvh.joints])
    owners_arr = np.array(owners, dtype=int)
    pos = p_world[:, owners_arr] + np.einsum("fkij,kj->fki", R_world[:, owners_arr], offsets)
    return owners_arr, pos


def rest_positions(bvh: Bvh, *, end_sites: bool = False) -> np.ndarray:
    """Joint positions with every channel at zero (the offsets alone), file units.

    Args:
        bvh: The file.
        end_sites: Append the end sites' positions after the joints'.

    Returns:
        (n, 3), or (n + k, 3) with end sites.
    """
    p = np.zeros((len(bvh.joints), 3))
    for i, joint in enumerate(bvh.joints):
        p[i] = joint.offset + (p[joint.parent] if joint.parent >= 0 else 0.0)
    if not end_sites:
        return p
    ends = [p[i] + e for i, j in enumerate(bvh.joints) for e in j.end_sites]
    return np.vstack([p, *ends]) if ends else p
