"""Contact sets: every point under the threshold, for many frames, as flat arrays (SI units).

One row per contact point. Body A is always a link; body B is another link,
the ground or an environment body. ``normal`` is the unit vector from A
towards B at the contact (coal's convention): moving A by
``-normal * depth`` separates a penetrating pair. ``distance`` is signed:
positive clearance, negative penetration (``depth = -distance``). Rows are
sorted by frame, then by pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _frozen(a: np.ndarray, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(a, dtype=dtype).reshape(shape)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ContactSet:
    """Contacts of ``n_frames`` frames.

    Attributes:
        body_names: Names indexed by ``body_a`` / ``body_b`` (links, then
            ``ground``, then environment prim paths).
        n_frames: Number of frames queried.
        frame: (K,) frame index of each contact.
        body_a: (K,) link index (into ``body_names``).
        body_b: (K,) other body index.
        point_a: (K, 3) contact point on A, world, m.
        point_b: (K, 3) contact point on B, world, m.
        normal: (K, 3) unit normal from A towards B.
        distance: (K,) signed distance, m (negative: penetration).
        place: (K,) index of the touching place within its (frame, pair):
            several rows of one place are the support points of a flat contact.
    """

    body_names: tuple[str, ...]
    n_frames: int
    frame: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    body_a: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    body_b: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    point_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    point_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    place: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        k = len(np.asarray(self.frame).reshape(-1))
        for name, dtype, shape in (("frame", np.int64, (k,)), ("body_a", np.int64, (k,)), ("body_b", np.int64, (k,)),
                                   ("point_a", float, (k, 3)), ("point_b", float, (k, 3)),
                                   ("normal", float, (k, 3)), ("distance", float, (k,)),
                                   ("place", np.int64, (k,))):
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype, shape))
        object.__setattr__(self, "body_names", tuple(self.body_names))

    def __len__(self) -> int:
        return int(self.frame.size)

    @property
    def depth(self) -> np.ndarray:
        """(K,) penetration depth, m (``-distance``; negative values are clearances)."""
        return -self.distance

    def select(self, mask: np.ndarray) -> ContactSet:
        """The rows where ``mask`` is true (or at the given indices)."""
        return ContactSet(self.body_names, self.n_frames, self.frame[mask], self.body_a[mask], self.body_b[mask],
                          self.point_a[mask], self.point_b[mask], self.normal[mask], self.distance[mask],
                          self.place[mask])

    def at_frame(self, f: int) -> ContactSet:
        """The contacts of frame ``f``."""
        lo, hi = np.searchsorted(self.frame, [f, f + 1])
        return self.select(slice(int(lo), int(hi)))

    def count_per_frame(self) -> np.ndarray:
        """(n_frames,) number of contact points per frame."""
        return np.bincount(self.frame, minlength=self.n_frames)

    def pair_names(self) -> list[str]:
        """Per row, ``"A|B"`` with the two body names."""
        return [f"{self.body_names[a]}|{self.body_names[b]}" for a, b in zip(self.body_a, self.body_b, strict=True)]

    def pairs_at(self, f: int) -> set[tuple[str, str]]:
        """The distinct (A, B) body-name pairs in contact at frame ``f``."""
        sub = self.at_frame(f)
        return {(self.body_names[a], self.body_names[b]) for a, b in zip(sub.body_a, sub.body_b, strict=True)}

    def min_distance_per_frame(self) -> np.ndarray:
        """(n_frames,) smallest signed distance per frame (inf where there is no contact)."""
        out = np.full(self.n_frames, np.inf)
        np.minimum.at(out, self.frame, self.distance)
        return out

    def records(self, f: int, *, scale: float = 1.0) -> list[dict[str, Any]]:
        """Plain dictionaries for frame ``f`` (lengths divided by ``scale``, e.g. metres per stage unit)."""
        sub = self.at_frame(f)
        return [{"a": self.body_names[a], "b": self.body_names[b], "place": int(k), "distance": float(d) / scale,
                 "point_a": (pa / scale).tolist(), "point_b": (pb / scale).tolist(), "normal": n.tolist()}
                for a, b, k, d, pa, pb, n in zip(sub.body_a, sub.body_b, sub.place, sub.distance, sub.point_a,
                                                 sub.point_b, sub.normal, strict=True)]


def concatenate(body_names: Sequence[str], n_frames: int, parts: Sequence[dict[str, np.ndarray]]) -> ContactSet:
    """Build a sorted :class:`ContactSet` from dictionaries of equal-length arrays.

    Args:
        body_names: Names of all bodies.
        n_frames: Number of frames.
        parts: Each with keys ``frame, body_a, body_b, point_a, point_b, normal, distance, place``.
    """
    parts = [p for p in parts if len(p["frame"])]
    if not parts:
        return ContactSet(tuple(body_names), n_frames)
    cat = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]}
    nb, places = len(body_names), int(cat["place"].max(initial=0)) + 1
    key = ((cat["frame"] * nb + cat["body_a"]) * nb + cat["body_b"]) * places + cat["place"]
    if key.size > 1 and (np.diff(key) < 0).any():
        order = np.argsort(key, kind="stable")
        cat = {k: v[order] for k, v in cat.items()}
    return ContactSet(tuple(body_names), n_frames, **cat)
