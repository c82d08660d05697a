"""Benchmark: interference checking against the bare library calls on the same pairs.

Rows (``name``; times are per frame, ``median_s``/``min_s``/``max_s`` over repeats, modan and bare runs
interleaved so that machine load hits both alike):

* ``modan-body``: the full-body contact set of the posed 54-DOF humanoid against the ground over a
  1000-frame clip (``query_motion``: batched kinematics, every support point under 1 cm).
* ``bare-body``: the same 21 link-ground pairs through ``pin.computeCollisions`` on a
  ``pin.GeometryModel`` holding the same ``coal.Convex`` hulls and a ``coal.Halfspace`` (one contact
  per pair, kinematics included), frame by frame.
* ``modan-body-self`` / ``bare-body-self``: the same with every non-adjacent link pair as well.
* ``modan-mesh``: a hand hull against the MakeHuman body mesh (26,756 triangles, ``none``
  approximation), 100 placements 2-9 mm off the skin, closest place per frame
  (``places="closest"``).
* ``bare-mesh``: ``coal.distance`` of the same hull and ``BVHModelOBBRSS`` at the same placements.
* ``modan-mesh-all`` / ``bare-mesh-all``: every touching place under 1.2 cm against
  ``coal.collide`` with that security margin (all triangles under the threshold), which is the bare
  call that finds them.
* Every bare request uses MODAN's GJK tolerance (1e-10 m, needed for 1e-6 relative accuracy).
* ``modan-clip-250`` / ``modan-clip-1000``: whole-clip time of the full query (ground and self pairs)
  for 250 and 1000 frames; ``scaling`` is their ratio (linear: 4).

Run: ``python tests/benchmarks/bench_collision.py [--repeats N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model
from modan_usd.solvers.collision.narrowphase import GJK_TOLERANCE_M, transform
from modan_usd.solvers.collision.query import QueryOptions, query_motion, query_placements
from modan_usd.solvers.collision.scene import build_scene, environment_body

THRESHOLD_M = 0.01
MESH_THRESHOLD_M = 0.012
BODY_MESH = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mesh" / "makehuman_body.obj"


def posed_clip(kin, frames: int, seed: int = 0) -> np.ndarray:
    """A standing, swaying clip: feet on the ground, every spherical joint turning smoothly up to ~20 deg."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 30.0
    Q = np.tile(kin.neutral(), (frames, 1))
    Q[:, 1] = 0.003 * np.sin(2 * np.pi * 0.5 * t)  # feet bob 3 mm about the ground
    for i, link in enumerate(kin.character.links):
        if link.joint_type != "spherical" or "Foot" in link.name:
            continue
        amp, freq, phase = rng.uniform(0.05, 0.35, 3), rng.uniform(0.2, 1.0, 3), rng.uniform(0, 2 * np.pi, 3)
        rotvec = amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
        iq = kin.idx_q[i]
        Q[:, iq:iq + 4] = Rotation.from_rotvec(rotvec).as_quat()
    return Q


def bare_geometry(scene, self_pairs: bool) -> tuple[pin.GeometryModel, pin.GeometryData]:
    """A ``pin.GeometryModel`` with the scene's hulls and ground and the same pairs."""
    kin = scene.kin
    model = pin.GeometryModel()
    for i, shape in enumerate(scene.link_shapes):
        frame = int(kin.frame_ids[i])
        model.addGeometryObject(pin.GeometryObject(kin.character.links[i].name, int(kin.joint_ids[i]), frame,
                                                   kin.model.frames[frame].placement, shape.geometry))
    ground = model.addGeometryObject(pin.GeometryObject("ground", 0, 0, pin.SE3.Identity(),
                                                        scene.ground.halfspace()))
    for i in range(len(scene.link_shapes)):
        model.addCollisionPair(pin.CollisionPair(i, ground))
    if self_pairs:
        for i, j in scene.self_pairs.tolist():
            model.addCollisionPair(pin.CollisionPair(i, j))
    data = pin.GeometryData(model)
    for request in data.collisionRequests:
        request.security_margin = THRESHOLD_M
        request.enable_contact = True
        request.gjk_tolerance = GJK_TOLERANCE_M
    return model, data


def _timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _row(name: str, samples: list[float], per: int, **extra: object) -> dict:
    values = [s / per for s in samples]
    return {"name": name, "median_s": statistics.median(values), "min_s": min(values), "max_s": max(values),
            "n": len(values), **extra}


def _pairwise(repeats: int, a: Callable[[], object], b: Callable[[], object]) -> tuple[list[float], list[float]]:
    a(), b()  # warm up
    ta, tb = [], []
    for _ in range(repeats):
        ta.append(_timed(a))
        tb.append(_timed(b))
    return ta, tb


def body_rows(repeats: int, frames: int = 1000) -> list[dict]:
    """modan-body, bare-body and the same with self pairs."""
    kin = build_model(build_humanoid(54))
    Q = posed_clip(kin, frames)
    rows = []
    for suffix, self_pairs in (("", False), ("-self", True)):
        scene = build_scene(kin, self_collision=self_pairs, ignore_rest_contacts=False)
        model, data = bare_geometry(scene, self_pairs)
        pdata = kin.create_data()
        contacts, _ = query_motion(scene, Q, THRESHOLD_M)

        def bare(model=model, data=data, pdata=pdata):
            for q in Q:
                pin.computeCollisions(kin.model, pdata, model, data, q, False)

        tm, tb = _pairwise(repeats, lambda scene=scene: query_motion(scene, Q, THRESHOLD_M), bare)
        pairs = len(model.collisionPairs)
        rows.append(_row(f"modan-body{suffix}", tm, frames, frames=frames, pairs=pairs,
                         points_per_frame=round(len(contacts) / frames, 2),
                         ratio=round(statistics.median(tm) / statistics.median(tb), 2)))
        rows.append(_row(f"bare-body{suffix}", tb, frames, frames=frames, pairs=pairs))
    return rows


