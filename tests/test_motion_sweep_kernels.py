"""The sweep's compiled glue against the NumPy expressions it replaces.

The kernels round as NumPy's ``@`` does with this host's OpenBLAS (bit for bit here); another BLAS may
order its fma differently, so the products are compared to a few units in the last place (``close``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from motions import humanoid, random_configurations
from numba import njit

from modan_usd.solvers.motion.contacts import foot_contact_points
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace, root_wrench_world
from modan_usd.solvers.motion.rotations import cross
from modan_usd.solvers.motion.small_products import gemv_row
from modan_usd.solvers.motion.sweep_kernels import (
    contact_points,
    quaternion_matrices,
    root_com,
    root_placements,
    rotated_quaternion_matrices,
)
from modan_usd.solvers.motion.sweep_slots import (
    SlotBuffers,
    missing_frames,
    plan_frames,
    pull_inertia,
    pull_points,
    store_rows,
)


def close(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to a few units in the last place of the largest entry (a BLAS-independent bit-for-bit)."""
    return bool(np.allclose(a, b, rtol=1e-14, atol=1e-14 * max(1.0, float(np.abs(b).max(initial=0.0)))))


def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


@njit(cache=False)
def _matvec(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty(x.shape)
    for f in range(x.shape[0]):
        for i in range(3):
            out[f, i] = gemv_row(R[f, i, 0], R[f, i, 1], R[f, i, 2], x[f, 0], x[f, 1], x[f, 2])
    return out


def test_gemv_row_is_numpys_batched_matrix_vector_product():
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1.0, 1e3):
        R, x = rng.normal(size=(500, 3, 3)) * scale, rng.normal(size=(500, 3))
        assert close(_matvec(R, x), (R @ x[..., None])[..., 0])
    R = _rotations(rng, 300)
    x = rng.normal(size=(300, 6))[:, 3:]  # a strided view, as the root rows of a generalized force
    assert close(_matvec(R, np.ascontiguousarray(x)), (R @ x[..., None])[..., 0])


def test_root_com_is_the_numpy_expression_and_the_centre_of_mass():
    kin = humanoid()
    Q = random_configurations(kin, 6)
    ws = DynamicsWorkspace(kin, foot_contact_points(kin))
    sweep = ws.sweep(Q, np.zeros((6, kin.nv)), np.zeros((6, kin.nv)))
    M, R, p, r = sweep.M, sweep.R_root, sweep.p_root, int(kin.idx_v[0])
    block = M[:, r + 3:r + 6, r:r + 3]
    local = np.stack([block[:, 2, 1], block[:, 0, 2], block[:, 1, 0]], axis=1) / M[:, r, r][:, None]
    expected = p + (R @ local[..., None])[..., 0]
    com = np.full((6, 3), np.nan)
    frames = np.array([0, 2, 3, 5])
    root_com(M, R, p, r, frames, com)
    assert close(com[frames], expected[frames])
    assert np.isnan(com[[1, 4]]).all()
    assert close(sweep.com, expected)  # what the sweep stores
    data = kin.create_data()
    np.testing.assert_allclose(com[0], pin.centerOfMass(kin.model, data, Q[0]), atol=1e-12)


def test_root_wrench_world_is_the_numpy_expression():
    rng = np.random.default_rng(1)
    F = 40
    R, p, c = _rotations(rng, F), rng.normal(size=(F, 3)), rng.normal(size=(F, 3))
    g = rng.normal(size=(F, 20)) * 300.0
    rows = g[:, 4:10]  # a strided view of the root rows
    force = (R @ rows[:, :3, None])[..., 0]
    expected = np.concatenate([force, (R @ rows[:, 3:6, None])[..., 0] + cross(p - c, force)], axis=1)
    assert close(root_wrench_world(rows, R, p, c), expected)


