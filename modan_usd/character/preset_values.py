"""Per-role preset values, normalized by the character's size, and their scaling to another character.

A studio preset stores, per role, values that do not depend on size as they
are (limits in degrees, stiffness weight, importance) and values that do as
ratios (``docs/presets.md``):

* mass fraction ``m_link / M`` (``M`` the total body mass),
* centre of mass per height ``c / h``,
* principal moments of inertia per mass and height squared ``I / (m_link h^2)``
  and the principal axes,
* maximum torque per body mass and height ``tau / (M h)`` (dynamic similarity,
  as :func:`modan_usd.character.humanoid._torque`).

``h`` is the character's skeleton height: the extent of its rest joint
origins along the up axis. It depends only on the skeleton, so applying a
preset never changes the measure it was scaled by.

The centre of mass and the principal axes are stored in the canonical
character frame (the world frame turned to Y up), not in the link's joint
frame: each link's rest orientation turns them back into its own joint
frame. Presets therefore move between rigs whose joint frames are oriented
differently, provided their rest poses and facing directions are alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.model import Character
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.errors import InputError


@dataclass(frozen=True)
class RoleValues:
    """One role's preset values (size-independent ones as they are, size-dependent ones normalized).

    Attributes:
        role: The role, e.g. ``"thigh_l"``.
        joint_type: Joint type of the link the values came from.
        limit_names: Limit instances (``rotX``... or ``angle``).
        limit_low_deg: Lower limits, degrees.
        limit_high_deg: Upper limits, degrees.
        stiffness_weight: Stiffness weight (dimensionless).
        importance: Importance (dimensionless).
        mass_fraction: Link mass over total body mass.
        com_per_height: (3,) centre of mass over skeleton height, canonical axes.
        inertia_per_mass_height2: (3,) principal moments over ``m_link h^2``.
        principal_axes_xyzw: (4,) principal axes in canonical axes, quaternion (x, y, z, w).
        torque_per_mass_height: Max torque over ``M h``, N m / (kg m).
    """

    role: str
    joint_type: str
    limit_names: tuple[str, ...]
    limit_low_deg: tuple[float, ...]
    limit_high_deg: tuple[float, ...]
    stiffness_weight: float
    importance: float
    mass_fraction: float
    com_per_height: tuple[float, float, float]
    inertia_per_mass_height2: tuple[float, float, float]
    principal_axes_xyzw: tuple[float, float, float, float]
    torque_per_mass_height: float


@dataclass(frozen=True)
class ScaledMass:
    """Size-dependent values of one link, scaled to a character.

    Attributes:
        mass_kg: Link mass, kg.
        com_m: (3,) centre of mass in the link frame, m.
        moments_kgm2: (3,) principal moments of inertia, kg m^2.
        principal_axes_xyzw: (4,) principal axes quaternion (x, y, z, w).
        max_torque_nm: Maximum joint torque, N m.
    """

    mass_kg: float
    com_m: np.ndarray
    moments_kgm2: np.ndarray
    principal_axes_xyzw: np.ndarray
    max_torque_nm: float


def skeleton_height_m(character: Character) -> float:
    """Extent of the rest joint origins along the up axis, m (the size presets scale by)."""
    kin = build_model(character)
    up = link_placements(kin, kin.neutral())[:, :3, 3] @ character.up_vector
    height = float(up.max() - up.min())
    if height <= 1e-6:
        raise InputError(f"character '{character.name}' has no height (its joints are level); "
                         "presets scale by the skeleton height")
    return height


def canonical_rotations(character: Character) -> np.ndarray:
    """Rest orientation of every link's joint frame in the canonical (Y-up) character frame, (n, 3, 3)."""
    kin = build_model(character)
    R_world_link = link_placements(kin, kin.neutral())[:, :3, :3]
    R_canon_world = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]) if character.up_axis == "Z" else np.eye(3)
    return np.einsum("ij,njk->nik", R_canon_world, R_world_link)


