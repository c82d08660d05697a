"""Convert between configurations ``q`` and UsdSkel joint-local transforms, over many frames.

UsdSkel stores, per joint, a local transform (translation, rotation, scale)
in skeleton units relative to the parent joint; the root's is relative to the
skeleton space. MODAN's configuration holds each joint's motion relative to
its rest transform (see :mod:`modan_usd.character.pinocchio_model`):

* non-root: ``T_local = T_rest * Rot(q_joint)`` (the translation stays the rest one);
* root: ``T_world_root = T_rest_world_root * M_free(q_root)`` and
  ``T_skel_root = T_world_skel^-1 T_world_root`` with translations divided by
  ``meters_per_skel_unit``.

All functions are vectorized over frames.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError


def _rest_arrays(character: Character) -> tuple[np.ndarray, np.ndarray]:
    T = np.stack([link.T_parent_joint for link in character.links])
    return T[:, :3, :3], T[:, :3, 3]


def q_to_local(kin: KinematicModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint-local UsdSkel transforms of configurations.

    Args:
        kin: The kinematic model (gives the layout of ``q``).
        Q: (F, nq) or (nq,) configurations.

    Returns:
        ``(translations, quaternions)``: (F, n, 3) in skeleton units and
        (F, n, 4) as x, y, z, w (the layout ``Vt.QuatfArray.FromNumpy`` takes).
    """
    character = kin.character
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    F, n = Q.shape[0], len(character.links)
    R_rest, t_rest = _rest_arrays(character)
    sigma = character.meters_per_skel_unit
    rot = np.broadcast_to(R_rest, (F, n, 3, 3)).copy()
    trans = np.broadcast_to(t_rest / sigma, (F, n, 3)).copy()
    for i, link in enumerate(character.links):
        iq = kin.idx_q[i]
        if link.joint_type == "spherical":
            rot[:, i] = R_rest[i] @ Rotation.from_quat(Q[:, iq:iq + 4]).as_matrix()
        elif link.joint_type == "revolute":
            rot[:, i] = R_rest[i] @ Rotation.from_rotvec(Q[:, iq, None] * link.axis).as_matrix()
        elif link.joint_type == "free":
            R_ff = Rotation.from_quat(Q[:, iq + 3:iq + 7]).as_matrix()
            R_world = R_rest[i] @ R_ff
            p_world = t_rest[i] + np.einsum("ij,fj->fi", R_rest[i], Q[:, iq:iq + 3])
            T_skel_world = np.linalg.inv(character.T_world_skel)
            rot[:, i] = T_skel_world[:3, :3] @ R_world
            trans[:, i] = (np.einsum("ij,fj->fi", T_skel_world[:3, :3], p_world) + T_skel_world[:3, 3]) / sigma
    quat = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(F, n, 4)
    return trans, quat


def local_to_q(kin: KinematicModel, translations: np.ndarray, quaternions: np.ndarray,
               *, axis_tolerance_rad: float = 1e-3) -> np.ndarray:
    """Configurations from joint-local UsdSkel transforms (inverse of :func:`q_to_local`).

    Args:
        kin: The kinematic model.
        translations: (F, n, 3) joint-local translations in skeleton units.
        quaternions: (F, n, 4) joint-local rotations, x, y, z, w.
        axis_tolerance_rad: How far a revolute joint's rotation may stray
            from its axis before the input is refused.

    Returns:
        (F, nq) configurations.

    Raises:
        InputError: When a revolute joint rotates about another axis.
    """
    character = kin.character
    translations = np.asarray(translations, dtype=float)
    F = translations.shape[0]
    R_rest, t_rest = _rest_arrays(character)
    sigma = character.meters_per_skel_unit
    R_local = Rotation.from_quat(np.asarray(quaternions, dtype=float).reshape(-1, 4)).as_matrix()
    R_local = R_local.reshape(F, -1, 3, 3)
    Q = np.tile(kin.neutral(), (F, 1))
    for i, link in enumerate(character.links):
        iq = kin.idx_q[i]
        if link.joint_type in ("spherical", "revolute"):
            R_q = np.einsum("ji,fjk->fik", R_rest[i], R_local[:, i])
            r = Rotation.from_matrix(R_q)
            if link.joint_type == "spherical":
                Q[:, iq:iq + 4] = r.as_quat()
            else:
                rotvec = r.as_rotvec()
                angle = rotvec @ link.axis
                off_axis = np.linalg.norm(rotvec - angle[:, None] * link.axis, axis=1)
                if off_axis.max() > axis_tolerance_rad:
                    raise InputError(
                        f"joint '{link.name}' is revolute about {link.axis.tolist()} but rotates "
                        f"{np.degrees(off_axis.max()):.3f} deg about another axis")
                Q[:, iq] = angle
        elif link.joint_type == "free":
            T_ws = character.T_world_skel
            R_world = np.einsum("ij,fjk->fik", T_ws[:3, :3], R_local[:, i])
            p_world = np.einsum("ij,fj->fi", T_ws[:3, :3], translations[:, i] * sigma) + T_ws[:3, 3]
            R_ff = np.einsum("ji,fjk->fik", R_rest[i], R_world)
            Q[:, iq:iq + 3] = np.einsum("ji,fj->fi", R_rest[i], p_world - t_rest[i])
            Q[:, iq + 3:iq + 7] = Rotation.from_matrix(R_ff).as_quat()
    return Q