def test_pulls_copy_the_given_frames_only():
    rng = np.random.default_rng(2)
    F = 7
    src = [rng.normal(size=(F,) + shape) for shape in ((4, 3, 5), (4, 3), (3, 3), (3,), (3,))]
    dst = [np.zeros_like(a) for a in src]
    frames = np.array([1, 3, 6])
    pull_points(frames, *src, *dst)
    for a, b in zip(src, dst, strict=True):
        assert np.array_equal(b[frames], a[frames]) and not b[[0, 2, 4, 5]].any()
    src = [rng.normal(size=(F, 5, 5)), rng.normal(size=(F, 5, 5)), rng.normal(size=(F, 5)), rng.normal(size=(F, 5, 5))]
    dst = [np.zeros_like(a) for a in src]
    flags = [np.zeros(F, dtype=bool) for _ in range(3)]
    flags[0][[1, 3]], flags[1][[3, 5]], flags[2][[0]] = True, True, True
    expected = [np.where(flags[k][:, None, None] if a.ndim == 3 else flags[k][:, None], a, 0.0)
                for k, a in zip((0, 1, 1, 2), src, strict=True)]
    pull_inertia(*src, *dst, *flags)
    for a, b in zip(expected, dst, strict=True):
        assert np.array_equal(a, b)
    assert not any(f.any() for f in flags)
    Q, Q_rad = rng.normal(size=(F, 4)), np.full((F, 4), np.nan)
    store_rows(Q, Q_rad, np.array([0, 4]), np.array([2]))
    assert np.array_equal(Q_rad[[0, 2, 4]], Q[[0, 2, 4]]) and np.isnan(Q_rad[[1, 3, 5, 6]]).all()


def test_rotated_quaternion_matrices_are_numpys_product():
    rng = np.random.default_rng(3)
    for n in (1, 2, 21, 300):
        T = _rotations(rng, 1)[0] if n != 2 else rng.normal(size=(3, 3))
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        assert close(rotated_quaternion_matrices(T, quat), T @ quaternion_matrices(quat))


def test_root_placements_are_the_numpy_expressions():
    rng = np.random.default_rng(9)
    for n in (1, 2, 21, 300):
        T = _rotations(rng, 1)[0] if n != 2 else rng.normal(size=(3, 3))
        t = rng.normal(size=3)
        Q = rng.normal(size=(n, 9)) * 10.0 ** rng.uniform(-3, 3, size=(n, 9))
        Q[:, 3:7] /= np.linalg.norm(Q[:, 3:7], axis=1, keepdims=True)
        frames = np.flatnonzero(rng.random(n) < 0.7)
        R, p = np.zeros((n, 3, 3)), np.zeros((n, 3))
        root_placements(T, t, Q, frames, R, p)
        assert np.array_equal(R[frames], rotated_quaternion_matrices(T, np.ascontiguousarray(Q[frames, 3:7])))
        assert close(R[frames], T @ quaternion_matrices(np.ascontiguousarray(Q[frames, 3:7])))
        assert close(p[frames], t + Q[frames][:, 0:3] @ T.T)
        assert np.array_equal(p[frames], t + Q[frames][:, 0:3] @ T.T)  # this host's OpenBLAS
        rest = np.setdiff1d(np.arange(n), frames)
        assert not R[rest].any() and not p[rest].any()


def test_plan_frames_is_the_row_comparison():
    rng = np.random.default_rng(8)
    F = 9
    Q = rng.normal(size=(F, 5))
    here, there = Q.copy(), Q.copy()
    here[[1, 4, 7]] += 1.0
    here[2, 3] = np.nan
    there[[4, 2]] += 1.0
    Q[8, 0] = np.nan  # NaN equals nothing
    other_inv, other_fac = rng.random(F) < 0.5, rng.random(F) < 0.5
    for other in (there, None):
        flags = [rng.random(F) < 0.5 for _ in range(5)]
        before = [f.copy() for f in flags]
        fresh, pulled = np.empty(F, dtype=np.int64), np.empty(F, dtype=np.int64)
        n_fresh, n_pulled = plan_frames(Q, here, here if other is None else other, other is not None, other_inv,
                                        other_fac, *flags, fresh, pulled)
        kept = (Q == here).all(axis=1)
        copied = ~kept & (Q == other).all(axis=1) if other is not None else np.zeros(F, bool)
        assert np.array_equal(fresh[:n_fresh], np.flatnonzero(~kept & ~copied))
        assert np.array_equal(pulled[:n_pulled], np.flatnonzero(copied))
        inverted, factored, pull_M, pull_U, pull_Minv = flags
        for now, was, on_copy in ((inverted, before[0], other_inv), (factored, before[1], other_fac),
                                  (pull_M, before[2], True), (pull_U, before[3], other_fac),
                                  (pull_Minv, before[4], other_inv)):
            assert np.array_equal(now, np.where(kept, was, np.where(copied, on_copy, False)))


