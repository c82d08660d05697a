"""The pass's compiled glue against the NumPy expressions it replaces, bit for bit."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from motions import humanoid, random_configurations

from modan_usd.solvers.motion.contacts import foot_contact_points
from modan_usd.solvers.motion.correction import _packed_system, _regularized_solve, acceleration_correction
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace
from modan_usd.solvers.motion.line_search import segments
from modan_usd.solvers.motion.packing import packed_order, take
from modan_usd.solvers.motion.pass_kernels import (
    all_finite,
    merit_sums,
    numpy_sum,
    rms_norms,
    scaled_step,
    square_sum,
    step_extents,
)
from modan_usd.solvers.motion.projection import ConstraintRows
from modan_usd.solvers.motion.relaxation import merit
from modan_usd.solvers.motion.root_correction import com_shift
from modan_usd.solvers.motion.root_kernels import excess_rows, point_rows, root_blocks
from modan_usd.solvers.motion.root_step import STENCIL, _stencil_blocks, _stencil_system, torque_sensitivity


def _spread(rng, shape):
    return rng.normal(size=shape) * 10.0 ** rng.uniform(-4, 4, size=shape)


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 15, 16, 100, 127, 128, 129, 136, 255, 1000, 1620, 8192, 8200, 54000])
def test_numpy_sum_is_numpys_pairwise_sum(n):
    rng = np.random.default_rng(n)
    a = np.abs(_spread(rng, n))
    assert numpy_sum(a, 0, n) == np.sum(a)
    if n > 10:
        assert numpy_sum(a, 3, n - 5) == np.sum(a[3:n - 2])


@pytest.mark.parametrize(("F", "nv"), [(1, 3), (7, 8), (30, 54), (25, 130), (200, 54), (1000, 54)])
def test_merit_and_record_sums_are_numpys(F, nv):
    rng = np.random.default_rng(F + nv)
    res = _spread(rng, (F, 6))
    excess = rng.normal(size=(F, nv)) * (rng.random((F, nv)) < 0.2)
    assert merit_sums(res, excess) == (np.sum(res[:, :3] ** 2), np.sum(res[:, 3:] ** 2), np.sum(excess ** 2))
    expected = tuple(float(np.sqrt(np.mean(np.sum(x * x, axis=-1)))) for x in (res[:, :3], res[:, 3:], excess))
    assert rms_norms(res, excess) == expected
    assert rms_norms(np.asfortranarray(res), excess) == expected  # the NumPy path for other layouts
    ev = SimpleNamespace(root_residual=res, torque_excess=excess)
    ell, w = 0.7, 3.0
    assert merit(ev, ell, w) == float(np.sum(res[:, :3] ** 2) + np.sum(res[:, 3:] ** 2) / ell ** 2
                                      + np.sum(excess ** 2) * (w / ell) ** 2)


def test_square_sum_and_all_finite_are_numpys():
    rng = np.random.default_rng(4)
    for shape in [(0, 5), (3, 7), (1000, 54), (30, 54)]:
        x = _spread(rng, shape)
        assert square_sum(x) == float(np.sum(x * x))
        assert square_sum(x.T) == float(np.sum(x.T * x.T))
        assert all_finite(x)
    x[4, 2] = np.inf
    assert not all_finite(x)
    x[4, 2] = np.nan
    assert not all_finite(x) and not all_finite(x.T)


def _segments(rng, F):
    free = rng.random(F) < 0.8
    return segments(free, rng.random(F) < 0.5)


@pytest.mark.parametrize("seed", range(4))
def test_step_extents_and_scaled_step_are_the_numpy_expressions(seed):
    rng = np.random.default_rng(seed)
    F, nv = 30, 20
    seg = _segments(rng, F)
    joints = np.ones(nv, dtype=bool)
    joints[2:8] = False
    base = _spread(rng, (F, nv))
    biggest, largest = np.empty(2), np.empty((2, seg.count))
    step_extents(base, joints, seg.index, seg.count, biggest, largest)
    for j, part in enumerate((~joints, joints)):
        assert biggest[j] == np.abs(base[:, part]).max(initial=0.0)
        per_frame = np.abs(base[:, part]).max(axis=1, initial=0.0)
        expected = np.zeros(seg.count)  # the largest over each segment's run
        np.maximum.at(expected, seg.index[seg.index >= 0], per_frame[seg.index >= 0])
        assert np.array_equal(largest[j], expected)
    factors = rng.choice([0.0, 0.25, 0.5, 1.0], size=(seg.count, 2))
    for caps in ([np.inf, np.inf], [0.3, 0.7]):
        expected = base.copy()
        for j, part in enumerate((~joints, joints)):
            expected[:, part] *= np.minimum(seg.per_frame(factors[:, j]), caps[j])[:, None]
        out = np.empty_like(base)
        scaled_step(base, joints, seg.index, factors, np.array(caps), out)
        assert np.array_equal(out, expected, equal_nan=True)
        assert np.array_equal(np.signbit(out), np.signbit(expected))


def test_windows_are_the_running_sum_differences():
    rng = np.random.default_rng(9)
    seg = _segments(rng, 40)
    m = np.abs(_spread(rng, 40))
    cs = np.concatenate([[0.0], np.cumsum(m)])
    assert np.array_equal(seg.windows(m), cs[seg.high] - cs[seg.low])


def test_root_gathers_are_the_numpy_gathers():
    rng = np.random.default_rng(2)
    F, P, nv, r = 9, 4, 14, 3
    frames = np.array([1, 4, 5, 8])
    rows = rng.integers(0, nv, size=(frames.size, 3))
    Jc = rng.normal(size=(F, P, 3, nv))
    out = np.empty((frames.size, P, 3, 3))
    point_rows(Jc, frames, rows, out)
    assert np.array_equal(out, np.take_along_axis(Jc[frames], rows[:, None, None, :], axis=3))
    M = rng.normal(size=(F, nv, nv))
    M_jr, M_rr = np.empty((frames.size, 3, 6)), np.empty((frames.size, 6, 6))
    root_blocks(M, frames, rows, r, M_jr, M_rr)
    root = slice(r, r + 6)
    assert np.array_equal(M_jr, np.take_along_axis(M[frames][:, :, root], rows[..., None], axis=1))
    assert np.array_equal(M_rr, M[frames][:, root, root])
    excess, keep = rng.normal(size=(F, nv)), rng.random(rows.shape) < 0.6
    x = np.empty(rows.shape)
    excess_rows(excess, frames, rows, keep, 0.37, x)
    expected = np.take_along_axis(excess[frames], rows, axis=1) * keep * 0.37
    assert np.array_equal(x, expected) and np.array_equal(np.signbit(x), np.signbit(expected))


def test_com_shift_is_the_block_matrix():
    rho = np.random.default_rng(5).normal(size=(6, 3))
    S = np.zeros((6, 6, 6))
    S[:, np.arange(6), np.arange(6)] = 1.0
    S[:, 0, 4], S[:, 0, 5] = -rho[:, 2], rho[:, 1]
    S[:, 1, 3], S[:, 1, 5] = rho[:, 2], -rho[:, 0]
    S[:, 2, 3], S[:, 2, 4] = -rho[:, 1], rho[:, 0]
    assert np.array_equal(com_shift(rho), S)


@pytest.mark.parametrize(("F", "proximity"), [(3, True), (4, False), (12, True)])
def test_stencil_system_is_the_slice_updates(F, proximity):
    rng = np.random.default_rng(F)
    H, g, P = _spread(rng, (F, 6, 6)), _spread(rng, (F, 6)), _spread(rng, (F, 6, 6))
    held = rng.random(F) < 0.4
    Hc, gc = H[1:-1].copy(), g[1:-1].copy()
    Hc[0] += H[0]
    Hc[-1] += H[-1]
    gc[0] += g[0]
    gc[-1] += g[-1]
    blocks, rhs = np.zeros((3, F, 6, 6)), np.zeros((F, 6))
    if proximity:
        blocks[0] += P
    _stencil_blocks(Hc, gc, STENCIL, blocks, rhs)
    got_blocks, got_rhs = np.empty_like(blocks), np.empty_like(rhs)
    free, index = np.empty(F, dtype=np.int64), np.empty(F, dtype=np.int64)
    n = _stencil_system(H, g, P if proximity else np.zeros((0, 6, 6)), STENCIL, got_blocks, got_rhs, free, index,
                        held)
    assert np.array_equal(got_blocks, blocks) and np.array_equal(got_rhs, rhs)
    assert np.array_equal(free[:n], np.flatnonzero(~held))
    expected_index = -np.ones(F, dtype=np.int64)
    expected_index[~held] = np.arange(n)
    assert np.array_equal(index, expected_index)


def _hybrid_reference(delta, M, factor, force_rows, planted):
    """The hybrid correction as NumPy's zeros, scatters, gathers and concatenations built it."""
    F, nv = delta.shape
    da = np.zeros((F, nv))
    todo = np.flatnonzero(force_rows.any(axis=1))
    R = planted.J.shape[1] if planted.frames.size else 0
    Jp = np.zeros((F, R, nv))
    if R:
        Jp[planted.frames] = planted.J
    Jp, fr = Jp[todo], force_rows[todo]
    used = np.concatenate([fr, np.any(Jp != 0.0, axis=2)], axis=1)
    order, _ = packed_order(used)
    Z = factor.half_solve_rows(Jp, todo)
    K = np.empty(order.shape + order.shape[1:])
    _packed_system(np.ascontiguousarray(M[todo]), Jp, Z @ Z.transpose(0, 2, 1), fr, order, K, np.arange(todo.size))
    r = np.concatenate([-delta[todo] * fr, np.zeros((todo.size, R))], axis=1)
    mu = np.zeros((todo.size, nv + R))
    np.put_along_axis(mu, order, _regularized_solve(K, take(r, order)), axis=1)
    da[todo] = mu[:, :nv] * fr + factor.back_solve_rows((mu[:, None, nv:] @ Z)[:, 0], todo)
    return da


