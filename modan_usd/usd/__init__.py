"""Everything that touches pxr: schema registration, stage I/O, characters and motions on stages."""

from modan_usd.usd.schema_registration import plugin_dir, register_schemas

register_schemas()
