"""The root's correction over the whole motion: one Gauss-Newton step on the root residual.

The six root coordinates are the ones no torque drives: their accelerations
must be what the contacts (or nothing, in flight) produce. Let ``r_i`` be the
weighted root residual of frame ``i`` (``W`` of :mod:`.friction`, root origin,
world axes) and ``u_i`` the root's spatial position change (world axes). A
rigid change of the root's acceleration by ``(D2 u)_i / h^2`` changes the
generalized root force by ``M_rr,i`` times it (the composite inertia of the
whole body at the root), and the residual by ``P_i`` of that, where

    P_i = lambda^2 (B_i B_i^T + lambda^2 I)^-1

is what the contacts cannot absorb: ``B_i`` are the weighted root rows of the
pyramid edges in the frame's active set (``P = I`` in flight, ``P ~ 0`` for a
stance whose cones can take any change). With ``G_i = P_i W M_rr,i`` the step
solves

    min_u  sum_i || r_i + G_i (D2 u)_i / h^2 ||^2 + || K_i (D2 u)_i / h^2 ||^2
           + sum_i || (x_i + T_i (D2 u)_i / h^2) / l ||^2 + sum_i || N_i u_i ||^2 + mu ||u||^2,
    u = 0 on held frames,

coupling every frame (held ones included) through the second difference, so
a velocity jump at a kept key is smoothed into the free frames where the
contacts can absorb it. ``K_i = sqrt(beta) W M_rr,i`` on frames with contacts
(Levenberg-Marquardt damping in the force metric) keeps a stance from taking
more of a change than its cones can plausibly absorb, since ``P_i`` only
holds while the active set does. The third sum keeps joints within their torque
limits: ``x_i`` the torque above the limit of each saturated joint and ``T_i``
its sensitivity to the root's acceleration (:func:`torque_sensitivity`), so a
hard landing is spread over the frames after it. ``N_i = sqrt(gamma) W M_rr,i / h^2``
asks each frame to stay near where it is, in the same force units; it anchors a
motion without held frames (``keys="replace"``) and damps every step. The normal
equations are block-pentadiagonal (6 x 6 blocks) and solved banded in O(F).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.solvers.motion.integration import solve_banded_spd
from modan_usd.solvers.motion.root_kernels import root_blocks
from modan_usd.solvers.motion.spd_kernels import spd_inverse

STENCIL = np.array([1.0, -2.0, 1.0])


@njit(cache=True, nogil=True)
def _stencil_blocks(Hc: np.ndarray, gc: np.ndarray, stencil: np.ndarray, blocks: np.ndarray,
                    rhs: np.ndarray) -> None:
    """Add ``s_a s_b Hc`` to ``blocks[b - a]`` and ``-s_a gc`` to ``rhs``, in NumPy's order of the loops."""
    n_c = Hc.shape[0]
    for a in range(3):
        for p in range(n_c):
            for i in range(6):
                rhs[a + p, i] -= stencil[a] * gc[p, i]
        for b in range(a, 3):
            s = stencil[a] * stencil[b]
            for p in range(n_c):
                for i in range(6):
                    for j in range(6):
                        blocks[b - a, a + p, i, j] += s * Hc[p, i, j]


@njit(cache=True, nogil=True)
def _stencil_system(H: np.ndarray, g: np.ndarray, proximity: np.ndarray, stencil: np.ndarray, blocks: np.ndarray,
                    rhs: np.ndarray, free: np.ndarray, index: np.ndarray, held: np.ndarray) -> int:
    """The normal equations' blocks and right-hand side (F >= 3) and the free frames, in NumPy's order.

    As ``Hc, gc = H[1:-1].copy(), g[1:-1].copy()``, ``Hc[0] += H[0]``, ``Hc[-1] += H[-1]`` (``gc`` alike),
    ``blocks = zeros; rhs = zeros; blocks[0] += proximity`` (a (0, 6, 6) ``proximity``: none), then
    :func:`_stencil_blocks`; ``free = flatnonzero(~held)``, ``index[free] = arange(n)`` (-1 elsewhere).

    Returns:
        ``n``, the count of free frames (``free[:n]`` written).
    """
    F = H.shape[0]
    Hc, gc = H[1:F - 1].copy(), g[1:F - 1].copy()
    last = Hc.shape[0] - 1
    for i in range(6):
        for j in range(6):
            Hc[0, i, j] += H[0, i, j]
    for i in range(6):
        for j in range(6):
            Hc[last, i, j] += H[F - 1, i, j]
    for i in range(6):
        gc[0, i] += g[0, i]
    for i in range(6):
        gc[last, i] += g[F - 1, i]
    blocks[:] = 0.0
    rhs[:] = 0.0
    if proximity.shape[0]:
        for p in range(F):
            for i in range(6):
                for j in range(6):
                    blocks[0, p, i, j] += proximity[p, i, j]
    _stencil_blocks(Hc, gc, stencil, blocks, rhs)
    n = 0
    for p in range(F):
        index[p] = -1
        if not held[p]:
            free[n], index[p] = p, n
            n += 1
    return n


