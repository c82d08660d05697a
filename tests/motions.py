"""The example motions of :mod:`modan_usd.solvers.motion.examples`, under the name the tests use."""

from modan_usd.solvers.motion.examples import *  # noqa: F403
from modan_usd.solvers.motion.examples import backflip, humanoid, stand_up, vertical_jump, walk  # noqa: F401
