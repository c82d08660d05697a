"""The compiled integrate and range clamp against ``pin.integrate`` and :func:`clamp_to_ranges`, bit for bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from motions import humanoid, random_configurations

from modan_usd.solvers.motion.config_kernels import integrate_and_clamp, integrate_frames, joint_groups
from modan_usd.solvers.motion.joint_ranges import clamp_to_ranges
from modan_usd.solvers.motion.layout import joint_layout


def _random(seed: int, F: int):
    kin = humanoid()
    rng = np.random.default_rng(seed)
    Q = random_configurations(kin, F)
    # steps from 1e-9 (every Taylor branch of exp3 and exp6) to about 3 rad
    dx = rng.normal(size=(F, kin.nv)) * 10.0 ** rng.uniform(-9.0, 0.3, (F, 1))
    dx[0] = 0.0
    return kin, Q, dx, rng


def test_joint_groups_cover_every_coordinate():
    kin = humanoid()
    free, sph, vec = joint_groups(kin.model)
    assert 6 * len(free) + 3 * len(sph) + int(vec[:, 2].sum()) == kin.nv
    assert 7 * len(free) + 4 * len(sph) + int(vec[:, 2].sum()) == kin.nq


@pytest.mark.parametrize("seed", [0, 1])
def test_integrate_is_pinocchios_bit_for_bit(seed):
    kin, Q, dx, rng = _random(seed, 2000)
    frames = np.flatnonzero(rng.random(Q.shape[0]) < 0.8)
    out = np.full_like(Q, 7.0)
    integrate_frames(Q, dx, frames, *joint_groups(kin.model), out)
    expected = np.full_like(Q, 7.0)
    for i in frames:
        expected[i] = pin.integrate(kin.model, Q[i], dx[i])
    assert np.array_equal(out, expected)


@pytest.mark.parametrize("seed", [2, 3])
def test_integrate_and_clamp_is_the_numpy_clamp_bit_for_bit(seed):
    kin, Q, dx, rng = _random(seed, 1500)
    layout = joint_layout(kin)
    mask = rng.random(Q.shape[0]) < 0.7
    moved = Q.copy()
    for i in np.flatnonzero(mask):
        moved[i] = pin.integrate(kin.model, Q[i], dx[i])
    expected, expected_mask = clamp_to_ranges(layout, moved, mask, with_mask=True)
    for groups in (joint_groups(kin.model), None):  # compiled, and the pin.integrate fallback
        out, clamped = Q.copy(), np.ones((Q.shape[0], kin.nv), dtype=bool)
        integrate_and_clamp(layout, kin.model, groups, Q, dx, np.flatnonzero(mask), out, clamped)
        assert np.array_equal(out, expected)
        assert np.array_equal(clamped[mask], expected_mask[mask]) and clamped[~mask].all()
    assert expected_mask.any()
    # configurations at their limits (as the last clamp left them) clamp again as the NumPy clamp does
    zero = np.zeros_like(dx)
    moved = expected.copy()
    for i in np.flatnonzero(mask):
        moved[i] = pin.integrate(kin.model, expected[i], zero[i])
    again, again_mask = clamp_to_ranges(layout, moved, mask, with_mask=True)
    out, clamped = expected.copy(), np.zeros((Q.shape[0], kin.nv), dtype=bool)
    integrate_and_clamp(layout, kin.model, joint_groups(kin.model), expected, zero, np.flatnonzero(mask), out, clamped)
    assert np.array_equal(out, again) and np.array_equal(clamped, again_mask) and again_mask.any()