@njit(cache=True, nogil=True)
def _band(blocks: np.ndarray, held: np.ndarray, index: np.ndarray, shift: float, ab: np.ndarray) -> None:
    """Upper banded form ``ab`` (18, 6 n) of the block-pentadiagonal matrix on the free frames.

    ``shift`` is added to the diagonal; every entry of an off-diagonal block and the upper half
    of a diagonal one is written once.
    """
    upper = ab.shape[0] - 1
    F = blocks.shape[1]
    for o in range(3):
        for p in range(F - o):
            if held[p] or held[p + o]:
                continue
            r0, c0 = 6 * index[p], 6 * index[p + o]
            for i in range(6):
                for j in range(6):
                    if o == 0 and j < i:
                        continue
                    v = blocks[o, p, i, j] + (shift if (o == 0 and i == j) else 0.0)
                    ab[upper + r0 + i - c0 - j, c0 + j] += v


def absorbed_inverse(root_columns: np.ndarray, free_sets: np.ndarray, weights: np.ndarray,
                     regularization: float) -> np.ndarray:
    """``(B~ B~^T + lambda^2 I)^-1`` (F, 6, 6), ``B~ = W B_r`` the weighted root rows of the active edges.

    Shared by :func:`root_sensitivity` and :func:`torque_sensitivity` (a batched Cholesky solve,
    :mod:`.spd_kernels`).
    """
    B = weights[None, :, None] * root_columns * free_sets[:, None, :]
    A = B @ B.transpose(0, 2, 1)
    A[:, np.arange(6), np.arange(6)] += regularization ** 2
    return spd_inverse(A)


def root_sensitivity(M_rr: np.ndarray, root_columns: np.ndarray, free_sets: np.ndarray, weights: np.ndarray,
                     regularization: float, *, inner: np.ndarray | None = None) -> np.ndarray:
    """``G_i = P_i W M_rr,i`` in the root frame of each frame.

    Args:
        M_rr: (F, 6, 6) root block of the joint-space inertia.
        root_columns: (F, 6, m) root rows of the pyramid-edge generalized forces (unweighted).
        free_sets: (F, m) active sets of the distribution.
        weights: (6,) root row weights ``W``.
        regularization: ``lambda`` of the distribution.
        inner: (F, 6, 6) :func:`absorbed_inverse` of the same, if already computed.

    Returns:
        (F, 6, 6).
    """
    if inner is None:
        inner = absorbed_inverse(root_columns, free_sets, weights, regularization)
    return (regularization ** 2 * inner) @ (weights[:, None] * M_rr)


