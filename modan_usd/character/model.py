"""The in-memory character: an immutable description of links, joints and attributes.

Frames and units (everything in memory is SI):

* World frame: the stage's world, in metres; ``up_axis`` says which axis is up
  and gravity points along minus that axis.
* Joint (link) frame: the UsdSkel joint's frame. ``T_parent_joint`` is the rest
  transform of a joint in its parent's joint frame, with translations in
  metres; for the root it is the rest transform in the world frame (it already
  includes the skeleton prim's world transform and the unit scale).
* A link's centre of mass and inertia are expressed in its joint frame.

Joint coordinates: the root is a free joint (translation + rotation of the
root joint frame relative to its rest placement); a spherical joint is a
rotation relative to its rest orientation; a revolute joint is an angle
about ``axis``; a fixed joint has none. Rotational limits of a spherical
joint bound the rotation-vector components (axis times angle, radians) in the
joint's rest frame; a revolute joint bounds its angle.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from modan_usd.errors import CharacterError, unknown_name

JointType = Literal["free", "spherical", "revolute", "fixed"]
JOINT_TYPES: tuple[str, ...] = ("free", "spherical", "revolute", "fixed")
ROTATIONAL_DOF: dict[str, int] = {"free": 3, "spherical": 3, "revolute": 1, "fixed": 0}
TOTAL_DOF: dict[str, int] = {"free": 6, "spherical": 3, "revolute": 1, "fixed": 0}
LIMIT_INSTANCES: dict[str, tuple[str, ...]] = {
    "free": (),
    "spherical": ("rotX", "rotY", "rotZ"),
    "revolute": ("angle",),
    "fixed": (),
}


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Link:
    """One link of the character and the joint that connects it to its parent.

    Attributes:
        name: The link's name: the last component of its UsdSkel joint path.
        joint_path: The UsdSkel joint path (e.g. ``"Hips/Spine"``).
        parent: Index of the parent link in ``Character.links``; -1 for the root.
        joint_type: ``free``, ``spherical``, ``revolute`` or ``fixed``.
        T_parent_joint: 4x4 rest transform of the joint frame in the parent
            joint frame (root: in the world frame), translation in m.
        axis: Unit rotation axis of a revolute joint, in the joint frame.
        mass_kg: Mass of the link in kg.
        com_m: Centre of mass in the joint frame, m.
        inertia_kgm2: 3x3 inertia tensor about the centre of mass, in the joint
            frame, kg m^2.
        limit_low_rad: Lower rotational limits, one per rotational DOF
            (spherical: rotX, rotY, rotZ; revolute: angle), rad.
        limit_high_rad: Upper rotational limits, rad.
        stiffness_weight: Joint-space weight (>= 0); larger moves less.
        importance: Weight of conditions placed on this link (>= 0).
        max_torque_nm: Maximum joint torque per rotational DOF, N m.
        role: Anatomical role (see :mod:`modan_usd.character.roles`).
    """

    name: str
    joint_path: str
    parent: int
    joint_type: str
    T_parent_joint: np.ndarray
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    mass_kg: float = 1.0
    com_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia_kgm2: np.ndarray = field(default_factory=lambda: np.eye(3) * 1e-3)
    limit_low_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit_high_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stiffness_weight: float = 1.0
    importance: float = 1.0
    max_torque_nm: float = 100.0
    role: str = ""

    def __post_init__(self) -> None:
        for name in ("T_parent_joint", "axis", "com_m", "inertia_kgm2", "limit_low_rad", "limit_high_rad"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def dof(self) -> int:
        """Degrees of freedom of this link's joint."""
        return TOTAL_DOF[self.joint_type]

    @property
    def limit_names(self) -> tuple[str, ...]:
        """Names of the limit instances (``rotX``... or ``angle``)."""
        return LIMIT_INSTANCES[self.joint_type]

    def with_(self, **changes: object) -> Link:
        """Return a copy with some fields replaced."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Environment:
    """Environment data of the paper's attribute editor.

    Attributes:
        gravity_mps2: Gravity magnitude along minus the up axis, m/s^2.
        static_friction: Static friction coefficient with the ground.
        dynamic_friction: Dynamic (kinetic) friction coefficient, <= static.
        relaxation: Relaxation coefficient k of the dynamics optimization, 0 < k < 1.
        epsilon: Convergence threshold on the sum of squared corrections.
        ground_height_m: Ground plane height along the up axis, m.
    """

    gravity_mps2: float = 9.80665
    static_friction: float = 0.8
    dynamic_friction: float = 0.6
    relaxation: float = 0.5
    epsilon: float = 1e-6
    ground_height_m: float = 0.0


@dataclass(frozen=True, eq=False)
class Character:
    """An immutable character description.

    Attributes:
        name: Character name (the SkelRoot prim name).
        links: Links in topological order (a parent precedes its children).
        environment: Gravity, friction and optimizer settings.
        preset: The preset the character came from, or ``""``.
        up_axis: ``"Y"`` or ``"Z"``: the world's up axis.
        meters_per_skel_unit: Scale from skeleton-space units to metres
            (stage metersPerUnit times any uniform prim scale).
        T_world_skel: 4x4 rigid transform of the skeleton space in the world,
            translation in m (from the composed prim transforms).
    """

    name: str
    links: tuple[Link, ...]
    environment: Environment = Environment()
    preset: str = ""
    up_axis: str = "Y"
    meters_per_skel_unit: float = 1.0
    T_world_skel: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "T_world_skel", _frozen(self.T_world_skel))
        names = [link.name for link in self.links]
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise CharacterError(f"duplicate link names: {', '.join(dupes)}")
        for index, link in enumerate(self.links):
            if link.joint_type not in JOINT_TYPES:
                raise CharacterError(
                    f"link '{link.name}' has joint type '{link.joint_type}'; valid: {', '.join(JOINT_TYPES)}"
                )
            if index == 0 and link.parent != -1:
                raise CharacterError(f"the first link '{link.name}' must be the root (parent -1)")
            if index > 0 and not 0 <= link.parent < index:
                raise CharacterError(f"link '{link.name}' must come after its parent (index {link.parent})")
            n_limits = len(link.limit_names)
            if link.limit_low_rad.shape != (n_limits,) or link.limit_high_rad.shape != (n_limits,):
                raise CharacterError(f"link '{link.name}' needs {n_limits} limits for a {link.joint_type} joint")

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of all links, in order."""
        return tuple(link.name for link in self.links)

    @property
    def dof(self) -> int:
        """Degrees of freedom, including the 6 of a free root."""
        return sum(link.dof for link in self.links)

    @property
    def total_mass_kg(self) -> float:
        """Sum of all link masses, kg."""
        return float(sum(link.mass_kg for link in self.links))

    @property
    def up_vector(self) -> np.ndarray:
        """Unit up vector of the world frame."""
        return np.array([0.0, 0.0, 1.0]) if self.up_axis == "Z" else np.array([0.0, 1.0, 0.0])

    def index(self, name: str) -> int:
        """Index of the link called ``name``.

        Raises:
            InputError: If there is no such link (the message lists the links).
        """
        try:
            return self.link_names.index(name)
        except ValueError:
            raise unknown_name("link", name, self.link_names) from None

    def link(self, name: str) -> Link:
        """The link called ``name`` (see :meth:`index`)."""
        return self.links[self.index(name)]

    def children(self, index: int) -> list[int]:
        """Indices of the links whose parent is ``index``."""
        return [i for i, link in enumerate(self.links) if link.parent == index]

    def with_links(self, links: list[Link] | tuple[Link, ...]) -> Character:
        """Return a copy with other links."""
        return replace(self, links=tuple(links))

    def with_(self, **changes: object) -> Character:
        """Return a copy with some fields replaced."""
        return replace(self, **changes)
