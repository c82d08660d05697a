"""Align two characters' rest poses joint by joint, and carry world rotations from one to the other.

Rest poses may differ in posture (A-pose against T-pose, splayed legs) and
in joint frame orientations. For every mapped target joint ``j`` (source
joint ``i``) the alignment ``A_j`` is the world rotation that best turns the
target's rest *bone directions* onto the source's: the directions from the
joint to its nearest mapped descendants that are not at the joint itself
(one direction: the smallest such rotation; several: the least-squares
rotation, Kabsch/Wahba; none, as for a hand without mapped fingers: the
nearest mapped ancestor's ``A``). A motion is then carried over as::

    R_world_j(t) = D_i(t) A_j R_world_j,rest      with  D_i(t) = R_world_i(t) R_world_i,rest^T

so each target bone points where the source bone points, whatever the rest
orientations of their joint frames. Both worlds are first turned so their
up axes agree (``W``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

MIN_BONE_FRACTION = 1e-3


def smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 3x3 rotation of least angle taking direction ``a`` onto direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(a, helper)
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()


def _spread(u: np.ndarray, min_sine: float = 0.05) -> bool:
    """Whether unit directions span a plane (some pair more than about 3 degrees apart)."""
    return any(np.linalg.norm(np.cross(u[a], u[b])) > min_sine for a in range(len(u)) for b in range(a + 1, len(u)))


def _descendants(parents: np.ndarray, i: int) -> set[int]:
    out, frontier = set(), [i]
    while frontier:
        node = frontier.pop()
        kids = [k for k, p in enumerate(parents) if p == node]
        out.update(kids)
        frontier += kids
    return out


def rest_alignments(p_src: np.ndarray, parents_src: np.ndarray, p_tgt: np.ndarray, parents_tgt: np.ndarray,
                    pairs: dict[int, int], W: np.ndarray) -> dict[int, np.ndarray]:
    """``A_j`` for every mapped target joint (module doc).

    Args:
        p_src: (n_s, 3) source rest positions, source world, m.
        parents_src: (n_s,) source parents.
        p_tgt: (n_t, 3) target rest positions, target world, m.
        parents_tgt: (n_t,) target parents (parents first).
        pairs: Target joint -> source joint.
        W: 3x3 rotation from the source world to the target world.

    Returns:
        Target joint -> 3x3 alignment in the target world.
    """
    p_src = p_src @ W.T
    eps_s = MIN_BONE_FRACTION * max(float(np.ptp(p_src, axis=0).max()), 1e-9)
    eps_t = MIN_BONE_FRACTION * max(float(np.ptp(p_tgt, axis=0).max()), 1e-9)
    kids_t = [[k for k, p in enumerate(parents_tgt) if p == j] for j in range(len(parents_tgt))]
    out: dict[int, np.ndarray] = {}
    for j in range(len(parents_tgt)):
        if j not in pairs:
            continue
        i = pairs[j]
        below_s = _descendants(parents_src, i)
        u_s, u_t = [], []
        frontier = list(kids_t[j])
        while frontier:
            k = frontier.pop(0)
            if k in pairs and pairs[k] in below_s:
                ds, dt = p_src[pairs[k]] - p_src[i], p_tgt[k] - p_tgt[j]
                if np.linalg.norm(ds) > eps_s and np.linalg.norm(dt) > eps_t:
                    u_s.append(ds / np.linalg.norm(ds))
                    u_t.append(dt / np.linalg.norm(dt))
                    continue
            frontier += kids_t[k]
        if len(u_s) >= 2 and _spread(np.array(u_t)) and _spread(np.array(u_s)):
            rot, _ = Rotation.align_vectors(np.array(u_s), np.array(u_t))
            out[j] = rot.as_matrix()
        elif u_s:
            out[j] = smallest_rotation(np.mean(u_t, axis=0), np.mean(u_s, axis=0))
        else:
            node = parents_tgt[j]
            while node >= 0 and node not in out:
                node = parents_tgt[node]
            out[j] = out[node] if node >= 0 else np.eye(3)
    return out


def transfer_rotations(R_src: np.ndarray, R_src_rest: np.ndarray, R_tgt_rest: np.ndarray, pairs: dict[int, int],
                       alignments: dict[int, np.ndarray], W: np.ndarray) -> dict[int, np.ndarray]:
    """World rotations of the mapped target joints over a motion.

    Args:
        R_src: (F, n_s, 3, 3) source world rotations.
        R_src_rest: (n_s, 3, 3) source rest world rotations.
        R_tgt_rest: (n_t, 3, 3) target rest world rotations.
        pairs: Target joint -> source joint.
        alignments: From :func:`rest_alignments`.
        W: Source world -> target world.

    Returns:
        Target joint -> (F, 3, 3) world rotations.
    """
    out = {}
    for j, i in pairs.items():
        D = W @ R_src[:, i] @ R_src_rest[i].T @ W.T
        out[j] = D @ (alignments[j] @ R_tgt_rest[j])
    return out
