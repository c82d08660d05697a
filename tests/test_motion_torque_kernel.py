"""The compiled torque split against its NumPy expressions, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from modan_usd.solvers.motion.torque_kernel import split_torques


@pytest.mark.parametrize("root_v", [0, -1])
def test_split_torques_is_the_numpy_split(root_v):
    rng = np.random.default_rng(3)
    F, nv = 40, 12
    remainder = rng.normal(size=(F, nv)) * 50.0
    remainder[rng.random((F, nv)) < 0.1] = -0.0
    remainder[0, 7] = np.nan
    act = np.arange(6, nv) if root_v == 0 else np.arange(nv)
    limit = rng.uniform(10.0, 60.0, act.size) * (1.0 - 0.05)
    remainder[1, act[0]] = limit[0]  # exactly at the limit: not saturated
    # the NumPy expressions of Evaluator.evaluate
    tau_wanted = np.zeros_like(remainder)
    tau_wanted[:, act] = remainder[:, act]
    tau = np.zeros_like(tau_wanted)
    tau[:, act] = np.clip(tau_wanted[:, act], -limit, limit)
    delta = remainder - tau
    force_rows = np.abs(tau_wanted) > np.abs(tau)
    if root_v >= 0:
        force_rows[:, root_v:root_v + 6] = True
    out = [np.full_like(remainder, 9.0) for _ in range(3)] + [np.zeros((F, nv), dtype=bool)]
    split_torques(remainder, act, limit, root_v, *out)
    for got, want in zip(out, (tau_wanted, tau, delta, force_rows), strict=True):
        assert np.array_equal(got, want, equal_nan=got.dtype != bool)
        if got.dtype != bool:
            assert np.array_equal(np.signbit(got), np.signbit(want))
    assert force_rows[:, act].any() and not force_rows[1, act[0]]
