"""Exaggeration: scale how far chosen joints move from the motion's neutral pose, keep the contacts by IK.

For every chosen joint ``j`` with rotations ``R_j(t)`` (relative to rest):

* the **neutral** ``N_j`` is their mean on the rotation manifold (the
  principal eigenvector of ``sum q q^T`` over the unit quaternions; a
  revolute joint's mean angle);
* the **deviation** ``d_j(t) = log(N_j^-1 R_j(t))`` (a rotation vector in the
  joint frame) is scaled by the joint's gain ``g_j``;
* the neutral may be turned by a **style offset** ``O_j = exp(theta_j a_j)``
  about the character's lateral or up axis expressed in the joint's rest frame;

so that ``R'_j(t) = O_j N_j exp(g_j d_j(t))``: the new motion swings ``g_j``
times as far about a new neutral pose. Styles (per unit ``amount`` A):

=========  ==========================================================================
proud      trunk 10 A deg back, head 6 A deg up, shoulders 12 A deg back; arm
           swing x(1 + 0.6 A), forearm x(1 + 0.4 A), leg swing x(1 + 0.25 A),
           stride x(1 + 0.15 A)
dejected   trunk 15 A deg forward, head 20 A deg down, shoulders 12 A deg forward;
           arm swing x(1 - 0.6 A), forearm x(1 - 0.5 A), leg swing x(1 - 0.2 A),
           stride x(1 - 0.2 A) (gains stop at 0)
custom     the chosen joints' deviation x(1 + A), no offset, same stride
=========  ==========================================================================

A longer or shorter stride scales the root's displacement along the walk's
overall heading (the horizontal direction from its first to its last
position), and the foot plants of the input move with it (each foot
rigidly with its ankle). The plants are detected on the input and held by
the posing solver as in retargeting, each planted link on its own input
path (shifted by the stride): the contacts stay exactly as the input had
them, and amount 0 returns the input. No foot link goes lower than it does
in the input. Every joint stays inside its range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.reuse.kinematics import link_poses, link_positions
from modan_usd.reuse.mapping import ROLES
from modan_usd.reuse.plant_ik import HoldReport, hold_plants
from modan_usd.reuse.plants import FOOT_ROLES, Plant, PlantSettings, detect_plants, runs
from modan_usd.reuse.ranges import clamp_to_ranges
from modan_usd.reuse.retarget import character_roles, size_of

STYLES: tuple[str, ...] = ("proud", "dejected", "custom")
#: The largest amount: proud then leans the trunk 100 deg back and custom swings 11x; dejected stops the
#: legs' swing from amount 5 on. Beyond it the offsets wrap round and the stride runs away.
MAX_AMOUNT = 10.0
TRUNK = ("spine_lower", "spine_upper", "chest")
HEAD = ("neck", "head")


@dataclass(frozen=True)
class Style:
    """A style per unit amount.

    Attributes:
        trunk_deg: Flexion of the trunk spread over its spine joints, deg (negative: extension).
        head_deg: Flexion of neck and head together, deg (negative: head up).
        shoulders_deg: Retraction of the clavicles about the up axis, deg (negative: forward).
        gains: Role stem (``upper_arm``...) -> change of its deviation gain.
        stride: Change of the stride factor.
    """

    trunk_deg: float
    head_deg: float
    shoulders_deg: float
    gains: dict[str, float]
    stride: float


PRESETS: dict[str, Style] = {
    "proud": Style(-10.0, -6.0, 12.0, {"upper_arm": 0.6, "forearm": 0.4, "thigh": 0.25, "shin": 0.25}, 0.15),
    "dejected": Style(15.0, 20.0, -12.0, {"upper_arm": -0.6, "forearm": -0.5, "thigh": -0.2, "shin": -0.2}, -0.2),
}


@dataclass(frozen=True, eq=False)
class ExaggerateResult:
    """The exaggerated motion and what was done.

    Attributes:
        Q: (F, nq) configurations.
        gains: Link -> deviation gain applied.
        offsets_deg: Link -> offset angle of its neutral, deg.
        stride: Stride factor applied.
        plants: Plants held.
        clearance_m: Planted height of each foot link, m.
        hold: The solver's report.
    """

    Q: np.ndarray
    gains: dict[str, float]
    offsets_deg: dict[str, float]
    stride: float
    plants: tuple[Plant, ...]
    clearance_m: dict[str, float]
    hold: HoldReport


def mean_rotation(quats: np.ndarray) -> np.ndarray:
    """Mean of unit quaternions (x, y, z, w), sign-invariant: the principal eigenvector of ``sum q q^T``."""
    _, vecs = np.linalg.eigh(quats.T @ quats)
    q = vecs[:, -1]
    return q if q[3] >= 0 else -q


def _choose(kin: KinematicModel, roles: list[str], chosen: list[str] | None) -> set[int]:
    """Link indices named by ``chosen`` (roles or link names); all links when ``None``."""
    ch = kin.character
    if chosen is None:
        return set(range(len(ch.links)))
    out = set()
    for item in chosen:
        if item in ch.link_names:
            out.add(ch.index(item))
        elif item in roles:
            out.add(roles.index(item))
        elif item in ROLES:
            raise InputError(f"role '{item}' is not on '{ch.name}'; its roles are: "
                             f"{', '.join(r for r in roles if r)}")
        else:
            raise InputError(f"'{item}' is neither a link nor a role of '{ch.name}'; links are: "
                             f"{', '.join(ch.link_names)}; roles are: {', '.join(r for r in roles if r)}")
    return out


def _axes(kin: KinematicModel, roles: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The character's left and up directions in the world."""
    up = kin.character.up_vector
    T = link_poses(kin, kin.neutral()[None])[0]
    pairs = [("thigh_l", "thigh_r"), ("upper_arm_l", "upper_arm_r"), ("clavicle_l", "clavicle_r")]
    for a, b in pairs:
        if a in roles and b in roles:
            left = T[roles.index(a), :3, 3] - T[roles.index(b), :3, 3]
            left -= (left @ up) * up
            if np.linalg.norm(left) > 1e-9:
                return left / np.linalg.norm(left), up
    return np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 0.0, 1.0]), up


