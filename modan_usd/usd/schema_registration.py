"""Register the Modan USD schema plugin with USD's plugin system.

USD builds its schema registry once, on first use (a ``Usd.SchemaRegistry``
query, defining a typed prim, opening a stage). Plugins registered after
that are known to ``Plug`` but their schemas never reach the registry, and
``RegisterPlugins`` reports no error. :func:`register_schemas` therefore
checks the result and raises :class:`SchemaRegistrationError` when it came
too late.
"""

from __future__ import annotations

import os
from pathlib import Path

from modan_usd.errors import SchemaRegistrationError

__all__ = ["PLUGIN_NAME", "SCHEMA_NAMES", "plugin_dir", "register_schemas"]

PLUGIN_NAME = "modanUsd"
"""The ``Name`` of the plugin in ``plugInfo.json``."""

SCHEMA_NAMES: tuple[str, ...] = ("ModanLinkAPI", "ModanJointLimitAPI", "ModanCharacterAPI")
"""Identifiers of the API schemas the plugin defines."""

_registered = False


def plugin_dir() -> Path:
    """Return the folder holding the plugin's ``plugInfo.json``.

    Returns:
        ``modan_usd_schemas.PLUGIN_DIR`` when that package is installed,
        otherwise the ``schemas/`` folder of the source tree this module
        belongs to. The path is absolute.
    """
    try:
        import modan_usd_schemas
    except ImportError:
        return Path(__file__).resolve().parents[2] / "schemas"
    return Path(modan_usd_schemas.PLUGIN_DIR).resolve()


def _in_plugin_path_env(directory: Path) -> bool:
    """Tell whether ``PXR_PLUGINPATH_NAME`` names ``directory`` (or its plugInfo.json)."""
    for entry in os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep):
        if not entry:
            continue
        path = Path(entry)
        if path.name == "plugInfo.json":
            path = path.parent
        try:
            if path.resolve() == directory:
                return True
        except OSError:
            continue
    return False


def _unusable_schemas() -> tuple[list[str], list[str]]:
    """Check the USD schema registry for the plugin's schemas.

    Returns:
        The identifiers the registry does not know, and those it knows
        without any property (its generatedSchema.usda was not found).
    """
    from pxr import Usd

    registry = Usd.SchemaRegistry()
    missing: list[str] = []
    empty: list[str] = []
    for name in SCHEMA_NAMES:
        definition = registry.FindAppliedAPIPrimDefinition(name)
        if definition is None:
            missing.append(name)
        elif not definition.GetPropertyNames():
            empty.append(name)
    return missing, empty


def register_schemas() -> None:
    """Register the Modan schema plugin and check that USD knows its schemas.

    Idempotent. Skips ``Plug.Registry().RegisterPlugins`` when the plugin is
    already registered (for example through ``PXR_PLUGINPATH_NAME`` set
    before pxr was imported), then checks that ``Usd.SchemaRegistry``
    defines every schema in :data:`SCHEMA_NAMES`.

    Raises:
        SchemaRegistrationError: If the plugin folder lacks ``plugInfo.json``,
            if the loaded plugin does not lead USD to its
            ``generatedSchema.usda``, or if the schema registry was built
            before registration (the schemas then stay unknown for the rest
            of the process).
    """
    global _registered
    if _registered:
        return
    directory = plugin_dir()
    if not (directory / "plugInfo.json").is_file():
        raise SchemaRegistrationError(
            f"no plugInfo.json in {directory}; regenerate it with "
            "`python schemas/generate.py`"
        )
    from pxr import Plug

    registry = Plug.Registry()
    if registry.GetPluginWithName(PLUGIN_NAME) is None:
        registry.RegisterPlugins(str(directory))
    if registry.GetPluginWithName(PLUGIN_NAME) is None:
        raise SchemaRegistrationError(
            f"USD did not load the schema plugin in {directory}; "
            "check its plugInfo.json"
        )
    missing, empty = _unusable_schemas()
    if empty:
        raise SchemaRegistrationError(
            f"USD knows the schemas {', '.join(empty)} but found no definition for "
            f"them: the plugin USD loaded ({registry.GetPluginWithName(PLUGIN_NAME).path}) "
            "does not lead to its generatedSchema.usda; regenerate it with "
            "`python schemas/generate.py`"
        )
    if missing:
        late_env = (" (PXR_PLUGINPATH_NAME names the folder, but it was set after "
                    "pxr was imported)" if _in_plugin_path_env(directory) else "")
        raise SchemaRegistrationError(
            f"USD does not know the schemas {', '.join(missing)} from {directory}: "
            f"the USD schema registry was built before the plugin was registered"
            f"{late_env}, and USD cannot add schemas to a built registry. Import "
            "modan_usd before anything touches Usd.SchemaRegistry (creating or "
            "opening a stage, defining a typed prim, querying the registry), "
            f"or set PXR_PLUGINPATH_NAME={directory} before importing pxr."
        )
    _registered = True
