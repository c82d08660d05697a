"""A BVH file as a MODAN character and motion.

* **Links**: one per BVH joint (``End Site`` blocks are not links; they are
  kept for export). The root is a free joint, every other joint spherical.
  Names lose a namespace (``mixamorig:Hips`` -> ``Hips``) when that keeps
  them unique and become valid USD identifiers; the file's spellings are kept.
* **Rest pose**: the BVH offsets with identity rotations (BVH's own zero
  pose, which for many files is not a T-pose), Y up. A joint with position
  channels takes them, from the first imported frame, as its offset; the
  root stands at the first frame's height above the origin.
* **Units**: :mod:`modan_usd.reuse.bvh_units`; the character is in metres.
* **Attributes**: estimated from the humanoid builder's anthropometrics by
  role (:func:`modan_usd.character.rig_estimate.estimate_links`; masses from
  the preset's fractions, body mass ``22 kg/m^2 x height^2`` unless given).
* **Motion**: frame ``k`` at time code ``k`` (``--skip-first-frame`` drops
  frame 0, e.g. CMU's reference T-pose); ``q`` holds each joint's rotation
  relative to its rest (identity) orientation and the root's displacement.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from modan_usd.character.model import Character, Link
from modan_usd.character.pinocchio_model import build_model
from modan_usd.character.rig_estimate import BMI_KG_M2, check_size, choose_preset, estimate_links
from modan_usd.errors import InputError
from modan_usd.reuse.bvh import Bvh
from modan_usd.reuse.bvh_kinematics import local_quaternions
from modan_usd.reuse.bvh_units import Units, choose_units, stature
from modan_usd.reuse.mapping import RoleMap, assign_roles, leaf_name
from modan_usd.reuse.resample import resample, uniform_times

UP = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True, eq=False)
class BvhImport:
    """A BVH file turned into a character and its motion.

    Attributes:
        character: The character in metres (Y up), every attribute estimated.
        times: (F,) time codes (frame numbers at ``fps``).
        Q: (F, nq) configurations.
        fps: Frames (time codes) per second.
        units: The length unit assumed and why.
        height_m: Estimated stature, m; ``height_method`` says how (``legs``, ``joints``).
        height_method: ``"legs"`` or ``"joints"``.
        preset: The humanoid preset the attributes came from (40, 48 or 54).
        bvh_names: The file's joint names, in link order.
        channels: Each joint's channels, as in the file.
        end_sites: Each joint's End Site offsets, m.
        role_sources: Where each link's role came from (``map``, ``convention``, ``name``, ``topology``, ``""``).
        notes: Things the report should mention (varying position channels, resampling...).
    """

    character: Character
    times: np.ndarray
    Q: np.ndarray
    fps: float
    units: Units
    height_m: float
    height_method: str
    preset: int
    bvh_names: tuple[str, ...]
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[np.ndarray, ...]
    role_sources: tuple[str, ...]
    notes: tuple[str, ...] = ()


def link_names(names: list[str] | tuple[str, ...]) -> list[str]:
    """Valid, unique USD identifiers for BVH joint names (namespaces dropped when that stays unique)."""
    leaves = [leaf_name(n) for n in names]
    base = leaves if len(set(leaves)) == len(leaves) else list(names)
    out: list[str] = []
    for name in base:
        ident = re.sub(r"[^A-Za-z0-9_]", "_", name) or "joint"
        ident = f"_{ident}" if ident[0].isdigit() else ident
        candidate, n = ident, 1
        while candidate in out:
            candidate, n = f"{ident}_{n}", n + 1
        out.append(candidate)
    return out


def _rest_offsets(bvh: Bvh, t_local: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """(n, 3) rest offsets in file units (position channels of the first frame replace offsets) and notes."""
    offsets = np.stack([j.offset for j in bvh.joints])
    notes = []
    for i, joint in enumerate(bvh.joints):
        if joint.parent >= 0 and joint.has_position:
            offsets[i] = t_local[0, i]
            spread = float(np.abs(t_local[:, i] - t_local[0, i]).max())
            if spread > 1e-6 * max(1.0, float(np.abs(offsets).max())):
                notes.append(f"joint '{joint.name}': its position channels vary by up to {spread:.4g} units; "
                             "MODAN's joints are rigid, so the first frame's values are used")
    return offsets, notes


def import_bvh(bvh: Bvh, *, scale: float | None = None, height_m: float | None = None, fps: float | None = None,
               skip_first_frame: bool = False, name: str = "Character", mass_kg: float | None = None,
               role_map: RoleMap | None = None) -> BvhImport:
    """Convert a parsed BVH file into a character and a motion (rules in the module doc).

    Args:
        bvh: The parsed file.
        scale: Metres per file unit (``--scale``).
        height_m: Stature to scale to, m (``--height``).
        fps: Resample the motion to this rate (default: the file's).
        skip_first_frame: Drop frame 0 (CMU's reference T-pose).
        name: Character (SkelRoot) name; must be a valid identifier.
        mass_kg: Body mass, kg (default: from the height).
        role_map: The user's joint-to-role map.

    Returns:
        The import.

    Raises:
        InputError: For bad options, a map naming missing joints, or too few frames.
    """
    if skip_first_frame:
        if bvh.n_frames < 2:
            raise InputError(f"{bvh.source}: --skip-first-frame needs at least 2 frames; the file has 1")
        bvh = bvh.with_frames(slice(1, None))
    quats, t_local = local_quaternions(bvh)
    offsets, notes = _rest_offsets(bvh, t_local)
    parents = bvh.parents
    rest = np.zeros_like(offsets)
    for i, p in enumerate(parents):
        rest[i] = offsets[i] + (rest[p] if p >= 0 else 0.0)
    guesses = assign_roles(list(bvh.names), parents, rest, UP, role_map=role_map)
    roles = [g.role for g in guesses]
    dof = choose_preset(roles)
    raw_height, method = stature(rest, roles, UP, dof)
    root_y = float(t_local[0, 0] @ UP)
    units = choose_units(list(bvh.names), raw_height, root_y, scale=scale, height_m=height_m)
    s = units.meters_per_unit
    names = link_names(bvh.names)
    root_rest = UP * root_y * s
    bare, paths = [], []
    for i, joint in enumerate(bvh.joints):
        T = np.eye(4)
        T[:3, 3] = root_rest if joint.parent < 0 else offsets[i] * s
        paths.append(names[i] if joint.parent < 0 else f"{paths[joint.parent]}/{names[i]}")
        bare.append(Link(name=names[i], joint_path=paths[i], parent=int(joint.parent),
                         joint_type="free" if joint.parent < 0 else "spherical", T_parent_joint=T,
                         limit_low_rad=np.zeros(0) if joint.parent < 0 else np.full(3, -np.pi),
                         limit_high_rad=np.zeros(0) if joint.parent < 0 else np.full(3, np.pi), role=roles[i]))
    height = raw_height * s
    check_size(height, mass_kg, height_reason=f"{units.reason}; check --scale or --height")
    mass = float(mass_kg) if mass_kg is not None else BMI_KG_M2 * height**2
    T_world = np.tile(np.eye(4), (len(bare), 1, 1))
    T_world[:, :3, 3] = rest * s
    T_world[0, :3, 3] = root_rest
    links, _ = estimate_links(bare, T_world, roles, np.zeros((0, 3)), np.zeros(0, dtype=int), dof=dof,
                              total_mass_kg=mass, height_m=height)
    character = Character(name=name, links=tuple(links), preset=f"humanoid{dof}", up_axis="Y")
    kin = build_model(character)
    Q = np.tile(kin.neutral(), (bvh.n_frames, 1))
    for i, link in enumerate(character.links):
        iq = int(kin.idx_q[i])
        if link.joint_type == "free":
            Q[:, iq:iq + 3] = t_local[:, i] * s - root_rest
            Q[:, iq + 3:iq + 7] = quats[:, i]
        else:
            Q[:, iq:iq + 4] = quats[:, i]
    rate = bvh.fps
    times = np.arange(bvh.n_frames, dtype=float)
    if fps is not None and abs(fps - rate) > 1e-9:
        if not np.isfinite(fps) or fps <= 0:
            raise InputError(f"--fps {fps} must be a positive number")
        new_s = uniform_times((bvh.n_frames - 1) / rate, fps)
        Q = resample(kin, times / rate, Q, new_s)
        notes.append(f"resampled from {rate:g} to {fps:g} frames per second ({bvh.n_frames} -> {len(new_s)} frames)")
        rate, times = float(fps), np.arange(len(new_s), dtype=float)
    if not np.isfinite(Q).all():
        raise InputError(f"{bvh.source}: the motion gives non-finite configurations")
    return BvhImport(character, times, Q, rate, units, float(height), method, dof, bvh.names,
                     tuple(j.channels for j in bvh.joints), tuple(j.end_sites * s for j in bvh.joints),
                     tuple(g.source for g in guesses), tuple(notes))
