"""Stage-level facts for ``modan info``: layers, units, time range, rigging state."""

from __future__ import annotations

from typing import Any

from pxr import Usd, UsdGeom

from modan_usd.usd.character_reader import _link_prims, read_skeleton


def stage_facts(stage: Usd.Stage, prim_path: str | None = None) -> dict[str, Any]:
    """Layers (strongest first), units, time range and how many joints carry MODAN link prims."""
    skel = read_skeleton(stage, prim_path)
    rigged = len(_link_prims(skel.skel_root))
    return {
        "skel_root": str(skel.skel_root.GetPath()),
        "skeleton": str(skel.skeleton.GetPath()),
        "joints": len(skel.joints),
        "joints_with_link_prims": rigged,
        "layers": [layer.identifier for layer in stage.GetLayerStack(includeSessionLayers=False)],
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": float(UsdGeom.GetStageMetersPerUnit(stage)),
        "time_codes_per_second": float(stage.GetTimeCodesPerSecond()),
        "start_time_code": float(stage.GetStartTimeCode()),
        "end_time_code": float(stage.GetEndTimeCode()),
    }