def principal_moments(inertia_kgm2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments and a right-handed axes quaternion (x, y, z, w) of a symmetric tensor."""
    from scipy.spatial.transform import Rotation

    moments, axes = np.linalg.eigh(0.5 * (inertia_kgm2 + inertia_kgm2.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return np.maximum(moments, 0.0), Rotation.from_matrix(axes).as_quat()


def normalize_character(character: Character) -> tuple[list[RoleValues], list[str]]:
    """Per-role values of a character, size-dependent ones normalized (module doc).

    Returns:
        One :class:`RoleValues` per role (the first link of a repeated role
        wins), and the names of the links left out (no role, or a repeat).
    """
    M, h = character.total_mass_kg, skeleton_height_m(character)
    canon = canonical_rotations(character)
    values: dict[str, RoleValues] = {}
    skipped: list[str] = []
    for link, R in zip(character.links, canon, strict=True):
        if not link.role or link.role in values:
            skipped.append(link.name)
            continue
        moments, axes = principal_moments(R @ link.inertia_kgm2 @ R.T)
        values[link.role] = RoleValues(
            role=link.role, joint_type=link.joint_type, limit_names=link.limit_names,
            limit_low_deg=tuple(np.degrees(link.limit_low_rad).tolist()),
            limit_high_deg=tuple(np.degrees(link.limit_high_rad).tolist()),
            stiffness_weight=link.stiffness_weight, importance=link.importance,
            mass_fraction=link.mass_kg / M, com_per_height=tuple((R @ link.com_m / h).tolist()),
            inertia_per_mass_height2=tuple((moments / (link.mass_kg * h * h)).tolist()),
            principal_axes_xyzw=tuple(axes.tolist()), torque_per_mass_height=link.max_torque_nm / (M * h),
        )
    return list(values.values()), skipped


def scale_masses(fractions: dict[int, float], own_masses_kg: np.ndarray, total_mass_kg: float) -> np.ndarray:
    """Link masses: the preset links share what the other links leave of the total, by their fractions.

    Args:
        fractions: Link index -> composed mass fraction, for links that take the preset.
        own_masses_kg: (n,) the character's own link masses (kept for the other links).
        total_mass_kg: The character's total mass, kg.

    Returns:
        (n,) masses summing to ``total_mass_kg``.

    Raises:
        InputError: If the fractions are not positive or nothing is left for the preset links.
    """
    masses = np.array(own_masses_kg, dtype=float)
    if not fractions:
        return masses
    index = np.array(sorted(fractions))
    f = np.array([fractions[i] for i in index])
    if not np.isfinite(f).all() or (f <= 0).any():
        raise InputError("preset mass fractions must be finite and > 0")
    others = np.setdiff1d(np.arange(len(masses)), index)
    available = total_mass_kg - float(masses[others].sum())
    if available <= 0:
        raise InputError(f"the links outside the preset already weigh {masses[others].sum():.3f} kg "
                         f"of {total_mass_kg:.3f} kg; nothing is left for the preset's links")
    masses[index] = f / f.sum() * available
    return masses


def scale_link(mass_kg: float, com_per_height: np.ndarray, inertia_per_mass_height2: np.ndarray,
               axes_xyzw: np.ndarray, torque_per_mass_height: float, R_canon_link: np.ndarray, *,
               total_mass_kg: float, height_m: float) -> ScaledMass:
    """Turn one link's normalized values into SI values in its joint frame, for a character of this size.

    Args:
        mass_kg: The link's mass (see :func:`scale_masses`), kg.
        com_per_height: (3,) centre of mass over height, canonical axes.
        inertia_per_mass_height2: (3,) principal moments over ``m_link h^2``.
        axes_xyzw: (4,) principal axes in canonical axes.
        torque_per_mass_height: Max torque over ``M h``.
        R_canon_link: (3, 3) the link's rest orientation in canonical axes (:func:`canonical_rotations`).
        total_mass_kg: Character mass, kg.
        height_m: Character skeleton height, m.

    Returns:
        The link's mass, centre of mass, principal moments and axes (joint frame) and max torque.
    """
    from scipy.spatial.transform import Rotation

    A_link = R_canon_link.T @ Rotation.from_quat(np.asarray(axes_xyzw, dtype=float)).as_matrix()
    return ScaledMass(
        mass_kg=float(mass_kg),
        com_m=R_canon_link.T @ np.asarray(com_per_height, dtype=float) * height_m,
        moments_kgm2=np.asarray(inertia_per_mass_height2, dtype=float) * mass_kg * height_m**2,
        principal_axes_xyzw=Rotation.from_matrix(A_link).as_quat(),
        max_torque_nm=float(torque_per_mass_height * total_mass_kg * height_m),
    )
