"""Hold foot plants with the posing solver, frame by frame, so feet neither slide nor float nor sink.

Every frame is one solve of :func:`~modan_usd.solvers.ik.solve_ik` started
from the reference pose, with

* a position pin on every link planted on that frame, at its plant target
  (level 0; a foot that has a toe level 1, so that where the two cannot both
  be held within the joint ranges the toe holds and the heel lifts);
* for ``blend_frames`` before a plant starts and after it ends, a pin at
  the reference position plus the plant's correction on its first (last)
  frame, faded out by a smoothstep, so a foot eases into and out of its
  plant instead of jumping (and is left alone where the reference agrees
  with the plant);
* a pin at its clearance height on any other foot link that would go below it;
* a posture condition (level 2, root included and weighted 10 against each
  joint, so a small foot correction is made by the legs rather than by
  moving the whole body) toward the reference pose, so everything the pins
  leave free keeps the reference motion.

Joint ranges hold exactly (the solver's limits). Frames without any pin
keep the reference pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel, link_placements
from modan_usd.reuse.kinematics import link_positions
from modan_usd.reuse.plants import Plant, runs
from modan_usd.solvers.ik import IkOptions, IkReport, Pin, Posture, solve_ik

GROUND_SLACK_M = 1e-4
# posture weight of the root against the joints: a small foot correction is made by the legs, not the whole body
ROOT_POSTURE_WEIGHT = 10.0


@dataclass(frozen=True)
class HoldReport:
    """How the plants were held.

    Attributes:
        frames_solved: Frames that needed the solver.
        iterations: Solver iterations over all frames.
        not_converged: Frames whose solve ended as a compromise or at its iteration limit.
        worst_residual_m: Largest pin residual over all frames, m.
    """

    frames_solved: int
    iterations: int
    not_converged: int
    worst_residual_m: float


def plant_targets(P_ref: np.ndarray, mask: np.ndarray, clearance_m: np.ndarray, up: np.ndarray, links: list[str],
                  follow: dict[int, int] | None = None, follow_length_m: dict[int, float] | None = None,
                  floor_m: np.ndarray | None = None) -> list[Plant]:
    """Plant targets from a reference motion: where each planted link stands (the median), at its clearance.

    Args:
        P_ref: (F, k, 3) reference positions of the k links, m.
        mask: (F, k) planted frames.
        clearance_m: (k,) planted height of each link along up, m.
        up: Up vector.
        links: Names of the k links.
        follow: Toe column -> foot column: a toe plant that overlaps a plant
            of its foot is placed where the reference pose puts the toe
            relative to the foot on the lowest frame of their overlap (at
            ``follow_length_m``, the fixed foot-to-toe distance), so the two
            pins agree with the foot's length and shape.
        follow_length_m: Toe column -> distance from its foot's origin, m.
        floor_m: (k,) lowest height a foot-placed toe may be held at (raised to it), m.

    Returns:
        The plants, foot plants first.
    """
    follow = follow or {}
    plants: list[Plant] = []
    by_column: dict[int, list[Plant]] = {}
    order = [j for j in range(len(links)) if j not in follow] + list(follow)
    for j in order:
        by_column[j] = []
        for a, b in runs(mask[:, j]):
            p = np.median(P_ref[a:b, j], axis=0)
            p = p - (p @ up) * up + clearance_m[j] * up
            if j in follow:
                for foot in by_column.get(follow[j], []):
                    lo, hi = max(a, foot.start), min(b, foot.stop)
                    if lo < hi:  # the lowest frame of the overlap: where the foot stands flattest
                        f = lo + int(np.argmin((P_ref[lo:hi, j] + P_ref[lo:hi, follow[j]]) @ up))
                        d = P_ref[f, j] - P_ref[f, follow[j]]
                        length = (follow_length_m or {}).get(j, float(np.linalg.norm(d)))
                        p = foot.p_world_m + d / max(float(np.linalg.norm(d)), 1e-12) * length
                        if floor_m is not None and p @ up < floor_m[j]:  # turn the foot up until the toe is there
                            p = _raise_on_sphere(foot.p_world_m, d, length, float(floor_m[j]), up)
                        break
            plant = Plant(links[j], a, b, p)
            by_column[j].append(plant)
            plants.append(plant)
    return plants


def _raise_on_sphere(centre: np.ndarray, d: np.ndarray, length: float, height: float, up: np.ndarray) -> np.ndarray:
    """The point at ``length`` from ``centre`` in the vertical plane of ``d`` whose height is ``height``."""
    v = float(np.clip(height - centre @ up, -length, length))
    horizontal = d - (d @ up) * up
    norm = float(np.linalg.norm(horizontal))
    horizontal = horizontal / norm if norm > 1e-12 else np.zeros(3)
    return centre + horizontal * np.sqrt(max(length * length - v * v, 0.0)) + v * up


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _targets_at(f: int, plants: list[Plant], P_ref: dict[str, np.ndarray], blend: int,
                partners: dict[str, str]) -> dict[str, np.ndarray]:
    """Target of every link with a plant or a blend on frame ``f``.

    A plant beats a blend and nearer blends win; a link gets no blend while
    its partner on the same foot (toe and foot) is planted, whose pin already
    places it.
    """
    out = _weighted_targets(f, plants, P_ref, blend)
    return {link: target for link, (w, target) in out.items()
            if w > 1.0 or partners.get(link) not in out or out[partners[link]][0] <= 1.0}


def _weighted_targets(f: int, plants: list[Plant], P_ref: dict[str, np.ndarray],
                      blend: int) -> dict[str, tuple[float, np.ndarray]]:
    out: dict[str, tuple[float, np.ndarray]] = {}
    for plant in plants:
        if plant.start <= f < plant.stop:
            w = 2.0
        elif plant.start - blend <= f < plant.start:
            w = _smoothstep((f - (plant.start - blend - 1)) / (blend + 1))
        elif plant.stop <= f < plant.stop + blend:
            w = _smoothstep(1.0 - (f - plant.stop + 1) / (blend + 1))
        else:
            continue
        if plant.link in out and out[plant.link][0] >= w:
            continue
        if w > 1.0:
            target = plant.target(f)
        else:  # the plant's correction at its nearest frame, fading out: no lag where the reference agrees
            edge = plant.start if f < plant.start else plant.stop - 1
            target = P_ref[plant.link][f] + w * (plant.target(edge) - P_ref[plant.link][edge])
        out[plant.link] = (w, target)
    return out


def hold_plants(kin: KinematicModel, Q_ref: np.ndarray, plants: list[Plant], clearance_m: dict[str, float], *,
                blend_frames: int = 4, partners: dict[str, str] | None = None, secondary: set[str] | None = None,
                options: IkOptions | None = None) -> tuple[np.ndarray, HoldReport]:
    """Solve every frame so the plants hold (module doc).

    Args:
        kin: The character's kinematic model.
        Q_ref: (F, nq) reference motion, inside the joint ranges.
        plants: Plant targets (link names of ``kin``).
        clearance_m: Foot link -> the height it may not go below, m.
        blend_frames: Frames of easing before and after each plant.
        partners: Link -> the other link of the same foot (toe and foot, both ways).
        secondary: Links whose pins come second (level 1: feet that have a toe): where a
            foot and its toe cannot both be held within the joint ranges, the toe holds
            exactly and the heel lifts, as a person's does in a deep crouch.
        options: Solver options (default: iteration records off).

    Returns:
        The motion and the report.
    """
    character = kin.character
    options = options or IkOptions(record_iterations=False)
    up = character.up_vector
    names = sorted({p.link for p in plants} | set(clearance_m))
    P = link_positions(kin, Q_ref, [character.index(n) for n in names])
    P_ref = {n: P[:, k] for k, n in enumerate(names)}
    Q = np.array(Q_ref, dtype=float)
    solved = iterations = not_converged = 0
    worst = 0.0
    data = kin.create_data()
    for f in range(len(Q_ref)):
        targets = _targets_at(f, plants, P_ref, blend_frames, partners or {})
        for link, h in clearance_m.items():
            p = targets.get(link, P_ref[link][f])
            if p @ up < h:  # nothing below its planted height: not the reference, not a blend
                targets[link] = p + (h - p @ up) * up
        if not targets:
            continue
        q, report = _solve(kin, Q_ref[f], targets, options, secondary or set())
        T = link_placements(kin, q, data)
        extra = {}
        for link, h in clearance_m.items():
            p = T[character.index(link), :3, 3]
            if link not in targets and p @ up < h - GROUND_SLACK_M:
                extra[link] = p + (h - p @ up) * up
        if extra:
            q, again = _solve(kin, Q_ref[f], {**targets, **extra}, options, secondary or set())
            iterations += report.iterations
            report = again
        Q[f] = q
        solved += 1
        iterations += report.iterations
        not_converged += 0 if report.converged else 1
        worst = max([worst, *(r.position_error_m for r in report.residuals if r.label != "posture")])
    return Q, HoldReport(solved, iterations, not_converged, worst)


def _solve(kin: KinematicModel, q_ref: np.ndarray, targets: dict[str, np.ndarray], options: IkOptions,
           secondary: set[str]) -> tuple[np.ndarray, IkReport]:
    conditions: list = [Pin(link, "position", p_world_target_m=p, level=int(link in secondary))
                        for link, p in targets.items()]
    conditions.append(Posture(q_ref, weights={kin.character.links[0].name: ROOT_POSTURE_WEIGHT}, include_root=True,
                              level=2))
    return solve_ik(kin, q_ref, conditions, options)
