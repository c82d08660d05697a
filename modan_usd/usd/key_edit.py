"""Move a key on a stage's motion: its SkelAnimation sample and its ``modan:keyTimes`` entry move together.

Written into the stage's edit target (the viewer's recording layer): the
bound animation's composed samples are copied there without the key's old
time and with the key's pose at the new time, so the composed motion is the
old one with the key moved (the frames between neighbouring samples then
interpolate as UsdSkel does). The input's layers are never written.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError, StageError
from modan_usd.usd.annotations_io import read_key_times, write_key_times
from modan_usd.usd.motion_io import animation_of, read_motion, sample_times, write_motion

ATOL = 1e-6


def move_key(stage: Usd.Stage, kin: KinematicModel, from_code: float, to_code: float) -> np.ndarray:
    """Move the key at ``from_code`` to ``to_code`` in the stage's edit target.

    Args:
        stage: Stage whose edit target is the edit layer.
        kin: The character's kinematic model.
        from_code: Time code of an existing key.
        to_code: Its new time code (within the stage's range, not another key).

    Returns:
        The new key times.

    Raises:
        InputError: No key at ``from_code``, ``to_code`` already a key, outside the range or not finite.
        StageError: The character has no bound animation.
    """
    anim = animation_of(stage)
    if anim is None:
        raise StageError("the character has no bound animation, so it has no keys to move")
    keys = read_key_times(anim)
    from_code, to_code = float(from_code), float(to_code)
    if not np.isfinite(to_code):
        raise InputError(f"a key cannot move to {to_code}")
    hit = np.isclose(keys, from_code, rtol=0.0, atol=ATOL)
    if not hit.any():
        listed = ", ".join(f"{k:g}" for k in keys) or "none"
        raise InputError(f"no key at {from_code:g}; the keys are at {listed}")
    if abs(to_code - from_code) <= ATOL:
        return keys
    if np.isclose(keys, to_code, rtol=0.0, atol=ATOL).any():
        raise InputError(f"{to_code:g} is already a key; delete it first or choose another frame")
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not start - ATOL <= to_code <= end + ATOL:
        raise InputError(f"a key cannot move to {to_code:g}: the stage's range is {start:g}..{end:g}")
    times = sample_times(stage)
    _, Q = read_motion(stage, kin, times)
    _, q_key = read_motion(stage, kin, np.array([from_code]))
    keep = ~(np.isclose(times, from_code, rtol=0.0, atol=ATOL) | np.isclose(times, to_code, rtol=0.0, atol=ATOL))
    new_times = np.concatenate([times[keep], [to_code]])
    new_Q = np.concatenate([Q[keep], q_key])
    order = np.argsort(new_times)
    layer = stage.GetEditTarget().GetLayer()
    for name in ("translations", "rotations"):  # the edit layer's own samples: replaced, not merged
        path = stage.GetEditTarget().MapToSpecPath(anim.GetPrim().GetPath().AppendProperty(name))
        for t in layer.ListTimeSamplesForPath(path):
            layer.EraseTimeSample(path, t)
    written = write_motion(stage, kin, new_times[order], new_Q[order], anim.GetPath(), bind=False)
    new_keys = np.sort(np.concatenate([keys[~hit], [to_code]]))
    write_key_times(written, new_keys)
    return new_keys
