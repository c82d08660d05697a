"""The compiled tangent steps against Pinocchio's ``difference``, bit for bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from motions import humanoid, random_configurations, walk

from modan_usd.solvers.motion.config_kernels import joint_groups
from modan_usd.solvers.motion.difference_kernels import tangent_steps_frames
from modan_usd.solvers.motion.finite_differences import tangent_steps


def _pinocchio_steps(model: pin.Model, Q: np.ndarray) -> np.ndarray:
    return np.array([pin.difference(model, Q[i], Q[i + 1]) for i in range(Q.shape[0] - 1)])


@pytest.mark.parametrize("dofs", [None, 54])
def test_tangent_steps_are_pinocchios_difference(dofs):
    kin = humanoid() if dofs is None else humanoid(dofs)
    groups = joint_groups(kin.model)
    assert groups is not None
    rng = np.random.default_rng(1)
    moving = walk(kin, steps=2).Q
    near = np.repeat(moving[:6], 2, axis=0)  # equal frames (the Taylor branches), then small steps
    near[1::2] += 1e-9 * rng.normal(size=near[1::2].shape)
    flipped = moving[:8].copy()
    flipped[1::2, 3:7] *= -1.0  # the same rotations, quaternions of the other sign (w < 0)
    for Q in (random_configurations(kin, 40), moving, near, flipped):
        Q = np.ascontiguousarray(Q)
        out = np.empty((Q.shape[0] - 1, kin.nv))
        tangent_steps_frames(Q, *groups, out)
        assert np.array_equal(out, _pinocchio_steps(kin.model, Q))
        assert np.array_equal(tangent_steps(kin, Q), out)
