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
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.ik import IkOptions, IkReport, Pin, solve_ik
from modan_usd.solvers.motion.contacts import ContactSchedule, contact_positions, surface_heights
from modan_usd.solvers.motion.geometric import interpolate_link_frames
from modan_usd.solvers.motion.keyframes import Keyframes, Motion
from modan_usd.solvers.motion.projection import planted_targets


def end_links(kin: KinematicModel) -> tuple[str, ...]:
    """The root and every link without children (head, hands, toes of a humanoid)."""
    character = kin.character
    leaves = [link.name for i, link in enumerate(character.links) if not character.children(i)]
    return (character.links[0].name, *leaves)


def interpolate_dynamic(kin: KinematicModel, keys: Keyframes, fps: float, method: str = "linear", *,
                        links: Sequence[str] | None = None, contacts: ContactSchedule | None = None,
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
    reports = []
    for f in np.flatnonzero(~mask):
        conditions = [Pin(name, hold="both" if i == 0 else "position", p_world_target_m=T[f, i, :3, 3],
                          R_world_target=T[f, i, :3, :3] if i == 0 else None)
                      for name, i in zip(names, index, strict=True)]
        if targets is not None:
            for p, point in enumerate(contacts.points):
                if not np.isnan(targets[f, p, 0]):
                    conditions.append(Pin(point.link, hold="position", point_m=point.point_m,
                                          p_world_target_m=targets[f, p]))
        Q[f], report = solve_ik(kin, Q[f], conditions, options)
        reports.append(report)
    return Motion(times, Q, mask, fps), tuple(reports)
