"""``modan collide``: interference checking of a character's motion (paper function 4).

Reports, per frame, every link pair and link-environment pair closer than
the threshold (stage units on the command line, SI inside), and with
``--layer`` writes the contacts as ``modan:`` time samples on
``<SkelRoot>/Contacts`` in that layer.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from modan_usd.cli.common import add_json, emit, message, positive_float
from modan_usd.errors import InputError

MAX_TEXT_FRAMES = 200


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``collide`` subcommand."""
    p = sub.add_parser("collide", help="report contacts per frame and optionally write them as time samples",
                       description="Find every link pair and link-environment pair closer than a threshold in "
                                   "every frame (GJK on convex hulls, BVH for triangle meshes).")
    p.add_argument("stage", metavar="STAGE", help="USD file with a UsdSkel character")
    p.add_argument("--prim", default=None, help="SkelRoot path (default: the first)")
    p.add_argument("--env", action="append", default=[], metavar="PRIMPATH",
                   help="a Mesh prim, or a prim holding Mesh prims, to check against (repeatable)")
    p.add_argument("--threshold", type=positive_float, default=None, metavar="D",
                   help="report pairs closer than D stage units (default: 1 cm)")
    p.add_argument("--frames", default=None, metavar="A:B",
                   help="every integer time code from A to B (default: the animation's time samples)")
    p.add_argument("--ignore", action="append", default=[], metavar="LINK:LINK",
                   help="a link pair never checked (repeatable; adds to the stage's FilteredPairsAPI pairs)")
    p.add_argument("--no-ground", action="store_true", help="do not check the ground plane")
    p.add_argument("--no-self", action="store_true", help="do not check links against each other")
    p.add_argument("--closest-only", action="store_true",
                   help="report only the closest place of each triangle-mesh pair (faster)")
    p.add_argument("--layer", default=None, metavar="PATH", help="write contact events into this layer")
    add_json(p)
    p.set_defaults(func=run)


def parse_frames(text: str, first: float | None = None, last: float | None = None) -> np.ndarray:
    """``"A:B"`` as the integer time codes A..B (inclusive), inside the stage's ``first..last`` when given.

    Raises:
        InputError: For anything else (before any array of that size is made).
    """
    a, sep, b = text.partition(":")
    try:
        lo, hi = float(a), float(b)
    except ValueError:
        raise InputError(f"--frames '{text}' must be A:B with two time codes") from None
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise InputError(f"--frames '{text}' must be A:B with finite A <= B")
    if first is not None and last is not None and (lo < first - 1e-9 or hi > last + 1e-9):
        raise InputError(f"--frames '{text}' is outside the stage's time codes {first:g}:{last:g}")
    times = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=float)
    if times.size == 0:
        raise InputError(f"--frames '{text}' holds no integer time code")
    return times


def _scene(stage: Any, character: Any, kin: Any, args: argparse.Namespace) -> tuple[Any, str]:
    from modan_usd.solvers.collision.link_geometry import link_shapes, segment_geometry
    from modan_usd.solvers.collision.pairs import parse_pair
    from modan_usd.solvers.collision.scene import build_scene, environment_body
    from modan_usd.usd.collision_io import read_environment, read_filtered_pairs, read_link_geometry, rigid_mesh_links

    geometry, used = read_link_geometry(stage, character, args.prim)
    source = f"{len(used)} bound meshes"
    if all(g is None for g in geometry):
        geometry, source = segment_geometry(character), "segment capsules (no meshes bound to the skeleton)"
    shapes = link_shapes(character, geometry)
    environment = [environment_body(m.path, m.points_m, m.faces, m.approximation)
                   for m in read_environment(stage, args.env)]
    ignore = [parse_pair(text) for text in args.ignore]
    ignore += read_filtered_pairs(stage, character, rigid_mesh_links(stage, character, geometry), args.prim)
    scene = build_scene(kin, shapes, environment=environment, ground=not args.no_ground,
                        self_collision=not args.no_self, ignore=ignore)
    return scene, source


