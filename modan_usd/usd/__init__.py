"""Everything that touches pxr: schema registration, stage I/O, characters and motions on stages."""

from modan_usd.usd.schema_registration import plugin_dir, register_schemas

__all__ = ["plugin_dir", "register_schemas", "usd_version"]

register_schemas()


def usd_version() -> str:
    """The usd-core version, e.g. ``"0.26.11"``."""
    from pxr import Usd

    return ".".join(map(str, Usd.GetVersion()))
