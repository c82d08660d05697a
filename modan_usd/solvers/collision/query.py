"""Interference queries over frames: every link pair and link-environment pair under a threshold.

Per chunk of frames: link placements for all frames (numpy), the ground for
all frames (vertex heights), world boxes for all frames and the pairs whose
grown boxes overlap (numpy), then coal's narrow phase on those candidates
only. Work grows linearly with the number of frames; memory is bounded by the
chunk size.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from modan_usd.errors import InputError
from modan_usd.solvers.collision.broadphase import box_arrays, pair_candidates, static_candidates, world_boxes
from modan_usd.solvers.collision.contacts import ContactSet, concatenate
from modan_usd.solvers.collision.ground import ground_contacts
from modan_usd.solvers.collision.kinematics import batch_link_frames, check_configurations
from modan_usd.solvers.collision.narrowphase import NarrowPhase, transform
from modan_usd.solvers.collision.scene import CollisionScene

PLACES = ("all", "closest")


@dataclass(frozen=True)
class QueryOptions:
    """Options of a query.

    Attributes:
        places: ``"all"``: every touching place of a pair involving a triangle
            mesh; ``"closest"``: only its closest place (one coal distance call).
        patch_tolerance_m: Height band that still counts as support on a flat contact, m.
        max_points_per_pair: Most support points per (frame, link) on the ground.
        max_triangle_contacts: Most triangle contacts coal returns per mesh pair.
        chunk_frames: Frames processed together (bounds memory).
    """

    places: str = "all"
    patch_tolerance_m: float = 1e-3
    max_points_per_pair: int = 16
    max_triangle_contacts: int = 4096
    chunk_frames: int = 1024


@dataclass(frozen=True)
class QueryReport:
    """How a query went.

    Attributes:
        n_frames: Frames queried.
        n_contacts: Contact points found.
        narrow_calls: Pairs handed to coal's narrow phase (after the broad phase).
        truncated_pairs: Mesh pairs that hit ``max_triangle_contacts``.
        seconds: Wall time, s.
    """

    n_frames: int
    n_contacts: int
    narrow_calls: int
    truncated_pairs: int
    seconds: float


def check_threshold(threshold_m: float) -> float:
    """A finite threshold > 0 (m).

    Raises:
        InputError: Otherwise.
    """
    value = float(threshold_m)
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"threshold {threshold_m} must be a finite distance > 0")
    return value


@lru_cache(maxsize=32)
def _boxes(scene: CollisionScene) -> tuple[np.ndarray, ...]:
    centers, axes, half, present = box_arrays(scene.link_shapes)
    env = [e.world_box() for e in scene.environment]
    lo = np.array([b[0] for b in env]).reshape(-1, 3)
    hi = np.array([b[1] for b in env]).reshape(-1, 3)
    return centers, axes, half, present, lo, hi


def _rows(frames: list[int], a: list[int], b: list[int], rows: list[tuple]) -> dict[str, np.ndarray]:
    return {"frame": np.array(frames, dtype=np.int64), "body_a": np.array(a, dtype=np.int64),
            "body_b": np.array(b, dtype=np.int64), "point_a": np.array([r[0] for r in rows]).reshape(-1, 3),
            "point_b": np.array([r[1] for r in rows]).reshape(-1, 3),
            "normal": np.array([r[2] for r in rows]).reshape(-1, 3),
            "distance": np.array([r[3] for r in rows], dtype=float),
            "place": np.array([r[4] for r in rows], dtype=np.int64)}


def query_frames(scene: CollisionScene, R: np.ndarray, p: np.ndarray, threshold_m: float,
                 options: QueryOptions = QueryOptions(), *, frame_offset: int = 0,
                 narrow: NarrowPhase | None = None) -> list[dict[str, np.ndarray]]:
    """Contact rows of frames given by link placements.

    Args:
        scene: The scene.
        R: (F, n, 3, 3) link rotations.
        p: (F, n, 3) link positions, m.
        threshold_m: Report what is closer than this, m.
        options: Query options.
        frame_offset: Added to frame indices (for chunks).
        narrow: Narrow-phase workspace to reuse.

    Returns:
        Row dictionaries for :func:`~modan_usd.solvers.collision.contacts.concatenate`.
    """
    narrow = narrow or NarrowPhase(threshold_m, options.places, options.max_triangle_contacts)
    out = []
    if scene.ground is not None:
        for rows in ground_contacts(scene.link_shapes, R, p, scene.ground, threshold_m, scene.ground_index,
                                    patch_tolerance_m=options.patch_tolerance_m,
                                    max_points=options.max_points_per_pair):
            rows["frame"] = rows["frame"] + frame_offset
            out.append(rows)
    if len(scene.self_pairs) == 0 and not scene.environment:
        return out
    centers, axes, half, present, lo, hi = _boxes(scene)
    center, extent, world_axes = world_boxes(centers, axes, half, R, p)
    transforms: dict[tuple[int, int], object] = {}

    def T(f: int, i: int) -> object:
        key = (f, i)
        if key not in transforms:
            transforms[key] = transform(R[f, i], p[f, i])
        return transforms[key]

    frames, body_a, body_b, rows = [], [], [], []
    shapes = scene.link_shapes
    for f, k in pair_candidates(center, extent, scene.self_pairs, threshold_m, (center, world_axes, half)).tolist():
        i, j = scene.self_pairs[k]
        for row in narrow.pair(shapes[i], T(f, i), shapes[j], T(f, j)):
            frames.append(f + frame_offset), body_a.append(int(i)), body_b.append(int(j)), rows.append(row)
    if scene.environment:
        env_T = [transform(e.T_world_body[:3, :3], e.T_world_body[:3, 3]) for e in scene.environment]
        for f, i, e in static_candidates(center, extent, lo, hi, threshold_m).tolist():
            if not present[i]:
                continue
            body = scene.environment[e]
            for row in narrow.pair(shapes[i], T(f, i), body.shape, env_T[e]):
                frames.append(f + frame_offset), body_a.append(i), body_b.append(scene.ground_index + 1 + e)
                rows.append(row)
    out.append(_rows(frames, body_a, body_b, rows))
    return out


def check_options(options: QueryOptions) -> None:
    """Refuse an unknown ``places`` and counts or tolerances out of range (one line each).

    Raises:
        InputError: Naming the option and its valid range.
    """
    if options.places not in PLACES:
        raise InputError(f"places '{options.places}' is not an option; valid: {', '.join(PLACES)}")
    if not (np.isfinite(options.patch_tolerance_m) and options.patch_tolerance_m >= 0.0):
        raise InputError(f"patch_tolerance_m {options.patch_tolerance_m:g} must be a finite number >= 0")
    for name in ("max_points_per_pair", "max_triangle_contacts", "chunk_frames"):
        if int(getattr(options, name)) < 1:
            raise InputError(f"{name} {getattr(options, name)} must be >= 1")


def query_motion(scene: CollisionScene, Q: np.ndarray, threshold_m: float, *,
                 options: QueryOptions = QueryOptions(), times: np.ndarray | None = None,
                 progress: Callable[[int, int], None] | None = None) -> tuple[ContactSet, QueryReport]:
    """Every contact under the threshold in every frame of a motion.

    Args:
        scene: The scene.
        Q: (F, nq) configurations (or one (nq,)).
        threshold_m: Report pairs closer than this, m (> 0).
        options: Query options.
        times: (F,) time codes, only for error messages.
        progress: Called with (frames done, frames total) after each chunk.

    Returns:
        The contact set and a report.

    Raises:
        InputError: For a threshold <= 0, non-finite configurations or unknown options.
    """
    start = time.perf_counter()
    threshold_m = check_threshold(threshold_m)
    check_options(options)
    Q = check_configurations(scene.kin, Q, times)
    narrow = NarrowPhase(threshold_m, options.places, options.max_triangle_contacts)
    parts: list[dict[str, np.ndarray]] = []
    F = Q.shape[0]
    for s in range(0, F, options.chunk_frames):
        R, p = batch_link_frames(scene.kin, Q[s:s + options.chunk_frames])
        parts += query_frames(scene, R, p, threshold_m, options, frame_offset=s, narrow=narrow)
        if progress is not None:
            progress(min(s + options.chunk_frames, F), F)
    contacts = concatenate(scene.body_names, F, parts)
    report = QueryReport(F, len(contacts), narrow.calls, narrow.truncated, time.perf_counter() - start)
    return contacts, report


def query_placements(scene: CollisionScene, T_world_link: np.ndarray, threshold_m: float, *,
                     options: QueryOptions = QueryOptions()) -> ContactSet:
    """Contacts of frames given directly as link placements.

    Args:
        scene: The scene.
        T_world_link: (F, n, 4, 4) or (n, 4, 4) link transforms, m.
        threshold_m: Report pairs closer than this, m.
        options: Query options.

    Returns:
        The contact set.
    """
    threshold_m = check_threshold(threshold_m)
    check_options(options)
    T = np.asarray(T_world_link, dtype=float)
    T = T[None] if T.ndim == 3 else T
    if not np.isfinite(T).all():
        raise InputError("link placements contain non-finite values (a NaN or infinite transform)")
    parts = query_frames(scene, T[..., :3, :3], T[..., :3, 3], threshold_m, options)
    return concatenate(scene.body_names, T.shape[0], parts)


def contacts_at(scene: CollisionScene, q: np.ndarray, threshold_m: float,
                options: QueryOptions = QueryOptions()) -> ContactSet:
    """Contacts of one configuration, without input checks (for solvers that query in a loop).

    Args:
        scene: The scene.
        q: (nq,) configuration.
        threshold_m: Report what is closer than this, m.
        options: Query options.

    Returns:
        The contact set of that single frame.
    """
    R, p = batch_link_frames(scene.kin, q)
    return concatenate(scene.body_names, 1, query_frames(scene, R, p, threshold_m, options))