def clip_rows(repeats: int) -> list[dict]:
    """Whole-clip time for 250 and 1000 frames (ground and self pairs)."""
    kin = build_model(build_humanoid(54))
    scene = build_scene(kin)
    short, long = posed_clip(kin, 250, seed=1), posed_clip(kin, 1000, seed=1)
    ts, tl = _pairwise(repeats, lambda: query_motion(scene, short, THRESHOLD_M),
                       lambda: query_motion(scene, long, THRESHOLD_M))
    scaling = round(statistics.median(tl) / statistics.median(ts), 2)
    return [_row("modan-clip-250", ts, 1, frames=250), _row("modan-clip-1000", tl, 1, frames=1000, scaling=scaling)]


def hand_path(body, hand, bvh, n: int = 100) -> np.ndarray:
    """Hand placements over the belly and chest, 1 to 10 mm off the skin (never in it)."""
    v, normals = body.vertices, body.vertex_normals
    front = np.flatnonzero((np.abs(v[:, 0]) < 0.04) & (v[:, 1] > -0.05) & (v[:, 1] < 0.45) & (normals[:, 2] > 0.8))
    front = front[np.argsort(v[front, 1])]
    out = []
    for k, i in enumerate(front[np.linspace(0, len(front) - 1, 4 * n).astype(int)]):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("zx", [7.0 * k, 8.0 * np.sin(k)], degrees=True).as_matrix()
        lowest = hand.vertices[np.argmin((hand.vertices @ T[:3, :3].T) @ normals[i])]
        T[:3, 3] = v[i] + normals[i] * (0.003 + 0.006 * (k % 4) / 3) - T[:3, :3] @ lowest
        d = coal.distance(hand.geometry, transform(T[:3, :3], T[:3, 3]), bvh, coal.Transform3s(),
                          coal.DistanceRequest(), coal.DistanceResult())
        if 1e-3 < d < MESH_THRESHOLD_M:
            out.append(T)
    return np.array(out[::max(1, len(out) // n)][:n])


def mesh_rows(repeats: int) -> list[dict]:
    """modan-mesh, bare-mesh and the every-place variants."""
    if not BODY_MESH.exists():
        return [{"name": n, "skipped": f"{BODY_MESH} not found"}
                for n in ("modan-mesh", "bare-mesh", "modan-mesh-all", "bare-mesh-all")]
    import trimesh

    from modan_usd.character.model import Character, Link
    from modan_usd.solvers.collision.link_geometry import link_shapes

    body = trimesh.load(BODY_MESH, force="mesh", process=False)
    hand = link_shapes(build_humanoid(54))[8]
    character = Character("Probe", (Link("LeftHand", "LeftHand", -1, "free", np.eye(4)),))
    env = environment_body("/World/Body", body.vertices, body.faces, "none")
    scene = build_scene(build_model(character), [hand], environment=[env], ground=False)
    bvh, identity = env.shape.geometry, coal.Transform3s()
    path = hand_path(body, hand, bvh)
    placements = path[:, None]
    n = len(path)

    distance_request = coal.DistanceRequest()
    distance_request.gjk_tolerance = GJK_TOLERANCE_M  # the tolerance MODAN uses, for a like-for-like call

    def bare_distance():
        for T in path:
            coal.distance(hand.geometry, transform(T[:3, :3], T[:3, 3]), bvh, identity, distance_request,
                          coal.DistanceResult())

    request = coal.CollisionRequest()
    request.enable_contact, request.security_margin, request.num_max_contacts = True, MESH_THRESHOLD_M, 4096
    request.gjk_tolerance = GJK_TOLERANCE_M

    def bare_all():
        for T in path:
            result = coal.CollisionResult()
            coal.collide(hand.geometry, transform(T[:3, :3], T[:3, 3]), bvh, identity, request, result)

    closest = QueryOptions(places="closest")
    near = query_placements(scene, placements, MESH_THRESHOLD_M)
    rows = []
    for suffix, options, bare in (("", closest, bare_distance), ("-all", QueryOptions(), bare_all)):
        tm, tb = _pairwise(repeats, lambda options=options: query_placements(scene, placements, MESH_THRESHOLD_M,
                                                                             options=options), bare)
        rows.append(_row(f"modan-mesh{suffix}", tm, n, placements=n, triangles=len(body.faces),
                         frames_in_contact=int((near.count_per_frame() > 0).sum()),
                         places_per_frame=round(len(near) / n, 2) if suffix else 1.0,
                         ratio=round(statistics.median(tm) / statistics.median(tb), 2)))
        rows.append(_row(f"bare-mesh{suffix}", tb, n, placements=n, triangles=len(body.faces)))
    return rows


def run(repeats: int = 20) -> list[dict]:
    """All rows (see the module docstring)."""
    return body_rows(repeats) + mesh_rows(repeats) + clip_rows(max(3, repeats // 4))


def main() -> None:
    """Print the table (or ``--json`` rows)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = run(args.repeats)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        extra = ", ".join(f"{k}={v}" for k, v in r.items() if k not in ("name", "median_s", "min_s", "max_s", "n"))
        print(f"{r['name']:<18} {r.get('median_s', float('nan')):>11.3e} {r.get('min_s', float('nan')):>11.3e} "
              f"{r.get('max_s', float('nan')):>11.3e} {r.get('n', 0):>4}  {extra}")


if __name__ == "__main__":
    main()