def torque_sensitivity(M: np.ndarray, root_v: int, joint_columns: np.ndarray, root_columns: np.ndarray,
                       free_sets: np.ndarray, weights: np.ndarray, regularization: float, *,
                       inner: np.ndarray | None = None, rows: np.ndarray | None = None,
                       frames: np.ndarray | None = None) -> np.ndarray:
    """How the joint torques change with a rigid change of the root acceleration, contact forces adapting.

    ``d tau = (S M_{:,r} - B_j B~^T (B~ B~^T + lambda^2 I)^-1 W M_rr) da_r`` with ``B~ = W B_r`` the
    weighted root rows of the active edges and ``B_j`` their joint rows: the root's inertial force
    change, minus what the redistributed contact forces take through the joints.

    Args:
        M: (F, nv, nv) joint-space inertia.
        root_v: First velocity index of the root.
        joint_columns: (F, nj, m) joint rows of the edges' generalized forces.
        root_columns: (F, 6, m) root rows of the same.
        free_sets: (F, m) active sets.
        weights: (6,) root row weights ``W``.
        regularization: ``lambda``.
        inner: (F, 6, 6) :func:`absorbed_inverse` of the same, if already computed.
        rows: (F, W) velocity indices of the joints whose rows are wanted (``joint_columns`` then holds
            those rows, (F, W, m)); default every joint's.
        frames: (F,) with ``rows``: the frames of ``M`` the entries are (``M`` then holds every frame; its
            entries are read in place, :func:`.root_kernels.root_blocks`); default ``M`` holds just these.

    Returns:
        (F, nj, 6) (or (F, W, 6)) in the root frame.
    """
    r = slice(root_v, root_v + 6)
    if rows is None:
        joints = np.ones(M.shape[1], dtype=bool)
        joints[r] = False
        M_jr, M_rr = M[:, joints][:, :, r], M[:, r, r]
    else:
        at = np.arange(rows.shape[0]) if frames is None else np.asarray(frames, dtype=np.int64)
        M_jr, M_rr = np.empty(rows.shape + (6,)), np.empty((rows.shape[0], 6, 6))
        root_blocks(M, at, np.ascontiguousarray(rows, dtype=np.int64), root_v, M_jr, M_rr)
    Bt = weights[None, :, None] * root_columns * free_sets[:, None, :]
    Bj = joint_columns * free_sets[:, None, :]
    if inner is None:
        inner = absorbed_inverse(root_columns, free_sets, weights, regularization)
    return M_jr - Bj @ Bt.transpose(0, 2, 1) @ inner @ (weights[:, None] * M_rr)


def root_step(G: np.ndarray, r: np.ndarray, held: np.ndarray, h: float, *, proximity: np.ndarray | None = None,
              smallest: float = 1e-9) -> np.ndarray:
    """The Gauss-Newton root step.

    Args:
        G: (F, K, 6) row sensitivities to the root acceleration (world axes): the weighted root
            residual, any torque-excess rows and damping rows.
        r: (F, K) their current values (zero for damping rows).
        held: (F,) frames whose root stays fixed.
        h: Time step, s.
        proximity: (F, 6, 6) optional ``N_i``: adds ``||N_i u_i||^2``, a wish to stay near (Levenberg-Marquardt).
        smallest: ``mu`` relative to the largest diagonal entry of the normal matrix.

    Returns:
        (F, 6) root changes (linear m, angular rad), world axes; zero on held frames.
    """
    Gt = G.transpose(0, 2, 1)
    return root_step_normal(Gt @ G / h ** 4, (Gt @ r[..., None])[..., 0] / h ** 2, held,
                            proximity=None if proximity is None else proximity.transpose(0, 2, 1) @ proximity,
                            smallest=smallest)


def root_step_normal(H: np.ndarray, g: np.ndarray, held: np.ndarray, *, proximity: np.ndarray | None = None,
                     smallest: float = 1e-9) -> np.ndarray:
    """:func:`root_step` from each frame's normal blocks ``H_i = G_i^T G_i / h^4``, ``g_i = G_i^T r_i / h^2``.

    Args:
        H: (F, 6, 6) per-frame normal matrices (symmetric).
        g: (F, 6) per-frame gradients.
        held: (F,) frames whose root stays fixed.
        proximity: (F, 6, 6) optional ``N_i^T N_i``.
        smallest: ``mu`` relative to the largest diagonal entry of the normal matrix.

    Returns:
        (F, 6) root changes, world axes; zero on held frames.
    """
    F = g.shape[0]
    if F < 3:
        raise IndexError(f"the root step needs at least 3 frames; got {F}")
    # rows 0 and 1 share the stencil centred on frame 1, rows F-2 and F-1 the one on F-2
    blocks = np.empty((3, F, 6, 6))  # blocks[o, p] couples frames p and p + o
    rhs = np.empty((F, 6))
    held = np.ascontiguousarray(held, dtype=bool)
    free, index = np.empty(F, dtype=np.int64), np.empty(F, dtype=np.int64)
    n = _stencil_system(np.ascontiguousarray(H, dtype=float), np.ascontiguousarray(g, dtype=float),
                        np.zeros((0, 6, 6)) if proximity is None else np.ascontiguousarray(proximity, dtype=float),
                        STENCIL, blocks, rhs, free, index, held)
    free = free[:n]
    u = np.zeros((F, 6))
    if n == 0:
        return u
    ab = np.zeros((6 * 2 + 6, 6 * n))
    diag_max = max(float(np.einsum("fii->", blocks[0][free]) / (6 * n)), 1e-300)
    _band(blocks, held, index, smallest * diag_max, ab)
    u[free] = solve_banded_spd(ab, rhs[free].ravel()).reshape(n, 6)
    return u
