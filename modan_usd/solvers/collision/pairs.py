"""Which link pairs are checked: all pairs not adjacent in the tree, minus an editable ignore list.

Pairs joined by a joint always touch and are never checked. The ignore list
holds pairs named by the user (``--ignore A:B``, UsdPhysics
``FilteredPairsAPI`` on the stage) and, by default, the pairs whose shapes
already touch in the rest pose (shoulder blades against the neck, say): the
same rule as a robot's "default" collision filter. Both are plain sets of
link-name pairs the caller can edit.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from modan_usd.character.model import Character
from modan_usd.errors import InputError, unknown_name
from modan_usd.solvers.collision.shapes import CollisionShape


def adjacent_pairs(character: Character) -> set[tuple[int, int]]:
    """Index pairs (low, high) of links joined by a joint."""
    return {(min(i, link.parent), max(i, link.parent)) for i, link in enumerate(character.links) if link.parent >= 0}


def parse_pair(text: str) -> tuple[str, str]:
    """``"LinkA:LinkB"`` (or ``LinkA,LinkB``) as a pair of names.

    Raises:
        InputError: When the text is not two names.
    """
    for sep in (":", ",", "|"):
        if sep in text:
            a, _, b = text.partition(sep)
            if a.strip() and b.strip():
                return a.strip(), b.strip()
    raise InputError(f"pair '{text}' must be two link names as A:B")


def pair_indices(character: Character, pairs: Iterable[tuple[str, str]]) -> set[tuple[int, int]]:
    """Index pairs (low, high) of named link pairs.

    Raises:
        InputError: For a name that is not a link (the message lists the links).
    """
    out = set()
    for a, b in pairs:
        i, j = character.index(a), character.index(b)
        if i == j:
            raise InputError(f"pair '{a}:{b}' names the same link twice")
        out.add((min(i, j), max(i, j)))
    return out


def candidate_pairs(character: Character, shapes: Sequence[CollisionShape | None],
                    ignore: Iterable[tuple[str, str]] = ()) -> np.ndarray:
    """All link pairs with shapes that are neither adjacent nor ignored.

    Returns:
        (P, 2) index pairs, low index first, sorted.
    """
    skip = adjacent_pairs(character) | pair_indices(character, ignore)
    n = len(character.links)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)
             if shapes[i] is not None and shapes[j] is not None and (i, j) not in skip]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def names_of(character: Character, pairs: Iterable[tuple[int, int]]) -> list[tuple[str, str]]:
    """Link-name pairs of index pairs."""
    return [(character.links[i].name, character.links[j].name) for i, j in pairs]


def check_link_names(character: Character, names: Iterable[str]) -> None:
    """Refuse unknown link names (the message lists the links)."""
    for name in names:
        if name not in character.link_names:
            raise unknown_name("link", name, character.link_names)
