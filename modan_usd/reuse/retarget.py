"""Retargeting: one character's motion on another of other size, proportions and joint count.

The algorithm (``docs/reuse.md`` gives the assumptions):

1. **Map by role** (:func:`~modan_usd.reuse.mapping.match_joints`): joints of
   the same role, then of the same name; unmatched target joints keep their
   rest rotation relative to their parent. No common role is an error.
2. **Size**: ``s = L_target / L_source`` with ``L`` the hip-knee-ankle leg
   length at rest (the stature estimate when a character has no legs).
   With ``time_scale="froude"`` the motion is resampled to last ``sqrt(s)``
   times as long (equal Froude number ``v^2 / (g L)``: speeds scale by
   ``sqrt(s)``), at the same frame rate.
3. **Align rest poses and carry world rotations**
   (:mod:`~modan_usd.reuse.alignment`): each mapped target bone points where
   its source bone points, whatever the two rest postures and joint frames.
   A revolute target joint keeps the twist about its axis; every joint is
   then clamped into its range.
4. **Root path**: the pelvis moves by ``s`` times the source pelvis's
   displacement from its start (horizontally from the target's own rest
   place), and its height above the ground is ``s`` times the source's;
   then the whole path is shifted vertically so planted ankles stand, on
   average, at their planted height.
5. **Foot plants** (:mod:`~modan_usd.reuse.plants`) detected on the source
   (or given), carried to the same frames of the target. Planted heights:
   the target's own rest heights when its rest pose stands on the ground
   (the presets: soles on the floor, whatever the source's mocap ankle
   heights), else the source's times ``s``. Each plant is held where the
   aligned motion puts the link (the median over the plant), toes consistently with their
   foot; the posing solver holds them (:mod:`~modan_usd.reuse.plant_ik`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.character.summary import height_m, rest_points_world_m
from modan_usd.errors import InputError
from modan_usd.reuse.alignment import rest_alignments, smallest_rotation, transfer_rotations
from modan_usd.reuse.bvh_units import leg_length
from modan_usd.reuse.kinematics import link_poses, link_positions
from modan_usd.reuse.mapping import assign_roles, match_joints
from modan_usd.reuse.plant_ik import HoldReport, hold_plants, plant_targets
from modan_usd.reuse.plants import FOOT_ROLES, Plant, PlantSettings, detect_plants
from modan_usd.reuse.ranges import clamp_to_ranges
from modan_usd.reuse.resample import resample
from modan_usd.reuse.rotations import rotations_to_configuration

TIME_SCALES: tuple[str, ...] = ("none", "froude")


@dataclass(frozen=True)
class RetargetOptions:
    """Settings of :func:`retarget`.

    Attributes:
        time_scale: ``"none"`` or ``"froude"`` (duration times ``sqrt(size ratio)``).
        plants: Plant detection thresholds.
        contacts: Source link name -> (F,) planted frames of the source, instead of detection.
        blend_s: Easing into and out of each plant, s.
    """

    time_scale: str = "none"
    plants: PlantSettings = field(default_factory=PlantSettings)
    contacts: dict[str, np.ndarray] | None = None
    blend_s: float = 0.1

    def __post_init__(self) -> None:
        if self.time_scale not in TIME_SCALES:
            raise InputError(f"time scale '{self.time_scale}' does not exist; time scales are: "
                             f"{', '.join(TIME_SCALES)}")


@dataclass(frozen=True, eq=False)
class RetargetResult:
    """A retargeted motion and how it was made.

    Attributes:
        times_s: (G,) frame times, s.
        Q: (G, nq) target configurations.
        fps: Frames per second.
        pairs: ``(source link, target link, role or "name:...")`` of every mapped joint.
        unmapped_target: Target links that kept their rest rotation.
        size_ratio: ``L_target / L_source``.
        size_method: ``"legs"`` or ``"height"``.
        time_factor: Duration ratio (``sqrt(size_ratio)`` with Froude, else 1).
        plants: The plants held, on target links and frames.
        clearance_m: Planted height of each target foot link, m.
        clearance_from: ``"target rest"`` (the target's rest pose stands on the ground: its own
            ankle and toe heights) or ``"scaled source"`` (the source's planted heights times ``s``).
        root_shift_m: Vertical shift applied to the scaled root path, m.
        hold: The solver's report.
    """

    times_s: np.ndarray
    Q: np.ndarray
    fps: float
    pairs: tuple[tuple[str, str, str], ...]
    unmapped_target: tuple[str, ...]
    size_ratio: float
    size_method: str
    time_factor: float
    plants: tuple[Plant, ...]
    clearance_m: dict[str, float]
    clearance_from: str
    root_shift_m: float
    hold: HoldReport


def character_roles(kin: KinematicModel) -> list[str]:
    """The links' roles, or roles guessed from names and shape when no link has one."""
    character = kin.character
    roles = [link.role for link in character.links]
    if any(roles):
        return roles
    T = link_poses(kin, kin.neutral()[None])[0]
    parents = np.array([link.parent for link in character.links])
    return [g.role for g in assign_roles(list(character.link_names), parents, T[:, :3, 3], character.up_vector)]


def size_of(kin: KinematicModel, roles: list[str]) -> tuple[float, str]:
    """Leg length at rest (m, ``"legs"``), else the rest height (``"height"``)."""
    T = link_poses(kin, kin.neutral()[None])[0]
    leg = leg_length(T[:, :3, 3], roles)
    return (leg, "legs") if leg is not None else (height_m(kin.character), "height")


def joint_pairs(source: KinematicModel, target: KinematicModel) -> tuple[list[tuple[int, int, str]], list[str],
                                                                         list[str]]:
    """Mapped joints ``(source, target, how)`` and both characters' roles.

    Raises:
        InputError: When the skeletons share no role besides the pelvis and no name.
    """
    rs, rt = character_roles(source), character_roles(target)
    s_ch, t_ch = source.character, target.character
    pairs = match_joints(rs, rt, list(s_ch.link_names), list(t_ch.link_names))
    useful = [p for p in pairs if p[2] != "pelvis"]
    if not useful:
        listed = ", ".join(sorted(r for r in rs if r)) or "none"
        listed_t = ", ".join(sorted(r for r in rt if r)) or "none"
        raise InputError(f"'{s_ch.name}' and '{t_ch.name}' share no roles and no joint names (source roles: "
                         f"{listed}; target roles: {listed_t}); give a map file (--map / --target-map)")
    if not any(j == 0 for _, j, _ in pairs) and not any(i == 0 for i, _, _ in pairs):
        pairs = [(0, 0, "root"), *pairs]
    return pairs, rs, rt


def _foot_columns(pairs: list[tuple[int, int, str]]) -> tuple[list[int], list[int], dict[int, int]]:
    """Source and target indices of mapped foot links, and toe column -> foot column."""
    feet = [(i, j, how) for i, j, how in pairs if how in FOOT_ROLES]
    follow = {}
    for c, (_, _, how) in enumerate(feet):
        if how.startswith("toe"):
            foot = next((k for k, f in enumerate(feet) if f[2] == "foot" + how[3:]), None)
            if foot is not None:
                follow[c] = foot
    return [f[0] for f in feet], [f[1] for f in feet], follow


def retarget(source: KinematicModel, Q_source: np.ndarray, fps: float, target: KinematicModel,
             options: RetargetOptions | None = None) -> RetargetResult:
    """Put a source motion on a target character (module doc).

    Args:
        source: The source character's model.
        Q_source: (F, nq_s) source motion on a uniform grid.
        fps: Its frames per second.
        target: The target character's model.
        options: Settings.

    Returns:
        The target's motion and the report.

    Raises:
        InputError: For skeletons without common roles, a contacts mask of the wrong length, bad options.
    """
    options = options or RetargetOptions()
    Q_source = np.atleast_2d(np.asarray(Q_source, dtype=float))
    F = len(Q_source)
    pairs, roles_s, roles_t = joint_pairs(source, target)
    s_ch, t_ch = source.character, target.character
    size_s, method_s = size_of(source, roles_s)
    size_t, method_t = size_of(target, roles_t)
    ratio = size_t / size_s
    method = "legs" if method_s == method_t == "legs" else "height"
    if method == "height":
        ratio = height_m(t_ch) / height_m(s_ch)
    k = float(np.sqrt(ratio)) if options.time_scale == "froude" else 1.0
    G = max(1, int(round((F - 1) * k)) + 1)
    times = np.arange(G) / fps
    Q_s = resample(source, np.arange(F) / fps, Q_source, times / k) if k != 1.0 else Q_source
    src_feet, tgt_feet, follow = _foot_columns(pairs)
    mask_src, clear_src = _source_plants(source, Q_source, fps, src_feet, size_s, options)
    frame_of = np.clip(np.round(times * fps / k).astype(int), 0, F - 1)
    mask = mask_src[frame_of]
    up_s, up_t = s_ch.up_vector, t_ch.up_vector
    g_s, g_t = s_ch.environment.ground_height_m, t_ch.environment.ground_height_m
    grounded = grounded_heights(target, tgt_feet)  # step 7
    clearance = grounded if grounded is not None else ratio * (clear_src - g_s) + g_t

    W = smallest_rotation(up_s, up_t)
    T_s_rest = link_poses(source, source.neutral()[None])[0]
    T_t_rest = link_poses(target, target.neutral()[None])[0]
    T_s = link_poses(source, Q_s)
    by_target = {j: i for i, j, _ in pairs}
    parents_s = np.array([link.parent for link in s_ch.links])
    parents_t = np.array([link.parent for link in t_ch.links])
    A = rest_alignments(T_s_rest[:, :3, 3], parents_s, T_t_rest[:, :3, 3], parents_t, by_target, W)
    R_mapped = transfer_rotations(T_s[..., :3, :3], T_s_rest[:, :3, :3], T_t_rest[:, :3, :3], by_target, A, W)
    Q_ref = rotations_to_configuration(target, R_mapped, G)
    Q_ref = clamp_to_ranges(target, Q_ref)

    pelvis = next((j for _, j, how in pairs if how == "pelvis"), 0)
    R_root_rest = t_ch.links[0].T_parent_joint[:3, :3]
    Q_ref[:, 0:3] = _root_path(source, target, Q_ref, T_s, pelvis, by_target.get(pelvis, 0), ratio, W) @ R_root_rest
    names = [t_ch.links[j].name for j in tgt_feet]
    P_ref = link_positions(target, Q_ref, tgt_feet) if tgt_feet else np.zeros((G, 0, 3))
    ankles = [c for c in range(len(tgt_feet)) if c not in follow]
    shift = 0.0
    if ankles and mask[:, ankles].any():  # planted ankles at their planted height, on average
        shift = float(np.mean((clearance[ankles][None, :] - P_ref[:, ankles] @ up_t)[mask[:, ankles]]))
        Q_ref[:, 0:3] += shift * (R_root_rest.T @ up_t)
        P_ref = P_ref + shift * up_t
    lengths = {c: float(np.linalg.norm(t_ch.links[tgt_feet[c]].T_parent_joint[:3, 3])) for c in follow}
    if grounded is not None:  # the target's own soles: no toe below its rest height above the ground
        plants = plant_targets(P_ref, mask, clearance, up_t, names, follow, lengths, floor_m=clearance)
    else:
        plants = plant_targets(P_ref, mask, clearance, up_t, names, follow, lengths)
        clearance = _toe_clearances(plants, names, follow, clearance, up_t)
        plants = plant_targets(P_ref, mask, clearance, up_t, names, follow, lengths)
    clear = {n: float(c) for n, c in zip(names, clearance, strict=True)}
    partners = {names[a]: names[b] for a, b in follow.items()} | {names[b]: names[a] for a, b in follow.items()}
    Q, hold = hold_plants(target, Q_ref, plants, clear, blend_frames=int(round(options.blend_s * fps)),
                          partners=partners, secondary={names[c] for c in follow.values()})
    mapped_t = set(by_target)
    return RetargetResult(
        times, Q, float(fps),
        tuple((s_ch.links[i].name, t_ch.links[j].name, how) for i, j, how in pairs),
        tuple(link.name for j, link in enumerate(t_ch.links) if j not in mapped_t),
        float(ratio), method, k, tuple(plants), clear, "target rest" if grounded is not None else "scaled source",
        shift, hold)


def _root_path(source: KinematicModel, target: KinematicModel, Q_ref: np.ndarray, T_s: np.ndarray, pelvis: int,
               pelvis_s: int, ratio: float, W: np.ndarray) -> np.ndarray:
    """(F, 3) world root displacement that puts the target pelvis on the scaled source pelvis path (step 5)."""
    s_ch, t_ch = source.character, target.character
    up = t_ch.up_vector
    p_src = T_s[:, pelvis_s, :3, 3]
    disp = ratio * (p_src - p_src[:1]) @ W.T
    horizontal = disp - np.outer(disp @ up, up)
    height = ratio * (p_src @ s_ch.up_vector - s_ch.environment.ground_height_m) + t_ch.environment.ground_height_m
    rest = link_poses(target, target.neutral()[None])[0, pelvis, :3, 3]
    p_des = rest - (rest @ up) * up + horizontal + np.outer(height, up)
    return p_des - link_positions(target, Q_ref, [pelvis])[:, 0]  # the root shift moves everything rigidly


def grounded_heights(kin: KinematicModel, links: list[int], tolerance: float = 0.02) -> np.ndarray | None:
    """Rest heights of some links above the ground when the rest pose stands on it, else ``None``.

    The rest pose stands on the ground when its lowest point (joints and
    segment ends) is within ``tolerance`` of the character's height of the
    ground, as for the humanoid presets (soles on the ground): their ankles
    and toes then have known heights above their soles.
    """
    ch = kin.character
    if not links:
        return None
    points = rest_points_world_m(ch) @ ch.up_vector - ch.environment.ground_height_m
    if abs(points.min()) > tolerance * height_m(ch):
        return None
    T = link_poses(kin, kin.neutral()[None])[0]
    return T[links, :3, 3] @ ch.up_vector - ch.environment.ground_height_m


def _toe_clearances(plants: list[Plant], names: list[str], follow: dict[int, int], clearance: np.ndarray,
                    up: np.ndarray) -> np.ndarray:
    """A toe's planted height where its foot's geometry puts it (the median of its foot-placed targets)."""
    out = np.array(clearance, dtype=float)
    for c in follow:
        heights = [p.p_world_m @ up for p in plants if p.link == names[c]]
        if heights:
            out[c] = float(np.median(heights))
    return out


def _source_plants(source: KinematicModel, Q: np.ndarray, fps: float, feet: list[int], size_m: float,
                   options: RetargetOptions) -> tuple[np.ndarray, np.ndarray]:
    """Planted frames (F, k) and planted heights (k,) of the source's mapped foot links."""
    F = len(Q)
    if not feet:
        return np.zeros((F, 0), dtype=bool), np.zeros(0)
    P = link_positions(source, Q, feet)
    ch = source.character
    if options.contacts is None:
        return detect_plants(P, fps, ch.up_vector, size_m, options.plants)
    mask = np.zeros((F, len(feet)), dtype=bool)
    for name, m in options.contacts.items():
        m = np.asarray(m, dtype=bool)
        if m.shape != (F,):
            raise InputError(f"contacts of link '{name}' cover {m.shape[0]} frames; the motion has {F}")
        index = ch.index(name)
        if index in feet:
            mask[:, feet.index(index)] |= m
    h = P @ ch.up_vector
    clearance = np.array([np.median(h[mask[:, c], c]) if mask[:, c].any() else h[:, c].min()
                          for c in range(len(feet))])
    return mask, clearance


def contacts_from_pins(character: Character, pins: list, times: np.ndarray) -> dict[str, np.ndarray]:
    """Planted frames per link from stored contacts (``ModanPin`` of kind ``contact``).

    Args:
        character: The character the pins belong to.
        pins: :class:`~modan_usd.character.annotations.StoredPin` list.
        times: (F,) time codes of the motion.

    Raises:
        InputError: For a pin on a link the character does not have, or no contacts at all.
    """
    out: dict[str, np.ndarray] = {}
    for p in pins:
        if p.kind != "contact":
            continue
        character.index(p.link)
        m = (times >= p.start_time - 1e-9) & (times <= p.end_time + 1e-9)
        out[p.link] = out.get(p.link, np.zeros(len(times), dtype=bool)) | m
    if not out:
        raise InputError("the contacts stage has no ModanPin prims of kind 'contact'")
    return out
