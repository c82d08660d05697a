"""The tree-sparse factorization ``M = U D U^T`` against Pinocchio, and the passes' steps with it against ``M^-1``."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from motions import humanoid, random_configurations

from modan_usd.solvers.motion.contacts import foot_contact_points
from modan_usd.solvers.motion.correction import acceleration_correction
from modan_usd.solvers.motion.dynamics import DynamicsWorkspace
from modan_usd.solvers.motion.inertia_factor import InertiaFactor, decompose, half_solve_rows, tree_structure
from modan_usd.solvers.motion.projection import ConstraintRows, Projector


def _sweep(seed: int, F: int = 5):
    kin = humanoid()
    rng = np.random.default_rng(seed)
    Q = random_configurations(kin, F)
    V, A = rng.normal(size=(F, kin.nv)), rng.normal(size=(F, kin.nv))
    ws = DynamicsWorkspace(kin, foot_contact_points(kin))
    return kin, ws, Q, V, A, ws.sweep(Q, V, A), rng


def test_tree_structure_is_pinocchios():
    kin = humanoid()
    data = kin.create_data()
    subtree, parents = tree_structure(kin.model)
    assert np.array_equal(subtree, np.asarray(data.nvSubtree_fromRow))
    assert np.array_equal(parents, np.asarray(data.parents_fromRow))


def test_decompose_matches_pinocchio_cholesky():
    kin, ws, Q, *_ = _sweep(1)
    subtree, parents = tree_structure(kin.model)
    F, nv = Q.shape[0], kin.nv
    M = np.array([pin.crba(kin.model, kin.create_data(), q, pin.Convention.WORLD) for q in Q])
    U, D = np.broadcast_to(np.eye(nv), (F, nv, nv)).copy(), np.empty((F, nv))
    decompose(M, subtree, parents, np.arange(F), U, D)
    data = kin.create_data()
    for i in range(F):
        data.M[:] = M[i]
        pin.cholesky.decompose(kin.model, data)
        np.testing.assert_allclose(U[i], data.U, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(D[i], data.D, rtol=1e-12)
        np.testing.assert_allclose(U[i] @ np.diag(D[i]) @ U[i].T, M[i], rtol=1e-12, atol=1e-12)


def test_solves_match_pinocchio_and_the_inverse():
    kin, ws, Q, V, A, sweep, rng = _sweep(2)
    factor, Minv = sweep.factor, sweep.Minv
    F, nv = Q.shape[0], kin.nv
    frames = np.array([3, 0, 3, 4])  # a frame may appear more than once, in any order
    B = rng.normal(size=(frames.size, 7, nv))
    B[:, :2, 6:] = 0.0  # rows on the root alone, as sparse as a contact row can be
    B[:, 2, 3] = 0.0  # a zero entry between nonzero ones: its coordinate still takes part
    X = factor.solve_rows(B, frames)
    np.testing.assert_allclose(X, B @ Minv[frames], rtol=1e-9, atol=1e-11)
    Z = factor.half_solve_rows(B, frames)
    np.testing.assert_allclose(Z @ Z.transpose(0, 2, 1), B @ Minv[frames] @ B.transpose(0, 2, 1), rtol=1e-9,
                               atol=1e-11)
    data = kin.create_data()
    pin.crba(kin.model, data, Q[3])
    pin.cholesky.decompose(kin.model, data)
    np.testing.assert_allclose(X[0, 4], pin.cholesky.solve(kin.model, data, B[0, 4]), rtol=1e-9, atol=1e-11)
    J = sweep.J_points.reshape(F, -1, nv)  # contact rows: zero off their link's chain
    Z = factor.half_solve_rows(J, np.arange(F))
    np.testing.assert_allclose(Z @ Z.transpose(0, 2, 1), J @ Minv @ J.transpose(0, 2, 1), rtol=1e-9, atol=1e-11)
    assert isinstance(factor, InertiaFactor)


def _half_solve_reference(U, D, subtree, parents, frames, B):
    """Row by row in plain Python: the sweep on the ancestors of each row's nonzero entries."""
    Z = np.zeros_like(B)
    for t, f in enumerate(frames):
        for c in range(B.shape[1]):
            support = set()
            for k in np.flatnonzero(B[t, c]):
                while k >= 0 and k not in support:
                    support.add(int(k))
                    k = parents[k]
            support = sorted(support)
            for i in range(len(support) - 1, -1, -1):
                k = support[i]
                s = B[t, c, k]
                for m in support[i + 1:]:
                    if m < k + subtree[k]:
                        s -= U[f, k, m] * Z[t, c, m]
                Z[t, c, k] = s
            for k in support:
                Z[t, c, k] /= np.sqrt(D[f, k])
    return Z


