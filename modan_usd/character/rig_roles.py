"""Guess the anatomical role of every joint of a rig from its names and its rest pose.

Names come first (:func:`~modan_usd.character.roles.role_of` knows HumanIK,
Mixamo, snake_case and CMU spellings). Joints whose names say nothing
(CesiumMan's ``Skeleton_arm_joint_L__4_``) get a role from the topology of the
joint tree and the rest pose, by this heuristic (``docs/presets.md``):

1. The pelvis is the first joint, walking down from the root through
   single-child joints, that has two or more children (in a pure chain, the
   root).
2. Of the pelvis's children, the two whose subtrees reach lowest below the
   pelvis are the legs; the one whose subtree reaches highest is the spine.
3. The spine is followed up through the child that reaches highest; the
   first joint on it with two lateral side branches is the shoulder junction.
   Spine joints up to and including it become ``spine_lower``,
   ``spine_upper``, ``chest`` (a single one: ``spine_lower``); the next two
   above are ``neck`` and ``head``. The two side branches are the arms.
4. A limb is followed while each joint has one child (the first joint with
   several children, a hand with fingers, ends it). Arms: a first segment
   shorter than 0.8 of the next is a clavicle, then ``upper_arm``, ``forearm``,
   ``hand``. Legs: a first segment shorter than 0.4 of the next is skipped
   (a CMU-style hip joint), then ``thigh``, ``shin``, ``foot``, ``toe``.
5. The sides of a pair of limbs come from ``L``/``Left``/``R``/``Right``
   tokens in their joint names when these give the two limbs opposite sides;
   else from geometry: the limb lying farther along "left" = up x forward
   (relative to the pelvis) is the left one, where forward points from the
   ankles to the toes (default +Z for a Y-up and -Y for a Z-up stage).
6. A name role wins over a topology role; a role is given once (the first
   joint in tree order keeps it); every other joint keeps ``""``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from modan_usd.character.roles import role_of

ARM_ROLES = ("upper_arm", "forearm", "hand")
LEG_ROLES = ("thigh", "shin", "foot", "toe")
SPINE_ROLES = ("spine_lower", "spine_upper", "chest")
HEAD_ROLES = ("neck", "head")


@dataclass(frozen=True)
class RoleGuess:
    """The role found for one joint and where it came from.

    Attributes:
        role: A role such as ``"thigh_l"``, or ``""`` when none fits.
        source: ``"name"``, ``"topology"`` or ``""``.
    """

    role: str
    source: str


class _Tree:
    """Children, subtree extents and positions of a joint tree (root first)."""

    def __init__(self, parents: np.ndarray, positions_m: np.ndarray, up: np.ndarray) -> None:
        self.parents = np.asarray(parents, dtype=int)
        self.p = np.asarray(positions_m, dtype=float)
        self.up = up / np.linalg.norm(up)
        n = len(self.parents)
        self.children: list[list[int]] = [[] for _ in range(n)]
        for i, parent in enumerate(self.parents):
            if parent >= 0:
                self.children[parent].append(i)
        self.height = self.p @ self.up
        self.low = self.height.copy()
        self.high = self.height.copy()
        self.size = np.ones(n, dtype=int)
        for i in range(n - 1, 0, -1):  # a parent precedes its children
            parent = self.parents[i]
            self.low[parent] = min(self.low[parent], self.low[i])
            self.high[parent] = max(self.high[parent], self.high[i])
            self.size[parent] += self.size[i]

    def chain(self, start: int) -> list[int]:
        """``start`` and its single-child descendants, up to the first joint with none or several children."""
        out = [start]
        while len(self.children[out[-1]]) == 1:
            out.append(self.children[out[-1]][0])
        return out

    def length(self, a: int, b: int) -> float:
        """Distance between two joints, m."""
        return float(np.linalg.norm(self.p[b] - self.p[a]))


def _name_side(names: list[str]) -> str:
    """``"l"``/``"r"`` when the names' side tokens agree, else ``""``."""
    sides = set()
    for name in names:
        spaced = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name.rsplit(":", 1)[-1])
        tokens = {t.lower() for t in re.split(r"[^A-Za-z]+", spaced) if t}
        sides |= {"l"} if tokens & {"l", "left"} else set()
        sides |= {"r"} if tokens & {"r", "right"} else set()
    return sides.pop() if len(sides) == 1 else ""


def _forward(tree: _Tree, legs: list[list[int]], default: np.ndarray) -> np.ndarray:
    """Horizontal direction from the ankles to the toes, or ``default``."""
    steps = [tree.p[leg[-1]] - tree.p[leg[-2]] for leg in legs if len(leg) >= 4]
    if steps:
        f = np.mean(steps, axis=0)
        f -= (f @ tree.up) * tree.up
        if np.linalg.norm(f) > 1e-6:
            return f / np.linalg.norm(f)
    return default