def _plan(kin: KinematicModel, roles: list[str], selected: set[int], style: str, amount: float,
          ) -> tuple[dict[int, float], dict[int, tuple[np.ndarray, float]], float]:
    """Gain per link, (world axis, offset angle in rad) per link, and the stride factor."""
    if style == "custom":
        return {i: 1.0 + amount for i in selected}, {}, 1.0
    spec = PRESETS[style]
    left, up = _axes(kin, roles)
    gains: dict[int, float] = {}
    offsets: dict[int, tuple[np.ndarray, float]] = {}
    for group, total in ((TRUNK, spec.trunk_deg), (HEAD, spec.head_deg)):
        present = [roles.index(r) for r in group if r in roles and roles.index(r) in selected]
        for i in present:
            offsets[i] = (left, np.radians(total * amount / len(present)))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        role = f"clavicle_{side}"
        if role in roles and roles.index(role) in selected:
            offsets[roles.index(role)] = (up, np.radians(sign * spec.shoulders_deg * amount))
        for stem, change in spec.gains.items():
            role = f"{stem}_{side}"
            if role in roles and roles.index(role) in selected:
                gains[roles.index(role)] = max(0.0, 1.0 + change * amount)
    return gains, offsets, max(0.1, 1.0 + spec.stride * amount)


def _restyle(kin: KinematicModel, Q: np.ndarray, gains: dict[int, float],
             offsets: dict[int, tuple[np.ndarray, float]]) -> np.ndarray:
    """Apply ``R' = O N exp(g d)`` joint by joint (module doc)."""
    out = np.array(Q, dtype=float)
    T_rest = link_poses(kin, kin.neutral()[None])[0]
    for i, link in enumerate(kin.character.links):
        if i not in gains and i not in offsets:
            continue
        g = gains.get(i, 1.0)
        iq = int(kin.idx_q[i])
        if link.joint_type == "revolute":
            mean = float(np.mean(Q[:, iq]))
            out[:, iq] = mean + g * (Q[:, iq] - mean)
            continue
        if link.joint_type not in ("spherical", "free"):
            continue
        sl = slice(iq, iq + 4) if link.joint_type == "spherical" else slice(iq + 3, iq + 7)
        R = Rotation.from_quat(Q[:, sl])
        N = Rotation.from_quat(mean_rotation(R.as_quat()))
        d = (N.inv() * R).as_rotvec()
        new = N * Rotation.from_rotvec(g * d)
        if i in offsets:
            axis_world, angle = offsets[i]
            axis = T_rest[i, :3, :3].T @ axis_world
            new = Rotation.from_rotvec(angle * axis) * new
        out[:, sl] = new.as_quat()
    return out


