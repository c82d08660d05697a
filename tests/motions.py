"""The example motions of :mod:`modan_usd.solvers.motion.examples`, under the name the tests use."""

from modan_usd.solvers.motion.examples import *  # noqa: F403
from modan_usd.solvers.motion.examples import backflip, humanoid, stand_up, vertical_jump, walk  # noqa: F401


def random_configurations(kin, n: int):
    """(n, nq) random configurations of ``kin`` (Pinocchio's sampler, joints within [-1, 1] where unbounded)."""
    import numpy as np
    import pinocchio as pin

    return np.array([pin.randomConfiguration(kin.model, -np.ones(kin.nq), np.ones(kin.nq)) for _ in range(n)])


def cut(motion, frames: int):
    """The first ``frames`` frames of ``motion`` with its last frame made a key (the benchmark's walks)."""
    from modan_usd.solvers.motion import Motion

    mask = motion.key_mask[:frames].copy()
    mask[-1] = True
    return Motion(motion.times_s[:frames], motion.Q[:frames], mask, motion.fps)