def _limb(tree: _Tree, start: int, roles: tuple[str, ...], lead: str, short: float) -> list[tuple[int, str]]:
    """Roles along a limb chain; a short first segment becomes ``lead`` (``""`` to skip it)."""
    joints = tree.chain(start)
    out: list[tuple[int, str]] = []
    if len(joints) >= 3 and tree.length(joints[0], joints[1]) < short * tree.length(joints[1], joints[2]):
        out.append((joints[0], lead))
        joints = joints[1:]
    out += list(zip(joints, roles, strict=False))
    return out


def _spine(tree: _Tree, start: int) -> tuple[list[int], list[int], list[int]]:
    """Spine joints up to the shoulder junction, the joints above it, and the junction's arm branches."""
    spine: list[int] = []
    node = start
    while True:
        spine.append(node)
        kids = tree.children[node]
        if not kids:
            return spine, [], []
        top = max(kids, key=lambda k: (tree.high[k], tree.size[k]))
        sides = [k for k in kids if k != top]
        if len(sides) >= 2:
            reach = [tree.p[tree.chain(k)[-1]] - tree.p[node] for k in sides]
            lateral = [np.linalg.norm(d - (d @ tree.up) * tree.up) for d in reach]
            arms = [sides[i] for i in np.argsort(lateral)[-2:]]
            return spine, tree.chain(top), arms
        node = top


def topology_roles(parents: np.ndarray, positions_m: np.ndarray, up: np.ndarray,
                   names: list[str]) -> list[str]:
    """Roles from the joint tree and the rest pose alone (steps 1-5 of the module doc).

    Args:
        parents: (n,) parent index per joint, -1 for the root; parents first.
        positions_m: (n, 3) rest joint positions in the world, m.
        up: World up vector.
        names: Joint names (only their side tokens are used).

    Returns:
        One role per joint, ``""`` where the heuristic finds none.
    """
    tree = _Tree(parents, positions_m, up)
    roles = [""] * len(tree.parents)
    pelvis = tree.chain(0)[-1] if len(tree.children[tree.chain(0)[-1]]) >= 2 else 0
    roles[pelvis] = "pelvis"
    kids = tree.children[pelvis]
    if not kids:
        return roles
    below = [k for k in kids if tree.low[k] < tree.height[pelvis]]
    leg_starts = sorted(below, key=lambda k: tree.low[k])[:2] if len(below) >= 2 else []
    others = [k for k in kids if k not in leg_starts]
    limbs: list[tuple[list[tuple[int, str]], list[int]]] = []
    if others:
        spine, head, arms = _spine(tree, max(others, key=lambda k: (tree.high[k], tree.size[k])))
        if len(spine) > len(SPINE_ROLES):
            spine = spine[:2] + spine[-1:]
        for joint, role in zip(spine, SPINE_ROLES, strict=False):
            roles[joint] = role
        for joint, role in zip(head, HEAD_ROLES, strict=False):
            roles[joint] = role
        limbs += [(_limb(tree, a, ARM_ROLES, "clavicle", 0.8), tree.chain(a)) for a in arms]
    legs = [(_limb(tree, s, LEG_ROLES, "", 0.4), tree.chain(s)) for s in leg_starts]
    limbs += legs
    default = np.array([0.0, -1.0, 0.0]) if abs(tree.up[2]) > 0.9 else np.array([0.0, 0.0, 1.0])
    left = np.cross(tree.up, _forward(tree, [chain for _, chain in legs], default))
    sides = [_name_side([names[j] for j in chain]) for _, chain in limbs]
    for i in range(0, len(limbs), 2):  # limbs come in pairs: two arms, two legs
        if {sides[i], sides[i + 1]} != {"l", "r"}:
            offsets = [float((tree.p[chain].mean(axis=0) - tree.p[pelvis]) @ left) for _, chain in limbs[i:i + 2]]
            sides[i], sides[i + 1] = ("l", "r") if offsets[0] >= offsets[1] else ("r", "l")
    for (assigned, _), side in zip(limbs, sides, strict=True):
        for joint, role in assigned:
            roles[joint] = f"{role}_{side}" if role else ""
    return roles


def guess_roles(names: list[str], parents: np.ndarray, positions_m: np.ndarray, up: np.ndarray) -> list[RoleGuess]:
    """Roles of a rig's joints: from names where they tell, else from topology (see module doc).

    Args:
        names: Joint names (last component of each joint path).
        parents: (n,) parent index per joint, -1 for the root; parents first.
        positions_m: (n, 3) rest joint positions in the world, m.
        up: World up vector.

    Returns:
        One :class:`RoleGuess` per joint; each non-empty role occurs once.
    """
    guesses = [RoleGuess("", "")] * len(names)
    taken: set[str] = set()
    for i, role in enumerate(role_of(name) for name in names):
        if role and role not in taken:
            taken.add(role)
            guesses[i] = RoleGuess(role, "name")
    for i, role in enumerate(topology_roles(parents, positions_m, up, names)):
        if role and role not in taken and not guesses[i].role:
            taken.add(role)
            guesses[i] = RoleGuess(role, "topology")
    return guesses
