"""The compiled banded Cholesky solve against LAPACK's ``dpbsv``, bit for bit on this host."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbsv

from modan_usd.solvers.motion.banded_kernel import WIDEST, pbsv_upper
from modan_usd.solvers.motion.integration import HeldIntegrator, _kernel_rounds_as_lapack, solve_banded_spd


def _band(A: np.ndarray, kd: int) -> np.ndarray:
    ab = np.zeros((kd + 1, A.shape[0]))
    for o in range(kd + 1):
        ab[kd - o, o:] = np.diagonal(A, o)
    return ab


@pytest.mark.parametrize(("kd", "n", "k"), [(1, 9, 2), (2, 21, 54), (2, 300, 7), (5, 40, 3), (WIDEST, 80, 2)])
def test_pbsv_upper_is_lapacks_dpbsv(kd, n, k):
    assert _kernel_rounds_as_lapack()
    rng = np.random.default_rng(kd * 1000 + n)
    for _ in range(5):
        G = rng.normal(size=(n, n)) * (np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= kd)
        ab = _band(G @ G.T + 1e-3 * np.eye(n), kd)
        ab[:kd, :] *= rng.random((kd, n)) < 0.8  # some zeros in the band, as gaps between free frames leave
        ab[kd] += np.abs(ab[:kd]).sum(axis=0) * 2.0 + 1e-6
        b = rng.normal(size=(n, k)) * 10.0 ** rng.uniform(-6, 3, size=(n, k))
        x = np.empty((n, k))
        assert pbsv_upper(ab, b, x) == 0
        assert np.array_equal(x, dpbsv(ab, b, lower=0)[1])
        if kd >= 2:  # (kd = 1 is SciPy's tridiagonal solve)
            assert np.array_equal(solve_banded_spd(ab, b[:, 0]), dpbsv(ab, b[:, 0], lower=0)[1])


def test_pbsv_upper_reports_a_matrix_that_is_not_positive_definite():
    ab = _band(np.diag([1.0, -2.0, 3.0]), 2)
    assert pbsv_upper(ab, np.ones((3, 1)), np.empty((3, 1))) == 2
    with pytest.raises(LinAlgError, match="2th leading minor"):
        solve_banded_spd(ab, np.ones(3))


def test_integrator_solve_is_lapacks():
    rng = np.random.default_rng(5)
    held = np.zeros(30, dtype=bool)
    held[[0, 4, 8, 12, 16, 20, 24, 28, 29]] = True
    integrator = HeldIntegrator(held)
    w = np.where(held, 0.3, 1.0)
    h2_da = rng.normal(size=(30, 54))
    band = integrator._band(w)
    dx = integrator.solve(h2_da, w)
    rhs = np.empty((integrator.free.size, 54))
    from modan_usd.solvers.motion.integration import stencil_rhs

    stencil_rhs(h2_da, w, integrator.free, rhs)
    assert np.array_equal(dx[integrator.free], dpbsv(band, rhs, lower=0)[1])