def _stride_map(P: np.ndarray, up: np.ndarray, origin: np.ndarray, heading: np.ndarray, s: float) -> np.ndarray:
    """Scale displacements from ``origin`` along ``heading`` by ``s`` (positions (..., 3))."""
    d = (P - origin) @ heading
    return P + np.multiply.outer(d * (s - 1.0), heading)


def exaggerate(kin: KinematicModel, Q: np.ndarray, fps: float, *, style: str, amount: float,
               roles: list[str] | None = None, plants: PlantSettings | None = None,
               blend_s: float = 0.1) -> ExaggerateResult:
    """Exaggerate a motion in a style (module doc).

    Args:
        kin: The character's model.
        Q: (F, nq) motion on a uniform grid.
        fps: Its frames per second.
        style: ``proud``, ``dejected`` or ``custom``.
        amount: A in [0, MAX_AMOUNT] (0: unchanged up to the contact solve).
        roles: Roles or link names to style (default: every joint the style touches;
            required for ``custom``).
        plants: Plant detection thresholds.
        blend_s: Easing into and out of each plant, s.

    Returns:
        The result.

    Raises:
        InputError: For an unknown style, an amount outside [0, MAX_AMOUNT], unknown roles or links.
    """
    if style not in STYLES:
        raise InputError(f"style '{style}' does not exist; styles are: {', '.join(STYLES)}")
    if not np.isfinite(amount) or amount < 0:
        raise InputError(f"--amount {amount} must be a number >= 0")
    if amount > MAX_AMOUNT:
        raise InputError(f"--amount {amount:g} is out of range; valid: 0 to {MAX_AMOUNT:g} (1: the full style)")
    if style == "custom" and not roles:
        raise InputError("the custom style needs --roles (roles or link names whose deviation to scale)")
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    ch = kin.character
    all_roles = character_roles(kin)
    selected = _choose(kin, all_roles, roles)
    gains, offsets, stride = _plan(kin, all_roles, selected, style, amount)
    Q_new = _restyle(kin, Q, gains, offsets)
    up = ch.up_vector
    T0 = link_poses(kin, Q[[0, -1]])
    heading = T0[1, 0, :3, 3] - T0[0, 0, :3, 3]
    heading -= (heading @ up) * up
    moves = np.linalg.norm(heading) > 1e-3
    heading = heading / np.linalg.norm(heading) if moves else np.zeros(3)
    origin = T0[0, 0, :3, 3]
    if moves and stride != 1.0:
        R0 = ch.links[0].T_parent_joint[:3, :3]
        p_root = ch.links[0].T_parent_joint[:3, 3] + Q[:, 0:3] @ R0.T
        Q_new[:, 0:3] = (_stride_map(p_root, up, origin, heading, stride) - ch.links[0].T_parent_joint[:3, 3]) @ R0
    Q_new = clamp_to_ranges(kin, Q_new)
    feet = [i for i, r in enumerate(all_roles) if r in FOOT_ROLES]
    follow = {}
    names = [ch.links[i].name for i in feet]
    for c, i in enumerate(feet):
        if all_roles[i].startswith("toe"):
            foot = "foot" + all_roles[i][3:]
            if foot in all_roles and all_roles.index(foot) in feet:
                follow[c] = feet.index(all_roles.index(foot))
    held: list[Plant] = []
    clear: dict[str, float] = {}
    if feet:
        P = link_positions(kin, Q, feet)
        size, _ = size_of(kin, all_roles)
        mask, clearance = detect_plants(P, fps, up, size, plants)
        P_target = P.copy()
        if moves:  # each foot moves rigidly with its ankle, its toe along
            shift = _stride_map(P, up, origin, heading, stride) - P
            for c in range(len(feet)):
                P_target[:, c] += shift[:, follow.get(c, c)]
        held = [Plant(names[c], a, b, P_target[a:b, c].mean(axis=0), path_m=P_target[a:b, c])
                for c in range(len(feet)) for a, b in runs(mask[:, c])]
        clear = {n: float(min(c, (P[:, k] @ up).min())) for k, (n, c) in enumerate(zip(names, clearance, strict=True))}
    partners = {names[a]: names[b] for a, b in follow.items()} | {names[b]: names[a] for a, b in follow.items()}
    Q_out, hold = hold_plants(kin, Q_new, held, clear, blend_frames=int(round(blend_s * fps)), partners=partners,
                              secondary={names[c] for c in follow.values()})
    return ExaggerateResult(Q_out, {ch.links[i].name: g for i, g in gains.items()},
                            {ch.links[i].name: float(np.degrees(a)) for i, (_, a) in offsets.items()},
                            float(stride), tuple(held), clear, hold)
