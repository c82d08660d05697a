"""MODAN for USD: one-operation posing, dynamic motion generation and interference checking on OpenUSD.

Importing the package registers the MODAN USD schemas (before anything builds
USD's schema registry). A DCC that does not import ``modan_usd`` can set
``PXR_PLUGINPATH_NAME`` to :func:`plugin_dir` instead.
"""

from modan_usd.usd import plugin_dir, register_schemas  # noqa: I001  (registers schemas first)
from modan_usd.character.humanoid import PRESET_DOFS, build_humanoid
from modan_usd.character.model import Character, Environment, Link
from modan_usd.character.pinocchio_model import KinematicModel, build_model, link_placements
from modan_usd.errors import ModanError

__version__ = "0.1.0"

__all__ = [
    "PRESET_DOFS",
    "Character",
    "Environment",
    "KinematicModel",
    "Link",
    "ModanError",
    "build_humanoid",
    "build_model",
    "link_placements",
    "plugin_dir",
    "register_schemas",
]