def run(args: argparse.Namespace) -> int:
    """Query the contacts and report them."""
    from tqdm import tqdm

    from modan_usd.character.pinocchio_model import build_model
    from modan_usd.solvers.collision.query import QueryOptions, query_motion
    from modan_usd.usd.character_reader import read_character
    from modan_usd.usd.collision_io import write_contacts
    from modan_usd.usd.motion_io import read_motion, sample_times
    from modan_usd.usd.stage_io import open_edit_stage, open_stage, save_edit_layer
    from modan_usd.usd.stage_summary import stage_facts

    stage = open_edit_stage(args.stage, args.layer) if args.layer else open_stage(args.stage)
    facts = stage_facts(stage, args.prim)
    mpu = float(facts["meters_per_unit"])
    character = read_character(stage, args.prim, require_links=False)
    kin = build_model(character)
    times = None
    if args.frames:  # the stage's time code range, widened to the animation's samples
        samples = sample_times(stage, args.prim)
        first = min([float(facts["start_time_code"]), *samples[:1]])
        last = max([float(facts["end_time_code"]), *samples[-1:]])
        times = parse_frames(args.frames, first, last)
    try:
        times, Q = read_motion(stage, kin, times, args.prim)
    except ValueError as exc:  # scipy refuses NaN rotations
        raise InputError(f"the animation of '{args.stage}' has non-finite transforms ({exc})") from None
    scene, source = _scene(stage, character, kin, args)
    threshold = args.threshold if args.threshold is not None else 0.01 / mpu
    options = QueryOptions(places="closest" if args.closest_only else "all")
    with tqdm(total=len(times), unit="frame", desc="collide", disable=len(times) < 500, leave=False) as bar:
        contacts, report = query_motion(scene, Q, threshold * mpu, options=options, times=times,
                                        progress=lambda done, _total: bar.update(done - bar.n))
    layer = None
    if args.layer:
        write_contacts(stage, facts["skel_root"], times, contacts, threshold * mpu)
        layer = str(save_edit_layer(stage, args.layer, args.stage))
    payload, text = _summary(args, facts, scene, source, times, contacts, report, threshold, mpu, layer)
    emit(args, payload, text)
    return 0


def _summary(args: argparse.Namespace, facts: dict[str, Any], scene: Any, source: str, times: np.ndarray,
             contacts: Any, report: Any, threshold: float, mpu: float,
             layer: str | None) -> tuple[dict[str, Any], str]:
    counts = contacts.count_per_frame()
    names = contacts.pair_names()
    pair_frames: dict[str, int] = {}
    for name in sorted(set(names)):
        rows = np.array([n == name for n in names])
        pair_frames[name] = int(np.unique(contacts.frame[rows]).size)
    frames = [{"time": float(t), "count": int(counts[f]), "contacts": contacts.records(f, scale=mpu)}
              for f, t in enumerate(times) if counts[f]]
    min_d = float(contacts.distance.min()) / mpu if len(contacts) else None
    payload = {
        "stage": str(args.stage), "skel_root": facts["skel_root"], "meters_per_unit": mpu,
        "threshold": threshold, "geometry": source, "environment": [e.name for e in scene.environment],
        "ground": scene.ground is not None, "self_pairs": int(len(scene.self_pairs)),
        "ignored": [f"{a}|{b}" for a, b in scene.ignored], "frames": int(len(times)),
        "frames_with_contacts": int((counts > 0).sum()), "contacts": int(len(contacts)),
        "min_distance": min_d, "pairs": pair_frames, "per_frame": frames, "layer": layer,
        "seconds": report.seconds, "truncated_pairs": report.truncated_pairs,
    }
    if report.truncated_pairs:
        message(f"collide: {report.truncated_pairs} mesh pairs hit the contact cap; some places may be missing")
    unit = "m" if mpu == 1.0 else f"units of {mpu:g} m"
    lines = [f"{facts['skel_root']}: {len(times)} frames, threshold {threshold:g} ({unit}), geometry: {source}",
             f"  {payload['frames_with_contacts']} frames with contacts, {len(contacts)} contact points, "
             f"{len(pair_frames)} pairs" + (f", closest {min_d:.4g}" if min_d is not None else "")]
    for entry in frames[:MAX_TEXT_FRAMES]:
        pairs = sorted({f"{c['a']}|{c['b']}" for c in entry["contacts"]})
        closest = min(c["distance"] for c in entry["contacts"])
        lines.append(f"  t={entry['time']:g}: {entry['count']} points, closest {closest:.4g}: {', '.join(pairs)}")
    if len(frames) > MAX_TEXT_FRAMES:
        lines.append(f"  ... {len(frames) - MAX_TEXT_FRAMES} more frames (use --json for all)")
    if layer:
        lines.append(f"  contacts written to {layer} at {facts['skel_root']}/Contacts")
    return payload, "\n".join(lines)
