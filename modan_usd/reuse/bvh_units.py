"""Length units of a BVH file: given, from a known height, or guessed, always with the reason.

BVH has no unit field. In order:

1. ``--scale S``: S metres per file unit.
2. ``--height M``: the scale that makes the estimated stature M metres.
3. Mixamo names (``mixamorig:``): centimetres, Mixamo's export unit.
4. CMU names (``LHipJoint``, ``LowerBack``... or ``lfemur``...) with the hips
   15-21 units high in the first frame: CMU length units, 1/0.45 inch =
   0.05644 m (the ASF files' ``length 0.45``; the hips stand about 17.9 units high).
5. Otherwise the unit among metres, centimetres, millimetres and inches
   that makes the estimated stature closest (in ratio) to 1.7 m.

The stature estimate (:func:`stature`) uses the legs where the roles give
them (hip-knee plus knee-ankle length over the reference preset's ratio of
that length to its stature), else the joint extent along up times the
preset's stature-to-joint-extent ratio.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from modan_usd.character.rig_estimate import REFERENCE_HEIGHT_M, estimate_height_m, reference_preset
from modan_usd.errors import InputError
from modan_usd.reuse.mapping import detect_convention

CMU_METERS_PER_UNIT = 0.0254 / 0.45
GUESS_UNITS: dict[str, float] = {"metres": 1.0, "centimetres": 0.01, "millimetres": 0.001, "inches": 0.0254}
TYPICAL_STATURE_M = 1.7
CMU_HIP_RANGE_UNITS = (15.0, 21.0)


@dataclass(frozen=True)
class Units:
    """The file's length unit and why it was chosen.

    Attributes:
        meters_per_unit: Metres per file unit.
        name: ``"given"``, ``"from height"``, ``"centimetres"``, ``"CMU units"``, ``"metres"``...
        reason: One sentence for the report.
    """

    meters_per_unit: float
    name: str
    reason: str


@lru_cache(maxsize=1)
def _leg_ratio() -> float:
    """Stature over (hip-knee + knee-ankle) length of the reference preset."""
    ref = reference_preset(54)
    p = {link.role: np.zeros(3) for link in ref.links}
    for link in ref.links:
        p[link.role] = link.T_parent_joint[:3, 3] + (p[ref.links[link.parent].role] if link.parent >= 0 else 0.0)
    leg = np.linalg.norm(p["shin_l"] - p["thigh_l"]) + np.linalg.norm(p["foot_l"] - p["shin_l"])
    return float(REFERENCE_HEIGHT_M / leg)


def leg_length(positions: np.ndarray, roles: list[str]) -> float | None:
    """Mean hip-knee-ankle length of the two legs (units of ``positions``), or ``None`` without legs."""
    index = {r: i for i, r in enumerate(roles) if r}
    lengths = []
    for side in ("l", "r"):
        chain = [index.get(f"{part}_{side}") for part in ("thigh", "shin", "foot")]
        if None not in chain:
            a, b, c = (positions[i] for i in chain)
            lengths.append(np.linalg.norm(b - a) + np.linalg.norm(c - b))
    return float(np.mean(lengths)) if lengths and np.mean(lengths) > 0 else None


def stature(positions: np.ndarray, roles: list[str], up: np.ndarray, dof: int) -> tuple[float, str]:
    """Estimated standing height in the units of ``positions`` and how it was estimated.

    Args:
        positions: (n, 3) rest joint positions.
        roles: Role per joint.
        up: Up vector.
        dof: Preset used for the joint-extent ratio.

    Returns:
        ``(height, method)`` with method ``"legs"`` or ``"joints"``.
    """
    leg = leg_length(positions, roles)
    if leg is not None:
        return leg * _leg_ratio(), "legs"
    height, _ = estimate_height_m(np.zeros((0, 3)), positions, up, dof)
    return height, "joints"


def choose_units(names: list[str], raw_stature: float, root_height: float, *, scale: float | None = None,
                 height_m: float | None = None) -> Units:
    """Pick the file's unit (rules in the module doc).

    Args:
        names: Joint names as in the file.
        raw_stature: Estimated stature in file units.
        root_height: Height of the root joint in the first frame, file units.
        scale: ``--scale``: metres per unit.
        height_m: ``--height``: the stature to scale to, m.

    Returns:
        The unit and the reason.

    Raises:
        InputError: For both options at once, non-positive values, or a skeleton with no extent.
    """
    if scale is not None and height_m is not None:
        raise InputError("give --scale or --height, not both")
    if scale is not None:
        if not np.isfinite(scale) or scale <= 0:
            raise InputError(f"--scale {scale} must be a positive number of metres per file unit")
        return Units(float(scale), "given", f"--scale: {scale:g} m per file unit")
    if not np.isfinite(raw_stature) or raw_stature <= 0:
        raise InputError("the skeleton has no extent (all offsets are zero); its size cannot be estimated")
    if height_m is not None:
        if not np.isfinite(height_m) or height_m <= 0:
            raise InputError(f"--height {height_m} must be a positive number of metres")
        s = height_m / raw_stature
        return Units(s, "from height", f"--height {height_m:g} m: the skeleton is {raw_stature:.4g} units tall, "
                                       f"so {s:.6g} m per unit")
    convention = detect_convention(names)
    if convention == "mixamo":
        return Units(0.01, "centimetres", "Mixamo joint names (mixamorig:): Mixamo exports centimetres")
    lo, hi = CMU_HIP_RANGE_UNITS
    if convention in ("cmu", "cmu_asf") and lo <= root_height <= hi:
        return Units(CMU_METERS_PER_UNIT, "CMU units",
                     f"CMU joint names and hips {root_height:.1f} units high: CMU length units "
                     f"(1/0.45 inch = {CMU_METERS_PER_UNIT:.5f} m)")
    name = min(GUESS_UNITS, key=lambda u: abs(np.log(raw_stature * GUESS_UNITS[u] / TYPICAL_STATURE_M)))
    s = GUESS_UNITS[name]
    return Units(s, name, f"the skeleton is {raw_stature:.4g} units tall: assumed {name} "
                          f"({raw_stature * s:.2f} m; use --scale or --height otherwise)")
