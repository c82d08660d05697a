"""Stages the renderer tests share (no tests here): humanoids with a motion, pins and contacts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import modan_usd
from modan_usd.character.annotations import StoredPin
from modan_usd.usd.annotations_io import write_pins
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import write_motion
from modan_usd.usd.stage_io import new_stage, save_stage_as


def _quat(axis: str, angle: np.ndarray) -> np.ndarray:
    return Rotation.from_euler(axis, np.asarray(angle)[:, None]).as_quat()


def walk_q(kin, times: np.ndarray, *, step_m: float = 0.02) -> np.ndarray:
    """A deterministic walk-like motion: the root moves along +Z, arms down and swinging, legs stepping."""
    Q = np.tile(kin.neutral(), (len(times), 1))
    phase = 2 * np.pi * np.asarray(times, dtype=float) / 24.0
    c = kin.character
    Q[:, 2] = step_m * np.asarray(times, dtype=float)

    def put(name: str, quat: np.ndarray) -> None:
        i = c.index(name)
        Q[:, kin.idx_q[i]:kin.idx_q[i] + 4] = quat

    def bend(name: str, angle: np.ndarray) -> None:
        Q[:, kin.idx_q[c.index(name)]] = angle

    swing = 0.5 * np.sin(phase)
    put("LeftArm", Rotation.from_euler("zx", np.stack([np.full_like(phase, -1.2), swing], 1)).as_quat())
    put("RightArm", Rotation.from_euler("zx", np.stack([np.full_like(phase, 1.2), -swing], 1)).as_quat())
    put("LeftUpLeg", _quat("x", -0.45 * np.sin(phase)))
    put("RightUpLeg", _quat("x", 0.45 * np.sin(phase)))
    for name, sign in (("LeftLeg", 1.0), ("RightLeg", -1.0)):
        low, high = c.link(name).limit_low_rad[0], c.link(name).limit_high_rad[0]
        bend(name, np.clip(0.4 * (1 + sign * np.sin(phase)) * np.sign(high if abs(high) > abs(low) else low),
                           low, high))
    return Q


def humanoid_stage(dof: int = 54, *, frames: int = 24, pins: bool = False, motion: bool = True):
    """An in-memory humanoid stage with a walk over ``frames`` samples (and a pin and a contact)."""
    character = modan_usd.build_humanoid(dof, 1.75, 70.0)
    stage = new_stage(time_codes_per_second=24.0)
    root = write_character(stage, character)
    if motion:
        kin = modan_usd.build_model(character)
        times = np.arange(frames, dtype=float)
        write_motion(stage, kin, times, walk_q(kin, times), "/Humanoid/Animations/Walk")
    if pins:
        write_pins(stage, root, character, [
            StoredPin(name="HandPin", link="LeftHand", kind="pin", point_m=np.array([0.05, 0.0, 0.0]),
                      p_world_target_m=np.array([0.4, 1.1, 0.3])),
            StoredPin(name="FootContact", link="RightFoot", kind="contact", point_m=np.array([0.0, -0.05, 0.05])),
        ])
    return stage, character


def save(stage, path: Path) -> Path:
    """Save an in-memory stage."""
    return save_stage_as(stage, path)