def test_slot_buffers_owe_the_pulled_inertia_until_settled():
    rng = np.random.default_rng(4)
    F, nq, nv = 5, 4, 3
    a, b = SlotBuffers(F, nq, nv, 2, 1), SlotBuffers(F, nq, nv, 2, 1)
    Q = rng.normal(size=(F, nq))
    a.Q_rad[:] = Q
    a.M[:], a.U[:], a.D[:], a.Minv[:] = (rng.normal(size=x.shape) for x in (a.M, a.U, a.D, a.Minv))
    a.factored[[0, 1]], a.inverted[[1]] = True, True
    Q2 = Q.copy()
    Q2[3:] += 1.0
    fresh, pulled = b.plan(Q2, a)
    assert np.array_equal(fresh, [3, 4]) and np.array_equal(pulled, [0, 1, 2])
    assert np.array_equal(b.factored, [1, 1, 0, 0, 0]) and np.array_equal(b.inverted, [0, 1, 0, 0, 0])
    b.drop_inverse(np.array([0]))
    b.settle()
    assert np.array_equal(b.M[:3], a.M[:3]) and np.array_equal(b.U[1], a.U[1]) and np.array_equal(b.Minv[1], a.Minv[1])
    assert np.array_equal(b.U[0], np.eye(nv)) and not b.pull_M.any() and b.source is None


def test_contact_points_are_the_numpy_expression():
    """``p = R x + t`` and, on the support columns, ``J_lin - p x w`` entry by entry as NumPy computes them."""
    rng = np.random.default_rng(6)
    F, n, P, nv = 6, 4, 5, 11
    J, links = rng.normal(size=(F, 6, nv)), rng.normal(size=(F, n, 12))
    point_link, local = rng.integers(0, n, size=P), rng.normal(size=(P, 3))
    support = rng.random((P, nv)) < 0.6
    frames = np.array([0, 2, 5])
    J_out, p_out = np.full((F, P, 3, nv), 7.0), np.full((F, P, 3), 7.0)
    contact_points(J, links, point_link, local, support, frames, J_out, p_out)
    row = links[frames][:, point_link]  # (T, P, 12)
    x0, x1, x2 = local[:, 0], local[:, 1], local[:, 2]
    p = np.stack([row[..., d] * x0 + row[..., 3 + d] * x1 + row[..., 6 + d] * x2 + row[..., 9 + d]
                  for d in range(3)], -1)
    assert np.array_equal(p_out[frames], p)
    Jf = J[frames][:, None]  # (T, 1, 6, nv)
    p0, p1, p2 = (p[..., d, None] for d in range(3))
    lin = np.stack([Jf[:, :, 0] - (p1 * Jf[:, :, 5] - p2 * Jf[:, :, 4]),
                    Jf[:, :, 1] - (p2 * Jf[:, :, 3] - p0 * Jf[:, :, 5]),
                    Jf[:, :, 2] - (p0 * Jf[:, :, 4] - p1 * Jf[:, :, 3])], 2)
    assert np.array_equal(J_out[frames], np.where(support[None, :, None, :], lin, 0.0))
    assert (J_out[[1, 3, 4]] == 7.0).all() and (p_out[[1, 3, 4]] == 7.0).all()


def test_missing_frames_is_the_row_check_and_flatnonzero():
    rng = np.random.default_rng(3)
    Q = rng.normal(size=(6, 4))
    done = rng.random(6) < 0.5
    todo = np.empty(6, dtype=np.int64)
    n = missing_frames(Q, Q.copy(), done, todo)
    assert np.array_equal(todo[:n], np.flatnonzero(~done))
    other = Q.copy()
    other[4, 1] = np.nan
    assert missing_frames(Q, other, done, todo) == -1


def test_pinocchio_rnea_returns_a_new_array_each_call():
    # the sweep stacks the returned arrays of every frame at once: none may be a view of data.tau
    import motions
    import pinocchio as pin

    kin = motions.humanoid(54)
    data = kin.create_data()
    q, v = pin.neutral(kin.model), np.zeros(kin.nv)
    first = pin.rnea(kin.model, data, q, v, v)
    second = pin.rnea(kin.model, data, q, v + 1.0, v)
    assert not np.shares_memory(first, second) and not np.array_equal(first, second)
