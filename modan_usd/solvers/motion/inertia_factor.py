"""The joint-space inertia's tree-sparse factorization ``M = U D U^T`` (numba), used instead of ``M^-1``.

Pinocchio numbers the velocity coordinates depth first: the coordinates a
coordinate ``j`` supports (its subtree) are ``j .. j + n_j - 1``, ``n_j`` =
``data.nvSubtree_fromRow[j]``, and ``M_ij = 0`` unless one of ``i, j`` is in
the other's subtree. Pinocchio's ``cholesky.decompose`` writes ``M = U D U^T``
with ``U`` unit upper triangular, ``U_ij != 0`` only for ``i`` an ancestor of
``j`` (the sparsity of ``M``'s upper triangle: no fill-in), ``D`` diagonal; for
``j`` from the last coordinate to the first, ``s(j) = j+1 .. j+n_j-1``:

    D_j  = M_jj - sum_{k in s(j)} U_jk^2 D_k,
    U_ij = (M_ij - sum_{k in s(j)} U_ik D_k U_jk) / D_j     for every ancestor i of j.

Then ``M^-1 = U^-T D^-1 U^-1``: a solve is a backward sweep ``v_k -= U_{k,s(k)} v_s(k)``,
the division by ``D`` and a forward sweep ``v_s(k) -= U_{k,s(k)}^T v_k``, each about
``sum_j n_j`` multiply-adds (689 for the 54-DOF preset) against ``nv^2`` (2916) for one
product with a dense ``M^-1``, whose computation (``computeMinverse``) costs about twice CRBA.
The kernels do Pinocchio's arithmetic (``decompose``, ``solve``) batched over frames;
the tests compare them with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def decompose(M: np.ndarray, subtree: np.ndarray, parents: np.ndarray, frames: np.ndarray, U: np.ndarray,
              D: np.ndarray) -> None:
    """``M[f] = U[f] diag(D[f]) U[f]^T`` for ``f`` in ``frames`` (upper triangle of ``M`` read).

    Args:
        M: (F, nv, nv) joint-space inertia.
        subtree: (nv,) ``n_j``, the size of each coordinate's subtree (itself included).
        parents: (nv,) the parent coordinate of each (-1 for the first).
        frames: Frame indices to factor.
        U: (F, nv, nv) written on the ancestor entries ``U_ij`` (the rest is never touched: keep the
            identity there).
        D: (F, nv) written.
    """
    nv = M.shape[1]
    dut = np.empty(nv)
    for f in frames:
        Mf, Uf, Df = M[f], U[f], D[f]
        for j in range(nv - 1, -1, -1):
            n = subtree[j] - 1
            s = Mf[j, j]
            for k in range(n):
                dut[k] = Uf[j, j + 1 + k] * Df[j + 1 + k]
                s -= Uf[j, j + 1 + k] * dut[k]
            Df[j] = s
            inv = 1.0 / s
            i = parents[j]
            while i >= 0:
                t = Mf[i, j]
                for k in range(n):
                    t -= Uf[i, j + 1 + k] * dut[k]
                Uf[i, j] = t * inv
                i = parents[i]


@njit(cache=True, nogil=True, inline="always")
def _support(b: np.ndarray, parents: np.ndarray, mark: np.ndarray, out: np.ndarray) -> int:
    """The nonzero entries of ``b`` and their ancestors, ascending, into ``out``; their count (``mark`` left clear)."""
    nv = b.size
    for k in range(nv - 1, -1, -1):
        if b[k] != 0.0 or mark[k]:
            mark[k] = True
            if parents[k] >= 0:
                mark[parents[k]] = True
    n = 0
    for k in range(nv):
        if mark[k]:
            out[n] = k
            n += 1
            mark[k] = False
    return n


@njit(cache=True, nogil=True)
def half_solve_rows(U: np.ndarray, D: np.ndarray, subtree: np.ndarray, parents: np.ndarray, frames: np.ndarray,
                    B: np.ndarray, Z: np.ndarray) -> None:
    """``Z[t, c] = D^-1/2 U^-1 B[t, c]`` for the factors of frame ``frames[t]``, so that ``B M^-1 B^T = Z Z^T``.

    ``(U^-1 b)_k = b_k - sum_{m in s(k)} U_km (U^-1 b)_m`` is nonzero only on the ancestors of ``b``'s
    nonzero entries (a contact row's: its link's chain), so each row is swept on that set alone. The
    next rows of a frame with the same set (the three rows of a point, the points of one link: their
    nonzero entries inside it and nonzero on its deepest coordinates) are swept with it, each in the
    same order of operations as alone.

    Args:
        U: (F, nv, nv) factors of :func:`decompose`.
        D: (F, nv) diagonals.
        subtree: (nv,) subtree sizes.
        parents: (nv,) parent coordinates.
        frames: (T,) the frame of each batch entry.
        B: (T, C, nv) rows.
        Z: (T, C, nv) written.
    """
    nv, C = U.shape[1], B.shape[1]
    mark, inside = np.zeros(nv, dtype=np.bool_), np.zeros(nv, dtype=np.bool_)
    support, last = np.empty(nv, dtype=np.int64), np.empty(nv, dtype=np.int64)
    root_D, acc, z = np.empty(nv), np.empty(C), np.empty((nv, C))  # z[i, c]: row c0 + c on support[i]
    for t in range(frames.size):
        f = frames[t]
        Uf, Bt, Zt = U[f], B[t], Z[t]
        for k in range(nv):
            root_D[k] = np.sqrt(D[f, k])
        Zt[:, :] = 0.0
        c0 = 0
        while c0 < C:
            n = _support(Bt[c0], parents, mark, support)
            for i in range(n):  # support positions i + 1 .. last[i] - 1 are in support[i]'s subtree
                end, e = support[i] + subtree[support[i]], i + 1
                while e < n and support[e] < end:
                    e += 1
                last[i] = e
                inside[support[i]] = True
            c1 = c0 + 1  # the group c0 .. c1 - 1 of rows with this support
            while c1 < C:
                b, outside = Bt[c1], False
                for k in range(nv):
                    outside |= (b[k] != 0.0) & ~inside[k]
                for i in range(n):  # the deepest coordinates (no descendant in the support)
                    outside |= last[i] == i + 1 and b[support[i]] == 0.0
                if outside:
                    break
                c1 += 1
            for i in range(n):
                inside[support[i]] = False
            g = c1 - c0
            for i in range(n - 1, -1, -1):
                k = support[i]
                for c in range(g):
                    acc[c] = Bt[c0 + c, k]
                for j in range(i + 1, last[i]):
                    u = Uf[k, support[j]]
                    for c in range(g):
                        acc[c] -= u * z[j, c]
                for c in range(g):
                    z[i, c] = acc[c]
            for i in range(n):
                k = support[i]
                for c in range(g):
                    Zt[c0 + c, k] = z[i, c] / root_D[k]
            c0 = c1


@njit(cache=True, nogil=True)
def back_solve_rows(U: np.ndarray, D: np.ndarray, subtree: np.ndarray, frames: np.ndarray, Z: np.ndarray,
                    X: np.ndarray) -> None:
    """``X[t, c] = U^-T D^-1/2 Z[t, c]``: after :func:`half_solve_rows`, ``X = B M^-1``.

    ``U^-T`` is the sweep ``x_s(k) -= U_{k,s(k)}^T x_k`` from the first coordinate on.

    Args:
        U: (F, nv, nv) factors of :func:`decompose`.
        D: (F, nv) diagonals.
        subtree: (nv,) subtree sizes.
        frames: (T,) the frame of each batch entry.
        Z: (T, C, nv) rows.
        X: (T, C, nv) written (may be ``Z``).
    """
    nv, C = U.shape[1], Z.shape[1]
    for t in range(frames.size):
        f = frames[t]
        Uf, Df = U[f], D[f]
        for c in range(C):
            x = X[t, c]
            for k in range(nv):
                x[k] = Z[t, c, k] / np.sqrt(Df[k])
            for k in range(nv - 1):
                xk = x[k]
                if xk != 0.0:
                    for m in range(k + 1, k + subtree[k]):
                        x[m] -= Uf[k, m] * xk


def tree_structure(model) -> tuple[np.ndarray, np.ndarray]:
    """(nv,) subtree sizes and (nv,) parent coordinates of a Pinocchio model's velocity coordinates."""
    subtree = np.zeros(model.nv, dtype=np.int64)
    parents = np.full(model.nv, -1, dtype=np.int64)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        first, n = joint.idx_v, joint.nv
        parent = int(model.parents[j])
        above = model.joints[parent].idx_v + model.joints[parent].nv - 1 if parent > 0 else -1
        for k in range(n):
            parents[first + k] = above if k == 0 else first + k - 1
    for j in range(model.nv - 1, -1, -1):  # depth first: a coordinate's subtree follows it
        subtree[j] += 1
        if parents[j] >= 0:
            subtree[parents[j]] += subtree[j]
    return subtree, parents