@pytest.mark.parametrize("with_planted", [True, False])
def test_hybrid_correction_is_the_numpy_packing_bit_for_bit(with_planted):
    kin = humanoid()
    rng = np.random.default_rng(7)
    F, nv = 6, kin.nv
    Q = random_configurations(kin, F)
    ws = DynamicsWorkspace(kin, foot_contact_points(kin))
    sweep = ws.sweep(Q, rng.normal(size=(F, nv)), rng.normal(size=(F, nv)))
    delta = rng.normal(size=(F, nv))
    rows = np.zeros((F, nv), dtype=bool)
    rows[:, :6] = True
    rows[3] = False  # a frame with no given force
    rows[1, [10, 30]] = True
    frames = np.array([1, 2, 4]) if with_planted else np.zeros(0, dtype=np.int64)
    J = sweep.J_points[frames][:, [0, 5]].reshape(frames.size, 6, nv)
    if with_planted:
        J[2, 3:] = 0.0
    planted = ConstraintRows(frames, J, np.zeros(J.shape[:2]))
    got = acceleration_correction(delta, sweep.M, sweep.factor, rows, planted, "hybrid")
    expected = _hybrid_reference(delta, sweep.M, sweep.factor, rows, planted)
    assert np.array_equal(got, expected) and np.array_equal(np.signbit(got), np.signbit(expected))


