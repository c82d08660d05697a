"""Write one pose (or a span of poses) into the edit layer without hiding the rest of the motion.

Time samples in a stronger layer hide every weaker sample of the same
attribute, so a single new sample would erase the base motion. These
functions copy the composed samples of the bound animation into the edit
layer together with the new ones, so the composed result is the base motion
plus the edit.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.usd.annotations_io import read_key_times, write_key_times
from modan_usd.usd.character_reader import find_skel_root
from modan_usd.usd.motion_io import animation_of, read_motion, sample_times, write_motion

MOTION_NAME = "Motion"


def motion_path(stage: Usd.Stage, prim_path: str | None = None) -> Sdf.Path:
    """Where poses go: the bound animation if it has samples, else ``<SkelRoot>/Animations/Motion``."""
    anim = animation_of(stage, prim_path)
    if anim is not None and sample_times(stage, prim_path).size:
        return anim.GetPath()
    return find_skel_root(stage, prim_path).GetPath().AppendPath(f"Animations/{MOTION_NAME}")


def write_poses(stage: Usd.Stage, kin: KinematicModel, times: np.ndarray, Q: np.ndarray, *,
                key: bool = False, prim_path: str | None = None) -> Sdf.Path:
    """Author poses at ``times`` into the stage's edit target, keeping every other sample.

    Args:
        stage: Stage whose edit target is the user's edit layer.
        kin: The character's kinematic model.
        times: (F,) time codes of the new poses.
        Q: (F, nq) configurations.
        key: Also mark the times as keys (``modan:keyTimes``).
        prim_path: SkelRoot path.

    Returns:
        Path of the SkelAnimation written.
    """
    # seconds x time codes per second lands a hair off the stage's codes (15.000000000000002): snap
    times = np.round(np.atleast_1d(np.asarray(times, dtype=float)), 9)
    Q = np.atleast_2d(Q)
    old_anim = animation_of(stage, prim_path)
    old_times = sample_times(stage, prim_path)
    keys = read_key_times(old_anim)
    if old_times.size:
        _, Q_old = read_motion(stage, kin, old_times, prim_path)
        keep = ~np.isclose(old_times[:, None], times[None, :], rtol=0.0, atol=1e-6).any(axis=1)
        all_times = np.concatenate([old_times[keep], times])
        all_Q = np.concatenate([Q_old[keep], Q])
        order = np.argsort(all_times)
        all_times, all_Q = all_times[order], all_Q[order]
    else:
        all_times, all_Q = times, Q
    path = motion_path(stage, prim_path)
    anim = write_motion(stage, kin, all_times, all_Q, path)
    if key or keys.size:
        write_key_times(anim, np.union1d(keys, times) if key else keys)
    return path