@dataclass(frozen=True, eq=False)
class InertiaFactor:
    """The factors ``U, D`` of every frame of a sweep (views of its slot's buffers), for solves with ``M``.

    Attributes:
        U: (F, nv, nv) unit upper triangular factors.
        D: (F, nv) diagonals.
        subtree: (nv,) subtree sizes.
        parents: (nv,) parent coordinates.
    """

    U: np.ndarray
    D: np.ndarray
    subtree: np.ndarray
    parents: np.ndarray

    def half_solve_rows(self, B: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(T, C, nv) ``Z`` with ``B M^-1 B^T = Z Z^T`` (:func:`half_solve_rows`) for (T, C, nv) ``B``."""
        B = np.ascontiguousarray(B, dtype=float)
        Z = np.empty_like(B)
        half_solve_rows(self.U, self.D, self.subtree, self.parents, np.ascontiguousarray(frames, dtype=np.int64), B, Z)
        return Z

    def back_solve_rows(self, Z: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(T, C, nv) ``U^-T D^-1/2 Z`` per row (:func:`back_solve_rows`); (T, nv) ``Z`` gives (T, nv)."""
        vector = Z.ndim == 2
        Z = np.ascontiguousarray(Z[:, None] if vector else Z, dtype=float)
        X = np.empty_like(Z)
        back_solve_rows(self.U, self.D, self.subtree, np.ascontiguousarray(frames, dtype=np.int64), Z, X)
        return X[:, 0] if vector else X

    def solve_rows(self, B: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(T, C, nv) ``B M^-1`` per frame (each row of ``B`` (T, C, nv) solved), ``frames`` (T,) their frames."""
        return self.back_solve_rows(self.half_solve_rows(B, frames), frames)
