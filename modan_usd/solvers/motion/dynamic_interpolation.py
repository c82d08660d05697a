"""Dynamic interpolation (paper 3.4.2): interpolated link poses become joint values through the posing solver.

Per frame between keys: the link poses of the geometric interpolation
(:mod:`.geometric`) give a first configuration from their orientations
(:func:`~modan_usd.solvers.motion.geometric.configurations_from_link_poses`);
then the one-operation posing solver (:func:`~modan_usd.solvers.ik.solve_ik`)
pins the root at its interpolated pose (6-D), the chosen links at their
interpolated positions and every planted contact point at its target
position, joint ranges held. Interpolated link poses are not mutually
consistent (a lerped hand need not stay at arm's length), so the solver
usually reports a compromise, met in proportion to the conditions'
importance. Frames are solved in order, each starting from that first
configuration; key frames are the keys, unchanged.

Posing pins over time ranges (the stage's ``ModanPin`` of kind ``pin``) are
held on every frame of their range, at their level and importance, instead
of the interpolated position of their link: at their target, or, without
one, where the motion has the pinned point at the first frame of the range
(the placement at the start of the range, as on the stage).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel, link_placements
from modan_usd.solvers.ik import IkOptions, IkReport, Pin, solve_ik
from modan_usd.solvers.motion.contacts import ContactSchedule, contact_positions, surface_heights
from modan_usd.solvers.motion.geometric import interpolate_link_frames
from modan_usd.solvers.motion.keyframes import Keyframes, Motion
from modan_usd.solvers.motion.projection import planted_targets

# Leaf roles whose interpolated position is not pinned (see end_links).
UNPINNED_ROLES = ("head",)


def end_links(kin: KinematicModel) -> tuple[str, ...]:
    """The root and every link without children but the head: the hands and toes of a humanoid.

    The head's place follows from the slerped orientations of the trunk and
    neck already in the first configuration; its lerped position cuts inside
    the arc the trunk sweeps between keys, and chasing it bends the neck to
    its range limits on every in-between frame (the demo jump: neck and head
    torques over their limits that the optimization cannot remove, 12 left;
    without the head pin it converges with none, docs/motion.md).
    """
    character = kin.character
    leaves = [link.name for i, link in enumerate(character.links)
              if not character.children(i) and link.role not in UNPINNED_ROLES]
    return (character.links[0].name, *leaves)


def interpolate_dynamic(kin: KinematicModel, keys: Keyframes, fps: float, method: str = "linear", *,
                        links: Sequence[str] | None = None, contacts: ContactSchedule | None = None,
                        pins: Sequence[tuple[Pin, float, float]] = (),
                        options: IkOptions | None = None) -> tuple[Motion, tuple[IkReport, ...]]:
    """Keys to a motion through link-pose interpolation and the posing solver.

    Args:
        kin: The kinematic model.
        keys: The keys; their times must fall on the ``fps`` grid.
        fps: Frames per second, 1/s.
        method: ``"linear"`` or ``"spline"`` (of the link poses).
        links: Links pinned at their interpolated positions (the root: pose); default :func:`end_links`.
        contacts: A schedule on the result's frames whose planted points are pinned at their targets
            (the positions at the keys, interpolated between them).
        pins: Posing pins held over time ranges, ``(condition, start_s, end_s)`` (inclusive); a condition
            without a target holds its point where the motion has it at the range's first frame.
        options: Posing-solver options.

    Returns:
        ``(motion, reports)``: the motion and one posing report per in-between frame.

    Raises:
        InputError: For an unknown method or link, keys off the frame grid or bad configurations.
    """
    times, T, Q, mask = interpolate_link_frames(kin, keys, fps, method)
    names = end_links(kin) if links is None else tuple(links)
    index = [kin.character.index(name) for name in names]
    targets = None
    if contacts is not None:
        targets = planted_targets(contacts, contact_positions(kin, Q, contacts.points), mask,
                                  kin.character.up_vector, surface_heights(kin, contacts.points))
    for condition, _, _ in pins:
        kin.character.index(condition.link)  # unknown links: one clear error
    held: dict[int, Pin] = {}  # pins without a target, fixed at the first frame of their range
    reports = []
    for f in range(times.size):
        active = [k for k, (_, t0, t1) in enumerate(pins) if t0 - 1e-9 <= times[f] <= t1 + 1e-9]
        if not mask[f]:
            # a pin with every target it holds, as given; one without, from the frame after its range began
            stage_pins = [held.get(k, pins[k][0]) for k in active if k in held or not _needs_start(pins[k][0])]
            pinned = {c.link for c in stage_pins}
            conditions = [Pin(name, hold="both" if i == 0 else "position", p_world_target_m=T[f, i, :3, 3],
                              R_world_target=T[f, i, :3, :3] if i == 0 else None)
                          for name, i in zip(names, index, strict=True) if name not in pinned]
            if targets is not None:
                for p, point in enumerate(contacts.points):
                    if not np.isnan(targets[f, p, 0]):
                        conditions.append(Pin(point.link, hold="position", point_m=point.point_m,
                                              p_world_target_m=targets[f, p]))
            Q[f], report = solve_ik(kin, Q[f], [*conditions, *stage_pins], options)
            reports.append(report)
        for k in active:
            if k not in held and _needs_start(pins[k][0]):
                held[k] = _held_here(kin, Q[f], pins[k][0])
    return Motion(times, Q, mask, fps), tuple(reports)


def _needs_start(condition: Pin) -> bool:
    """Whether a pin lacks a target it holds (position or orientation): it holds the start of its range."""
    position = condition.hold in ("position", "both") and condition.p_world_target_m is None
    return position or (condition.hold in ("orientation", "both") and condition.R_world_target is None)


def _held_here(kin: KinematicModel, q: np.ndarray, condition: Pin) -> Pin:
    """The pin with the placement of its point in ``q`` as the targets it lacks."""
    T = link_placements(kin, q)[kin.character.index(condition.link)]
    p = condition.p_world_target_m
    if p is None:
        p = T[:3, :3] @ np.asarray(condition.point_m, dtype=float) + T[:3, 3]
    R = condition.R_world_target if condition.R_world_target is not None else T[:3, :3]
    return replace(condition, p_world_target_m=p, R_world_target=R)
