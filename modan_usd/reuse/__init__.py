"""Motion reuse and motion capture (paper 5.2, 5.4): BVH in and out, retargeting, exaggeration.

Pure numpy/scipy/Pinocchio; the USD side is :mod:`modan_usd.usd.bvh_stage`.
Public API::

    bvh = read_bvh("walk.bvh")                          # parse (any channel order, 6-channel joints, End Sites)
    imported = import_bvh(bvh, skip_first_frame=True)   # Character + (times, Q), units reported
    result = retarget(source_kin, Q, fps, target_kin, RetargetOptions(time_scale="froude"))
    styled = exaggerate(kin, Q, fps, style="proud", amount=1.0)
    bvh_out = export_bvh(character, Q, fps)             # any character back to BVH

See ``docs/reuse.md`` for the algorithms and their assumptions.
"""

from modan_usd.reuse.bvh import Bvh, BvhError, BvhJoint, format_bvh, parse_bvh, read_bvh, write_bvh
from modan_usd.reuse.bvh_export import BvhLayout, export_bvh
from modan_usd.reuse.bvh_import import BvhImport, import_bvh
from modan_usd.reuse.exaggerate import STYLES, ExaggerateResult, exaggerate
from modan_usd.reuse.mapping import (
    CONVENTIONS,
    ROLES,
    RoleMap,
    assign_roles,
    detect_convention,
    joint_name,
    load_role_map,
)
from modan_usd.reuse.metrics import ContactMetrics, contact_metrics
from modan_usd.reuse.plants import Plant, PlantSettings, detect_plants
from modan_usd.reuse.retarget import RetargetOptions, RetargetResult, retarget
from modan_usd.reuse.walk import synthetic_walk

__all__ = [
    "CONVENTIONS",
    "ROLES",
    "STYLES",
    "Bvh",
    "BvhError",
    "BvhImport",
    "BvhJoint",
    "BvhLayout",
    "ContactMetrics",
    "ExaggerateResult",
    "Plant",
    "PlantSettings",
    "RetargetOptions",
    "RetargetResult",
    "RoleMap",
    "assign_roles",
    "contact_metrics",
    "detect_convention",
    "detect_plants",
    "exaggerate",
    "export_bvh",
    "format_bvh",
    "import_bvh",
    "joint_name",
    "load_role_map",
    "parse_bvh",
    "read_bvh",
    "retarget",
    "synthetic_walk",
    "write_bvh",
]