def test_half_solve_rows_is_the_row_by_row_sweep_bit_for_bit():
    kin, ws, Q, V, A, sweep, rng = _sweep(6)
    factor, nv = sweep.factor, kin.nv
    J = sweep.J_points.reshape(Q.shape[0], -1, nv)  # the rows of a point, and of the points of a link, share a chain
    frames = np.array([4, 1, 1, 0])
    B = np.concatenate([J[frames], rng.normal(size=(frames.size, 8, nv))], axis=1)
    B[:, -8:-5, 6:] = 0.0  # rows on the root alone
    B[:, -5, 3] = 0.0  # a zero entry between nonzero ones
    B[:, -4] = B[:, -5] * 2.0  # the same support again
    B[:, -3] = 0.0  # a zero row between rows
    B[:, -2, 20:] = 0.0
    B[:, -1] = B[:, -2]
    B[:, -1, 19] = 0.0  # zero on the deepest coordinate of the support before: a smaller support
    B[0, 3] = 0.0  # zero rows within a link's rows
    B[1, 1, 0] = 0.0
    B[1, 2] = J[1, 0] * (rng.random(nv) < 0.5)
    for b in (B, np.zeros((2, 3, nv))):
        Z = np.empty_like(b)
        half_solve_rows(factor.U, factor.D, factor.subtree, factor.parents, frames[:b.shape[0]], b, Z)
        assert np.array_equal(Z, _half_solve_reference(factor.U, factor.D, factor.subtree, factor.parents,
                                                       frames[:b.shape[0]], b))


def test_factor_is_computed_on_demand_and_kept_with_its_frames():
    kin, ws, Q, V, A, sweep, _ = _sweep(3, F=4)
    first = sweep.factor
    U0, D0 = first.U.copy(), first.D.copy()
    Q2 = Q.copy()
    Q2[1:] = random_configurations(kin, 3)
    again = ws.sweep(Q2, V, A, slot=0).factor
    assert np.array_equal(again.U[0], U0[0]) and np.array_equal(again.D[0], D0[0])  # kept frame
    copied = ws.sweep(Q, V, A, slot=1).factor  # slot 1 copies frame 0 from slot 0, computes the others
    np.testing.assert_array_equal(copied.U, U0)
    np.testing.assert_array_equal(copied.D, D0)
    stale = ws.sweep(Q2, V, A, slot=0)
    ws.sweep(Q, V, A, slot=0)
    with pytest.raises(RuntimeError, match="swept again"):
        _ = stale.factor


@pytest.mark.parametrize("lock", [False, True])
def test_projection_with_the_factor_is_the_one_with_the_inverse(lock):
    kin, ws, Q, V, A, sweep, rng = _sweep(4)
    F, nv = Q.shape[0], kin.nv
    frames = np.array([0, 2, 3])
    J = sweep.J_points[frames][:, [0, 4, 5]].reshape(frames.size, -1, nv)  # independent rows (heel, toe, heel)
    rows = ConstraintRows(frames, J, rng.normal(scale=1e-3, size=J.shape[:2]))
    locked = np.zeros((F, nv), dtype=bool)
    if lock:
        locked[:, [8, 9, 20]] = True
    x = rng.normal(scale=1e-2, size=(F, nv))
    with_factor = Projector(rows, sweep.factor, locked).apply(x.copy())
    with_inverse = Projector(rows, sweep.Minv, locked).apply(x.copy())
    np.testing.assert_allclose(with_factor, with_inverse, rtol=1e-7, atol=1e-12)
    if lock:
        np.testing.assert_array_equal(with_factor[:, [8, 9, 20]], x[:, [8, 9, 20]])


@pytest.mark.parametrize("mode", ["hybrid", "forward"])
def test_correction_with_the_factor_is_the_one_with_the_inverse(mode):
    kin, ws, Q, V, A, sweep, rng = _sweep(5)
    F, nv = Q.shape[0], kin.nv
    delta = rng.normal(size=(F, nv))
    rows = np.zeros((F, nv), dtype=bool)
    rows[:, :6] = True
    rows[1, [10, 30]] = True  # saturated joints on one frame
    frames = np.array([1, 2, 4])
    J = sweep.J_points[frames][:, [0, 5]].reshape(frames.size, -1, nv)
    J[2, 3:] = 0.0  # a frame with fewer planted rows (zero padding)
    planted = ConstraintRows(frames, J, np.zeros(J.shape[:2]))
    with_factor = acceleration_correction(delta, sweep.M, sweep.factor, rows, planted, mode)
    with_inverse = acceleration_correction(delta, sweep.M, sweep.Minv, rows, planted, mode)
    np.testing.assert_allclose(with_factor, with_inverse, rtol=1e-6, atol=1e-9 * np.abs(with_inverse).max())
    held = [np.abs(J @ da[frames][..., None]).max() for da in (with_factor, with_inverse)]
    assert held[0] <= 10.0 * held[1] + 1e-12 * np.abs(with_inverse).max()  # the planted points as still