def test_torque_sensitivity_reads_the_frames_of_m_in_place():
    rng = np.random.default_rng(11)
    F, nv, m, r = 8, 16, 12, 2
    frames = np.array([0, 3, 6])
    rows = rng.integers(r + 6, nv, size=(frames.size, 2))
    M = rng.normal(size=(F, nv, nv))
    joint_columns, root_columns = rng.normal(size=(frames.size, 2, m)), rng.normal(size=(frames.size, 6, m))
    free = rng.random((frames.size, m)) < 0.5
    w = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    inner = rng.normal(size=(frames.size, 6, 6))
    root = slice(r, r + 6)
    Mf = M[frames]
    Bt = w[None, :, None] * root_columns * free[:, None, :]
    expected = (np.take_along_axis(Mf[:, :, root], rows[..., None], axis=1)
                - (joint_columns * free[:, None, :]) @ Bt.transpose(0, 2, 1) @ inner @ (w[:, None] * Mf[:, root, root]))
    got = torque_sensitivity(M, r, joint_columns, root_columns, free, w, 0.05, inner=inner, rows=rows, frames=frames)
    assert np.array_equal(got, expected)
    assert np.array_equal(torque_sensitivity(Mf, r, joint_columns, root_columns, free, w, 0.05, inner=inner, rows=rows),
                          expected)
