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
    copy_frames,
    match_frames,
    quaternion_matrices,
    root_com,
    rotated_quaternion_matrices,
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


def test_copy_frames_copies_the_given_frames_only():
    rng = np.random.default_rng(2)
    src, dst = rng.normal(size=(7, 4, 5)), np.zeros((7, 4, 5))
    frames = np.array([6, 1, 3])
    copy_frames(src.reshape(7, -1), dst.reshape(7, -1), frames)
    assert np.array_equal(dst[frames], src[frames])
    assert not dst[[0, 2, 4, 5]].any()


def test_rotated_quaternion_matrices_are_numpys_product():
    rng = np.random.default_rng(3)
    for n in (1, 2, 21, 300):
        T = _rotations(rng, 1)[0] if n != 2 else rng.normal(size=(3, 3))
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        assert close(rotated_quaternion_matrices(T, quat), T @ quaternion_matrices(quat))


def test_match_frames_is_the_row_comparison():
    rng = np.random.default_rng(8)
    Q = rng.normal(size=(9, 5))
    here, there = Q.copy(), Q.copy()
    here[[1, 4, 7]] += 1.0
    here[2, 3] = np.nan
    there[[4, 2]] += 1.0
    Q[8, 0] = np.nan  # NaN equals nothing
    for other in (there, None):
        kept, copied = np.empty(9, dtype=bool), np.empty(9, dtype=bool)
        match_frames(Q, here, here if other is None else other, other is not None, kept, copied)
        expected = (Q == here).all(axis=1)
        assert np.array_equal(kept, expected)
        assert np.array_equal(copied, ~expected & (Q == other).all(axis=1) if other is not None else np.zeros(9, bool))
