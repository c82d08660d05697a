"""A MODAN character and motion as a BVH file.

BVH joint frames are aligned with the file's world axes at rest (zero
channels), so any character can be written, whatever its rest orientations:

* ``OFFSET`` of a joint: its rest position minus its parent's, in the file's
  (Y-up) world axes and units.
* Rotation channels of joint ``j`` at a frame: the local rotation
  ``B_parent^T B_j`` of ``B_j = C R_world_j R_world_j,rest^T C^T`` (each
  joint's world rotation relative to its rest, in the file's axes; ``C``
  turns a Z-up world Y up), as Euler angles in the joint's channel order.
* Root position channels: the root's world position.

For a character imported from BVH the file's joint names, channel orders,
End Sites and unit are reused (:class:`BvhLayout`), so the export matches
the original file up to float precision; otherwise every joint gets
``Zrotation Yrotation Xrotation`` (the root also ``X/Y/Zposition``), leaves an
End Site at their segment end, and lengths are in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.geometry import segment_end_m
from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import build_model
from modan_usd.errors import InputError
from modan_usd.reuse.bvh import Bvh, BvhJoint
from modan_usd.reuse.bvh_kinematics import matrices_to_euler
from modan_usd.reuse.kinematics import link_poses
from modan_usd.reuse.mapping import joint_name

DEFAULT_ROTATIONS = ("Zrotation", "Yrotation", "Xrotation")
ROOT_POSITIONS = ("Xposition", "Yposition", "Zposition")
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class BvhLayout:
    """What a stage remembers of the BVH file it was imported from.

    Attributes:
        names: Joint names as in the file, in link order.
        channels: Channels per joint, as in the file.
        end_sites: End Site offsets per joint, m.
        meters_per_unit: The file's unit, m.
    """

    names: tuple[str, ...]
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[np.ndarray, ...]
    meters_per_unit: float


def _channels(stored: tuple[str, ...] | None, is_root: bool) -> tuple[str, ...]:
    """The stored channels when they hold three distinct rotations (and a root's three positions), else defaults."""
    stored = tuple(stored or ())
    rotations = tuple(c for c in stored if c.endswith("rotation"))
    positions = tuple(c for c in stored if c.endswith("position"))
    keep = len(rotations) == 3 and len(set(rotations)) == 3 and (not is_root or len(positions) == 3)
    if keep:
        return stored
    if is_root:
        positions = ROOT_POSITIONS
    return positions + (rotations if len(rotations) == 3 and len(set(rotations)) == 3 else DEFAULT_ROTATIONS)


def export_bvh(character: Character, Q: np.ndarray, fps: float, *, layout: BvhLayout | None = None,
               meters_per_unit: float | None = None, convention: str | None = None, source: str = "<export>") -> Bvh:
    """Turn a motion of a character into a BVH file (rules in the module doc).

    Args:
        character: The character.
        Q: (F, nq) configurations.
        fps: Frames per second of ``Q``.
        layout: Names, channels, End Sites and unit of an imported file (reused when given).
        meters_per_unit: Length unit of the file, m (default: the layout's, else 1: metres).
        convention: Rename joints that have a role to this naming convention (``mixamo``, ``cmu``...).
        source: Name used in messages.

    Returns:
        The BVH file.

    Raises:
        InputError: For a non-positive unit or frame rate, or an unknown convention.
    """
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"frame rate {fps} must be positive")
    n = len(character.links)
    if layout is not None and len(layout.names) != n:
        layout = None  # the stage's skeleton changed since the import: write it afresh
    mpu = meters_per_unit if meters_per_unit is not None else (layout.meters_per_unit if layout else 1.0)
    if not np.isfinite(mpu) or mpu <= 0:
        raise InputError(f"--scale {mpu} must be a positive number of metres per file unit")
    kin = build_model(character)
    C = Z_UP_TO_Y_UP if character.up_axis == "Z" else np.eye(3)
    T_rest = link_poses(kin, kin.neutral()[None])[0]
    T = link_poses(kin, np.atleast_2d(Q))
    B = C @ T[..., :3, :3] @ np.swapaxes(T_rest[:, :3, :3], -1, -2) @ C.T
    p_rest = T_rest[:, :3, 3] @ C.T / mpu
    p_root = T[:, 0, :3, 3] @ C.T / mpu
    joints: list[BvhJoint] = []
    columns: list[np.ndarray] = []
    for i, link in enumerate(character.links):
        parent = link.parent
        channels = _channels(layout.channels[i] if layout else None, parent < 0)
        offset = p_rest[i] - (p_rest[parent] if parent >= 0 else 0.0)
        local = B[:, i] if parent < 0 else np.swapaxes(B[:, parent], -1, -2) @ B[:, i]
        order = "".join(c[0] for c in channels if c.endswith("rotation"))
        angles = matrices_to_euler(local, order)
        position = p_root if parent < 0 else np.broadcast_to(offset, (len(T), 3))
        for c in channels:
            axis = "XYZ".index(c[0])
            columns.append(position[:, axis] if c.endswith("position") else angles[:, order.index(c[0])])
        if layout is not None:
            ends = np.asarray(layout.end_sites[i]).reshape(-1, 3) / mpu
        elif not character.children(i):
            ends = (C @ T_rest[i, :3, :3] @ segment_end_m(character, i))[None] / mpu
        else:
            ends = np.zeros((0, 3))
        name = layout.names[i] if layout else link.name
        if convention and link.role:
            name = joint_name(link.role, convention)
        joints.append(BvhJoint(name, parent, offset, channels, ends))
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        dupes = sorted({x for x in names if names.count(x) > 1})
        raise InputError(f"the exported joint names would repeat ({', '.join(dupes)}); choose another convention")
    motion = np.stack(columns, axis=1) if columns else np.zeros((len(T), 0))
    return Bvh(tuple(joints), 1.0 / fps, motion, source)
