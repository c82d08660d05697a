"""The acceleration correction of one pass: forward dynamics where the forces are given.

With ``Delta`` the unexplained generalized force (:mod:`.evaluation`), the
feasible accelerations are those for which the root rows are explained by the
contact forces and no joint needs more than its limit, while the planted
contact points stay still (``J_p a + Jdot_p v = 0``, kept by ``J_p da = 0``).
Two readings of "forward dynamics of the feasible forces":

* ``forward``: every coordinate's force is given (joint torques as computed,
  clipped): ``M da = -Delta + J_p^T lambda``, ``J_p da = 0``; without planted
  points ``da = -M^-1 Delta``, exactly ABA's answer.
* ``hybrid`` (default): forward dynamics only for the coordinates whose force
  is fixed by the physics - the unactuated root and joints at their torque
  limit - and inverse dynamics for the others (their torques follow, as the
  next pass recomputes them), the hybrid dynamics of Featherstone. With
  ``C`` the rows of ``M`` of those coordinates,

      min_da  da^T M da   s.t.   C da = -Delta_C,   J_p da = 0,

  solved as ``da = Y mu``, ``Y = M^-1 [C; J_p]^T``, ``([C; J_p] Y) mu = [-Delta_C; 0]``.
  In flight this is the composite rigid body's response (``M_rr^-1`` on the
  root, joints untouched), which keeps the animator's joint motion and makes
  the pass far better conditioned than full forward dynamics, where a light
  pelvis or toe answers a small force with a huge acceleration.

  Without ``M^-1``: with ``F = diag(force rows)``, ``C = [F M; J_p]`` gives
  ``Y = [F, M^-1 J_p^T]`` and ``C Y = [[F M F, F J_p^T], [J_p F, Z Z^T]]``,
  ``Z = J_p U^-T D^-1/2`` from the factors ``M = U D U^T`` (:mod:`.inertia_factor`),
  so ``da = F mu_C + U^-T D^-1/2 Z^T mu_p``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from modan_usd.errors import InputError
from modan_usd.solvers.motion.inertia_factor import InertiaFactor
from modan_usd.solvers.motion.packing import packed_order, take
from modan_usd.solvers.motion.projection import ConstraintRows, inertia_projection
from modan_usd.solvers.motion.spd_kernels import regularize_diagonal, spd_solve

DYNAMICS_MODES: tuple[str, ...] = ("hybrid", "forward")


def _regularized_solve(G: np.ndarray, r: np.ndarray) -> np.ndarray:
    n = G.shape[-1]
    G = np.array(G, dtype=float, order="C")  # a copy
    regularize_diagonal(G, float(max(n, 1)))
    return spd_solve(G, r)


@njit(cache=True, nogil=True)
def _planted_rows(J: np.ndarray, J_frames: np.ndarray, todo: np.ndarray, force_rows: np.ndarray,
                  Jp: np.ndarray, used: np.ndarray) -> None:
    """Each entry's planted rows (zero rows for a frame without) and which of its coordinates and rows count.

    ``Jp[t] = J[k]`` where ``J_frames[k] == todo[t]``, else 0; ``used[t] = [force_rows[todo[t]],
    any(Jp[t] != 0, axis=1)]`` (NumPy's ``zeros``, scatter, gather and ``concatenate`` in one pass).

    Args:
        J: (K, R, nv) the planted rows of the frames ``J_frames`` (K,).
        J_frames: (K,) their frames.
        todo: (T,) the entries' frames.
        force_rows: (F, nv) force rows.
        Jp: (T, R, nv) written.
        used: (T, nv + R) written.
    """
    nv, R = force_rows.shape[1], Jp.shape[1]
    at = np.full(force_rows.shape[0], -1, dtype=np.int64)
    for k in range(J_frames.size):
        at[J_frames[k]] = k
    for t in range(todo.size):
        f, k = todo[t], at[todo[t]]
        for c in range(nv):
            used[t, c] = force_rows[f, c]
        for r in range(R):
            nonzero = False
            for c in range(nv):
                v = J[k, r, c] if k >= 0 else 0.0
                Jp[t, r, c] = v
                nonzero |= v != 0.0
            used[t, nv + r] = nonzero


@njit(cache=True, nogil=True)
def _packed_rhs(delta: np.ndarray, force_rows: np.ndarray, todo: np.ndarray, order: np.ndarray,
                out: np.ndarray) -> None:
    """``out[t, a] = r[t, order[t, a]]``, ``r = concatenate([-delta[todo] * fr, zeros((T, R))], axis=1)``."""
    nv = delta.shape[1]
    for t in range(todo.size):
        for a in range(order.shape[1]):
            i = order[t, a]
            out[t, a] = -delta[todo[t], i] * (1.0 if force_rows[todo[t], i] else 0.0) if i < nv else 0.0


@njit(cache=True, nogil=True)
def _unpack(mu_packed: np.ndarray, order: np.ndarray, mu: np.ndarray) -> None:
    """``mu = 0; put_along_axis(mu, order, mu_packed, axis=1)``."""
    mu[:, :] = 0.0
    for t in range(order.shape[0]):
        for a in range(order.shape[1]):
            mu[t, order[t, a]] = mu_packed[t, a]


@njit(cache=True, nogil=True)
def _hybrid_step(mu: np.ndarray, force_rows: np.ndarray, todo: np.ndarray, back: np.ndarray,
                 out: np.ndarray) -> None:
    """``out[todo] = mu[:, :nv] * force_rows[todo] + back``."""
    for t in range(todo.size):
        f = todo[t]
        for c in range(out.shape[1]):
            out[f, c] = mu[t, c] * (1.0 if force_rows[f, c] else 0.0) + back[t, c]


@njit(cache=True, nogil=True)
def _packed_system(M: np.ndarray, Jp: np.ndarray, ZZ: np.ndarray, fr: np.ndarray, order: np.ndarray,
                   out: np.ndarray, frames: np.ndarray) -> None:
    """``out[t] = (C Y)[order[t]][:, order[t]]`` from the blocks ``[[F M F, F J_p^T], [J_p F, Z Z^T]]``.

    Args:
        M: (F, nv, nv) inertia (entry ``t`` reads frame ``frames[t]``).
        Jp: (T, R, nv) planted rows.
        ZZ: (T, R, R) ``J_p M^-1 J_p^T``.
        fr: (F, nv) force rows (``F``), read on ``frames`` too.
        order: (T, W) packed indices into ``nv + R`` (coordinates, then planted rows).
        out: (T, W, W) written.
        frames: (T,) each entry's frame.
    """
    nv = M.shape[1]
    for t in range(order.shape[0]):
        f = frames[t]
        for a in range(order.shape[1]):
            i = order[t, a]
            for b in range(order.shape[1]):
                j = order[t, b]
                if i < nv and j < nv:
                    v = M[f, i, j] if fr[f, i] and fr[f, j] else 0.0
                elif i < nv:
                    v = Jp[t, j - nv, i] if fr[f, i] else 0.0
                elif j < nv:
                    v = Jp[t, i - nv, j] if fr[f, j] else 0.0
                else:
                    v = ZZ[t, i - nv, j - nv]
                out[t, a, b] = v


def _hybrid_factored(delta: np.ndarray, M: np.ndarray, factor: InertiaFactor, force_rows: np.ndarray,
                     planted: ConstraintRows, R: int, todo: np.ndarray, da: np.ndarray) -> None:
    """The hybrid correction of the frames ``todo`` from the factors of ``M`` (no inverse, see the module), into ``da``.

    The packing, the right-hand side and the unpacking are compiled gathers (:func:`_planted_rows`,
    :func:`_packed_rhs`, :func:`_unpack`, :func:`_hybrid_step`), the products and solves NumPy's.
    """
    nv = delta.shape[1]
    Jp, used = np.empty((todo.size, R, nv)), np.empty((todo.size, nv + R), dtype=np.bool_)
    if R:
        _planted_rows(planted.J, planted.frames, todo, force_rows, Jp, used)
    else:
        used[:] = force_rows[todo]
    order, _ = packed_order(used)
    Z = factor.half_solve_rows(Jp, todo)
    K = np.empty(order.shape + order.shape[1:])
    _packed_system(M, Jp, Z @ Z.transpose(0, 2, 1), force_rows, order, K, todo)
    rhs = np.empty(order.shape)
    _packed_rhs(delta, force_rows, todo, order, rhs)
    mu = np.empty((todo.size, nv + R))
    _unpack(_regularized_solve(K, rhs), order, mu)
    _hybrid_step(mu, force_rows, todo, factor.back_solve_rows((mu[:, None, nv:] @ Z)[:, 0], todo), da)


def acceleration_correction(delta: np.ndarray, M: np.ndarray | None, Minv: np.ndarray | InertiaFactor,
                            force_rows: np.ndarray, planted: ConstraintRows, mode: str = "hybrid") -> np.ndarray:
    """The unrelaxed acceleration correction ``da*`` of every frame.

    Args:
        delta: (F, nv) unexplained generalized force ``Delta``.
        M: (F, nv, nv) joint-space inertia (needed by ``hybrid``).
        Minv: (F, nv, nv) its inverse, or its factors (:class:`.InertiaFactor`).
        force_rows: (F, nv) True for coordinates whose force is given (root, saturated joints).
        planted: Rows of the planted contact points (their errors are ignored).
        mode: ``"hybrid"`` or ``"forward"``.

    Returns:
        (F, nv) corrections, rad/s^2 or m/s^2.
    """
    if mode not in DYNAMICS_MODES:
        raise InputError(f"dynamics mode '{mode}' does not exist; modes are: {', '.join(DYNAMICS_MODES)}")
    F, nv = delta.shape
    factored = isinstance(Minv, InertiaFactor)
    if mode == "forward":
        da = -(Minv.solve_rows(delta[:, None], np.arange(F))[:, 0] if factored else (Minv @ delta[..., None])[..., 0])
        return inertia_projection(da, Minv, planted, use_error=False)
    da = np.zeros((F, nv))
    todo = np.flatnonzero(force_rows.any(axis=1))
    if todo.size == 0:
        return da
    R = planted.J.shape[1] if planted.frames.size else 0
    if factored:
        _hybrid_factored(delta, M, Minv, np.ascontiguousarray(force_rows, dtype=np.bool_), planted, R, todo, da)
        return da
    Jp = np.zeros((F, R, nv))
    if R:
        Jp[planted.frames] = planted.J
    Jp, fr = Jp[todo], force_rows[todo]
    C = np.concatenate([M[todo] * fr[..., None], Jp], axis=1)
    r = np.concatenate([-delta[todo] * fr, np.zeros((todo.size, R))], axis=1)
    used = np.concatenate([fr, np.any(Jp != 0.0, axis=2)], axis=1)
    order, _ = packed_order(used)
    C, r = take(C, order), take(r, order)
    Y = Minv[todo] @ C.transpose(0, 2, 1)
    mu = _regularized_solve(C @ Y, r)
    da[todo] = (Y @ mu[..., None])[..., 0]
    return da
