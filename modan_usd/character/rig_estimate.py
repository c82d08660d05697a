"""Estimate MODAN link attributes for an existing rig from a humanoid preset and its geometry.

Used by ``modan rig`` (see ``docs/presets.md``). The rules:

* **Total mass**: ``BMI_KG_M2 * height^2`` (22 kg/m^2, a mid-normal body mass
  index) unless given; height is the extent of the skinned points at rest
  along the up axis or, without geometry, the joint extent times the
  preset's stature-to-joint-extent ratio.
* **Mass per link**: links whose role the preset has take the preset's mass
  fraction; the fractions of preset roles the rig lacks are folded into the
  nearest preset ancestor the rig has (no clavicle: its mass goes to the
  upper spine). Links without such a role take the share of the character's
  volume estimate (convex hull of the skinned points the link dominates, or
  a cylinder along its segment) or, with no geometry at all, of the total
  segment length; the preset links share the rest.
* **Centre of mass and inertia**: of the convex hull of the points the link
  dominates (uniform density), scaled to the link's mass; without enough
  points, of a cylinder along the segment (radius 0.15 of its length).
* **Limits, stiffness, importance, torque**: from the preset link of the
  same role (or of the nearest ancestor that has one). The rig's joint frames
  and rest pose differ from the builder's T-pose, so a spherical joint gets
  symmetric limits of +- the largest magnitude of any of the preset role's
  limits on all three axes (generous, never tighter than the preset);
  torques scale as ``m g L`` with the character's mass and height.
* **Joint types**: the root is ``free``, every other joint ``spherical``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.humanoid import PRESET_DOFS, build_humanoid
from modan_usd.character.model import Character, Link
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.errors import InputError

BMI_KG_M2 = 22.0
#: Statures and given body masses a rig or an import accepts: wide enough for a doll or a giant robot;
#: outside them the unit is wrong (a scale off by powers of ten) and the attribute estimates overflow
HEIGHT_RANGE_M = (0.05, 50.0)
MASS_RANGE_KG = (0.1, 1e5)


def check_size(height_m: float, mass_kg: float | None, *, height_reason: str) -> None:
    """Refuse a stature or a given mass outside :data:`HEIGHT_RANGE_M`, :data:`MASS_RANGE_KG`.

    Args:
        height_m: The stature the attributes will be estimated for, m.
        mass_kg: The given body mass, kg (None: estimated from the height, always in range).
        height_reason: Where the height came from, for the message.

    Raises:
        InputError: One line with the valid range.
    """
    lo, hi = HEIGHT_RANGE_M
    if not (np.isfinite(height_m) and lo <= height_m <= hi):
        raise InputError(f"the character would be {height_m:.4g} m tall ({height_reason}); valid: {lo:g} to "
                         f"{hi:g} m")
    lo, hi = MASS_RANGE_KG
    if mass_kg is not None and not (np.isfinite(mass_kg) and lo <= mass_kg <= hi):
        raise InputError(f"--mass {mass_kg:g} kg is out of range; valid: {lo:g} to {hi:g} kg")
REFERENCE_HEIGHT_M, REFERENCE_MASS_KG = 1.75, 70.0
DEFAULT_LIMIT_DEG = 90.0
DEFAULT_TORQUE_NM = 100.0
CYLINDER_RADIUS_FRACTION = 0.15


@dataclass(frozen=True)
class LinkSource:
    """Where the estimates of one link came from (for the command's report).

    Attributes:
        mass: ``"preset"``, ``"geometry"`` or ``"length"``.
        inertia: ``"points"`` (convex hull) or ``"cylinder"``.
        attributes: The preset role whose limits, stiffness and torque were used, or ``""``.
    """

    mass: str
    inertia: str
    attributes: str


def reference_preset(dof: int) -> Character:
    """The humanoid preset at the reference size (1.75 m, 70 kg)."""
    return build_humanoid(dof, REFERENCE_HEIGHT_M, REFERENCE_MASS_KG)


def choose_preset(roles: list[str]) -> int:
    """The preset DOF whose role set best matches ``roles`` (Jaccard index; ties: more DOF)."""
    have = {r for r in roles if r}

    def score(dof: int) -> tuple[float, int]:
        preset = {link.role for link in reference_preset(dof).links}
        return len(have & preset) / len(have | preset), dof

    return max(PRESET_DOFS, key=score)


def estimate_height_m(points_m: np.ndarray, joints_m: np.ndarray, up: np.ndarray, dof: int) -> tuple[float, str]:
    """Standing height along ``up``: of the skinned points, else of the joints scaled like the preset.

    Returns:
        Height in m and its source, ``"geometry"`` or ``"joints"``.
    """
    if len(points_m):
        h = points_m @ up
        return float(h.max() - h.min()), "geometry"
    ref = reference_preset(dof)
    kin = build_model(ref)
    ref_up = link_placements(kin, kin.neutral())[:, :3, 3] @ ref.up_vector
    h = joints_m @ up
    return float((h.max() - h.min()) * REFERENCE_HEIGHT_M / (ref_up.max() - ref_up.min())), "joints"


def _segment_end(T_world: np.ndarray, parents: list[int], i: int) -> np.ndarray:
    kids = [k for k, p in enumerate(parents) if p == i]
    p = T_world[i, :3, 3]
    if kids:
        end = T_world[kids, :3, 3].mean(axis=0)
        if np.linalg.norm(end - p) > 1e-4:
            return end
    if parents[i] >= 0:
        return p + 0.5 * (p - T_world[parents[i], :3, 3])
    return p + np.array([0.0, 0.0, 0.1])


def _hull(points: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Volume, centre and inertia per unit mass of the convex hull of points, or None if degenerate."""
    if len(points) < 4:
        return None
    import trimesh

    try:
        hull = trimesh.convex.convex_hull(points)
    except Exception:  # qhull raises several types for flat or repeated point sets
        return None
    if not hull.is_volume or hull.volume < 1e-9:
        return None
    return float(hull.volume), np.array(hull.center_mass), np.array(hull.moment_inertia) / float(hull.mass)


def _cylinder(start: np.ndarray, end: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Volume, centre, inertia per unit mass (world axes) and length of a cylinder between two points."""
    axis = end - start
    length = max(float(np.linalg.norm(axis)), 1e-3)
    z = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-9 else np.array([0.0, 0.0, 1.0])
    r = CYLINDER_RADIUS_FRACTION * length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    A = np.column_stack([x, np.cross(z, x), z])
    transverse = (3 * r * r + length * length) / 12.0
    inertia = A @ np.diag([transverse, transverse, r * r / 2.0]) @ A.T
    return float(np.pi * r * r * length), 0.5 * (start + end), inertia, length


def _folded_fractions(ref: Character, present: set[str]) -> dict[str, float]:
    """Preset mass fractions per role, with roles the rig lacks folded into present ancestors."""
    total = ref.total_mass_kg
    out: dict[str, float] = {}
    for link in ref.links:
        node = link
        while node.role not in present and node.parent >= 0:
            node = ref.links[node.parent]
        if node.role in present:
            out[node.role] = out.get(node.role, 0.0) + link.mass_kg / total
    return out


def estimate_links(links: list[Link], T_world: np.ndarray, roles: list[str], points_m: np.ndarray,
                   owners: np.ndarray, *, dof: int, total_mass_kg: float,
                   height_m: float) -> tuple[list[Link], list[LinkSource]]:
    """Fill every attribute of a rig's links (module doc gives the rules).

    Args:
        links: Bare links from the skeleton (names, parents, rest transforms).
        T_world: (n, 4, 4) rest world transforms of the joint frames, m.
        roles: Role per link (``""`` for none).
        points_m: (k, 3) skinned rest points in the world, m (may be empty).
        owners: (k,) index of the link that dominates each point.
        dof: The preset to take attributes from.
        total_mass_kg: Body mass, kg.
        height_m: Standing height, m.

    Returns:
        The links with every attribute set, and where each link's estimates came from.
    """
    ref = reference_preset(dof)
    by_role = {link.role: link for link in ref.links}
    parents = [link.parent for link in links]
    fractions = _folded_fractions(ref, set(roles))
    torque_scale = (total_mass_kg / REFERENCE_MASS_KG) * (height_m / REFERENCE_HEIGHT_M)
    bodies, volumes, lengths = [], np.zeros(len(links)), np.zeros(len(links))
    for i in range(len(links)):
        start, end = T_world[i, :3, 3], _segment_end(T_world, parents, i)
        hull = _hull(points_m[owners == i]) if len(points_m) else None
        vol_c, com_c, inertia_c, lengths[i] = _cylinder(start, end)
        bodies.append((hull[1], hull[2], "points") if hull else (com_c, inertia_c, "cylinder"))
        volumes[i] = hull[0] if hull else vol_c
    share = volumes / volumes.sum() if len(points_m) else lengths / lengths.sum()
    matched = np.array([role in fractions for role in roles])
    weights = np.array([fractions.get(role, 0.0) for role in roles])
    mass_fraction = np.where(matched, 0.0, share)
    if matched.any():
        mass_fraction[matched] = weights[matched] / weights[matched].sum() * (1.0 - mass_fraction.sum())
    mass_fraction = np.maximum(mass_fraction, 1e-4)
    masses = mass_fraction / mass_fraction.sum() * total_mass_kg
    out, sources = [], []
    for i, link in enumerate(links):
        node = i
        while node >= 0 and roles[node] not in by_role:
            node = parents[node]
        source = by_role[roles[node]] if node >= 0 else None
        if source is not None and source.joint_type == "free":
            source = None  # the preset root is unactuated and unlimited: nothing to inherit
        com_w, inertia_unit_w, inertia_source = bodies[i]
        R, p = T_world[i, :3, :3], T_world[i, :3, 3]
        if link.parent < 0:
            jtype, low, high, torque = "free", np.zeros(0), np.zeros(0), 0.0
        else:
            if source is not None and len(source.limit_low_rad):
                bound = min(np.pi, float(np.abs(np.concatenate([source.limit_low_rad, source.limit_high_rad])).max()))
            else:
                bound = np.radians(DEFAULT_LIMIT_DEG)
            jtype, low, high = "spherical", np.full(3, -bound), np.full(3, bound)
            torque = (source.max_torque_nm if source is not None else DEFAULT_TORQUE_NM) * torque_scale
        out.append(link.with_(
            joint_type=jtype, mass_kg=float(masses[i]), com_m=R.T @ (com_w - p),
            inertia_kgm2=masses[i] * (R.T @ inertia_unit_w @ R), limit_low_rad=low, limit_high_rad=high,
            stiffness_weight=source.stiffness_weight if source is not None else 1.0,
            importance=source.importance if source is not None else 1.0, max_torque_nm=float(torque),
            role=roles[i],
        ))
        mass_source = "preset" if matched[i] else "geometry" if len(points_m) else "length"
        sources.append(LinkSource(mass_source, inertia_source, source.role if source is not None else ""))
    return out, sources
