"""Ground contacts: contact points on the feet, their positions over time, and the contact schedule.

A contact point is a point fixed in a link's joint frame (m). A schedule
says, per frame and point, whether the point is *active* (touching the
ground and able to push on it); active points are *planted* (held still by
the optimizer) unless marked *sliding*, in which case their cone uses the
dynamic friction coefficient and they are not held.

Default foot points (:func:`foot_contact_points`), from the rest pose of
each foot link and its toe child: with ``L`` the foot length (heel to toe
tip, taken as 4/3 of the ankle-to-tip distance, the de Leva proportion the
humanoid builder uses), on the sole plane (the lowest of ankle, toe joint
and toe tip):

* ``heel_inner`` / ``heel_outer``: ``0.25 L`` behind the ankle, ``+-0.13 L`` sideways;
* ``ball_inner`` / ``ball_outer``: under the toe joint (``0.52 L`` ahead of the
  ankle without one), ``+-0.19 L`` sideways, on the foot link;
* ``tip``: the toe tip, on the toe link (on the foot link without one).

Automatic detection: on any motion (:func:`detect_contacts`), a point is
active on a frame where it is within ``height_tolerance_m`` of its support
and its speed (central differences) is below ``speed_tolerance_mps``; runs
shorter than ``min_frames`` are dropped. On a keyframed motion
(:func:`detect_contacts_at_keys`) stillness is judged between keys, because
in-betweens slide the feet until the optimizer plants them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modan_usd.character.geometry import segment_end_m
from modan_usd.character.pinocchio_model import KinematicModel, link_placements
from modan_usd.errors import InputError, unknown_name
from modan_usd.solvers.motion.finite_differences import point_derivatives
from modan_usd.solvers.motion.keyframes import Motion

HEEL_BEHIND_ANKLE = 0.25
ANKLE_TO_TIP = 0.75
BALL_AHEAD_OF_ANKLE = 0.52
HEEL_HALF_WIDTH = 0.13
BALL_HALF_WIDTH = 0.19


@dataclass(frozen=True, eq=False)
class ContactPoint:
    """A point that can touch the ground.

    Attributes:
        name: Unique name, ``"<link>.<where>"`` (e.g. ``"LeftFoot.heel_inner"``).
        link: Name of the link that carries it.
        point_m: (3,) position in the link's joint frame, m.
        surface_m: Height along up of the horizontal support it touches (e.g. a seat), m;
            None for the ground. A support surface exists only while the point is active;
            the ground is everywhere and may not be penetrated.
    """

    name: str
    link: str
    point_m: np.ndarray
    surface_m: float | None = None

    def __post_init__(self) -> None:
        p = np.array(self.point_m, dtype=float).reshape(3)
        p.setflags(write=False)
        object.__setattr__(self, "point_m", p)


@dataclass(frozen=True, eq=False)
class ContactSchedule:
    """Which contact points touch the ground on which frames.

    Attributes:
        points: The contact points.
        active: (F, P) True where a point touches the ground.
        sliding: (F, P) True where an active point slides (dynamic friction, not held).
    """

    points: tuple[ContactPoint, ...]
    active: np.ndarray
    sliding: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", tuple(self.points))
        active = np.array(self.active, dtype=bool, ndmin=2)
        if active.ndim != 2 or active.shape[1] != len(self.points):
            raise InputError(f"contact schedule needs shape (F, {len(self.points)}); got {active.shape}")
        sliding = np.zeros_like(active) if self.sliding is None else np.array(self.sliding, dtype=bool)
        if sliding.shape != active.shape:
            raise InputError(f"sliding mask must have shape {active.shape}; got {sliding.shape}")
        sliding &= active
        for name, arr in (("active", active), ("sliding", sliding)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.active.shape[0])

    @property
    def planted(self) -> np.ndarray:
        """(F, P) active and not sliding: points the optimizer holds still."""
        return self.active & ~self.sliding

    @property
    def flight(self) -> np.ndarray:
        """(F,) True on frames where no point touches the ground."""
        return ~self.active.any(axis=1)

    def intervals(self, point: int) -> list[tuple[int, int]]:
        """Runs ``[start, stop)`` of frames where point ``point`` is active."""
        return runs(self.active[:, point])

    def describe(self, times_s: np.ndarray | None = None) -> list[str]:
        """One line per point with its active ranges (frames, or seconds when times are given)."""
        lines = []
        for p, point in enumerate(self.points):
            spans = []
            for a, b in self.intervals(p):
                spans.append(f"{times_s[a]:.3f}-{times_s[b - 1]:.3f} s" if times_s is not None else f"{a}-{b - 1}")
            lines.append(f"{point.name}: {', '.join(spans) if spans else 'never'}")
        return lines


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``[start, stop)`` of True in a 1-D boolean array."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _foot_links(kin: KinematicModel) -> list[tuple[int, int | None]]:
    """(foot link, toe child or None) for every link whose role (or name) says it is a foot."""
    character = kin.character
    out = []
    for i, link in enumerate(character.links):
        role = link.role or link.name.lower()
        if role.startswith("foot") or (not link.role and "foot" in role):
            toes = [c for c in character.children(i)
                    if (character.links[c].role or character.links[c].name.lower()).startswith("toe")]
            out.append((i, toes[0] if toes else None))
    return out


def foot_contact_points(kin: KinematicModel) -> tuple[ContactPoint, ...]:
    """The default heel, ball and toe points of every foot (see the module docstring).

    Args:
        kin: The kinematic model.

    Returns:
        Five points per foot.

    Raises:
        InputError: If the character has no link recognisable as a foot.
    """
    character = kin.character
    feet = _foot_links(kin)
    if not feet:
        raise InputError(f"character '{character.name}' has no foot links (role foot_l/foot_r); "
                         "give the contact points explicitly")
    up = character.up_vector
    T = link_placements(kin, kin.neutral())
    root_xy = T[0, :3, 3] - (T[0, :3, 3] @ up) * up
    points: list[ContactPoint] = []
    for foot, toe in feet:
        ankle = T[foot, :3, 3]
        if toe is not None:
            ball_joint = T[toe, :3, 3]
            tip = T[toe, :3, :3] @ segment_end_m(character, toe) + ball_joint
        else:
            tip = T[foot, :3, :3] @ segment_end_m(character, foot) + ankle
            ball_joint = None
        sole = min(float(ankle @ up), float(tip @ up), float(ball_joint @ up) if ball_joint is not None else np.inf)
        forward = (tip - ankle) - ((tip - ankle) @ up) * up
        reach = float(np.linalg.norm(forward))
        if reach < 1e-6:
            raise InputError(f"foot '{character.links[foot].name}' has no forward extent to place contact points on")
        forward /= reach
        length = reach / ANKLE_TO_TIP
        lateral = np.cross(up, forward)
        side = np.sign((ankle - root_xy) @ lateral) or 1.0
        outward = side * lateral
        base = ankle - (ankle @ up - sole) * up
        ball = (ball_joint - (ball_joint @ up - sole) * up) if ball_joint is not None \
            else base + BALL_AHEAD_OF_ANKLE * length * forward
        heel = base - HEEL_BEHIND_ANKLE * length * forward
        world = {
            "heel_inner": heel - HEEL_HALF_WIDTH * length * outward,
            "heel_outer": heel + HEEL_HALF_WIDTH * length * outward,
            "ball_inner": ball - BALL_HALF_WIDTH * length * outward,
            "ball_outer": ball + BALL_HALF_WIDTH * length * outward,
        }
        name = character.links[foot].name
        R, o = T[foot, :3, :3], T[foot, :3, 3]
        for where, p in world.items():
            points.append(ContactPoint(f"{name}.{where}", name, R.T @ (p - o)))
        carrier = toe if toe is not None else foot
        R, o = T[carrier, :3, :3], T[carrier, :3, 3]
        tip_on_sole = tip - (tip @ up - sole) * up
        points.append(ContactPoint(f"{character.links[carrier].name}.tip", character.links[carrier].name,
                                   R.T @ (tip_on_sole - o)))
    return tuple(points)


def contact_positions(kin: KinematicModel, Q: np.ndarray, points: Sequence[ContactPoint],
                      data: pin.Data | None = None) -> np.ndarray:
    """World positions of contact points on every frame.

    Args:
        kin: The kinematic model.
        Q: (F, nq) configurations.
        points: The contact points.
        data: Optional workspace to reuse.

    Returns:
        (F, P, 3) positions, m.
    """
    data = kin.create_data() if data is None else data
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    links = sorted({kin.character.index(p.link) for p in points})
    slot = {link: k for k, link in enumerate(links)}
    frame_ids = [int(kin.frame_ids[link]) for link in links]
    T = np.empty((Q.shape[0], len(links), 4, 4))
    for f, q in enumerate(Q):
        pin.forwardKinematics(kin.model, data, q)
        for k, fid in enumerate(frame_ids):
            T[f, k] = pin.updateFramePlacement(kin.model, data, fid).homogeneous
    which = np.array([slot[kin.character.index(p.link)] for p in points], dtype=int)
    local = np.array([p.point_m for p in points]).reshape(-1, 3)
    T = T[:, which]
    return np.einsum("fpij,pj->fpi", T[..., :3, :3], local) + T[..., :3, 3]


def surface_heights(kin: KinematicModel, points: Sequence[ContactPoint]) -> np.ndarray:
    """(P,) support height of each point along up (its surface, or the ground), m."""
    ground = kin.character.environment.ground_height_m
    return np.array([ground if p.surface_m is None else float(p.surface_m) for p in points])


def ground_points(points: Sequence[ContactPoint]) -> np.ndarray:
    """(P,) True for points that touch the ground (which they may never go below)."""
    return np.array([p.surface_m is None for p in points], dtype=bool)


def drop_short_runs(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """Clear runs of True shorter than ``min_frames`` in each column of an (F, P) mask."""
    out = np.array(mask, dtype=bool)
    for p in range(out.shape[1]):
        for a, b in runs(out[:, p]):
            if b - a < min_frames:
                out[a:b, p] = False
    return out


def detect_contacts(kin: KinematicModel, Q: np.ndarray, fps: float, *,
                    points: Sequence[ContactPoint] | None = None, height_tolerance_m: float = 0.015,
                    speed_tolerance_mps: float = 0.25, min_frames: int = 2) -> ContactSchedule:
    """Detect ground contacts: points near the ground and nearly still.

    Args:
        kin: The kinematic model (its environment gives the ground height and up axis; a point's
            own ``surface_m`` replaces the ground height for it).
        Q: (F, nq) configurations.
        fps: Frames per second, 1/s.
        points: Candidate points; default :func:`foot_contact_points`.
        height_tolerance_m: Largest height above the ground of an active point, m.
        speed_tolerance_mps: Largest speed of an active point, m/s.
        min_frames: Shortest run of active frames kept.

    Returns:
        The detected schedule (nothing sliding).
    """
    if height_tolerance_m < 0.0 or speed_tolerance_mps < 0.0 or min_frames < 1:
        raise InputError("contact detection needs height and speed tolerances >= 0 and min_frames >= 1")
    points = foot_contact_points(kin) if points is None else tuple(points)
    P = contact_positions(kin, Q, points)
    height = P @ kin.character.up_vector - surface_heights(kin, points)
    V, _ = point_derivatives(P, fps)
    speed = np.linalg.norm(V, axis=-1)
    active = (height <= height_tolerance_m) & (speed <= speed_tolerance_mps)
    return ContactSchedule(points, drop_short_runs(active, min_frames))


def detect_contacts_at_keys(kin: KinematicModel, motion: Motion, *,
                            points: Sequence[ContactPoint] | None = None, height_tolerance_m: float = 0.015,
                            slip_tolerance_m: float = 0.02) -> ContactSchedule:
    """Detect contacts of a keyframed motion from its keys.

    In-betweens of keys slide feet (interpolating joints moves every link),
    so stillness is judged on the keys: a point touches at a key if it is
    within ``height_tolerance_m`` of its support; it is active on every frame
    of a key segment (ends included) if it touches at both keys no more than
    ``slip_tolerance_m`` apart horizontally, and on a lone key frame where it
    touches without such a segment.

    Args:
        kin: The kinematic model.
        motion: The motion (its key mask marks the keys).
        points: Candidate points; default :func:`foot_contact_points`.
        height_tolerance_m: Largest height above its support of a touching point, m.
        slip_tolerance_m: Largest horizontal distance between the two keys of a planted segment, m.

    Returns:
        The schedule (nothing sliding).
    """
    points = foot_contact_points(kin) if points is None else tuple(points)
    keys = motion.key_indices
    if keys.size < 2:
        raise InputError(f"detecting contacts at keys needs at least 2 keys; the motion has {keys.size}")
    up = kin.character.up_vector
    P = contact_positions(kin, motion.Q[keys], points)
    touching = P @ up - surface_heights(kin, points) <= height_tolerance_m
    horizontal = (P[1:] - P[:-1]) - ((P[1:] - P[:-1]) @ up)[..., None] * up
    planted = touching[1:] & touching[:-1] & (np.linalg.norm(horizontal, axis=-1) <= slip_tolerance_m)
    active = np.zeros((motion.n_frames, len(points)), dtype=bool)
    for j in range(keys.size - 1):
        active[keys[j]:keys[j + 1] + 1] |= planted[j]
    active[keys] |= touching
    return ContactSchedule(points, active)


def schedule_from_intervals(points: Sequence[ContactPoint], times_s: np.ndarray,
                            intervals: Mapping[str, Sequence[tuple[float, float]]]) -> ContactSchedule:
    """A schedule from time ranges given per point or per link (all of that link's points).

    Args:
        points: The contact points.
        times_s: (F,) frame times, s.
        intervals: Name of a point or a link -> list of ``(t_start, t_end)`` in s (inclusive).

    Returns:
        The schedule.

    Raises:
        InputError: For a name that is neither a point nor a link carrying points, or a reversed range.
    """
    points = tuple(points)
    times_s = np.asarray(times_s, dtype=float)
    active = np.zeros((times_s.size, len(points)), dtype=bool)
    names = [p.name for p in points]
    links = sorted({p.link for p in points})
    for key, spans in intervals.items():
        cols = [i for i, p in enumerate(points) if key in (p.name, p.link)]
        if not cols:
            raise unknown_name("contact point or link", key, names + links)
        for t0, t1 in spans:
            if t1 < t0:
                raise InputError(f"contact range for '{key}' ends ({t1:g} s) before it starts ({t0:g} s)")
            rows = (times_s >= t0 - 1e-9) & (times_s <= t1 + 1e-9)
            active[np.ix_(rows, cols)] = True
    return ContactSchedule(points, active)
