"""A procedural walk for the humanoid presets, made in configuration space with the feet planted by IK.

For demos, tests and benchmarks of motion reuse: the root advances at a
constant speed with a small bob, the arms swing against the legs, and each
foot alternates a stance (flat on the ground, held still by a 6-D pin) and a
swing (a smooth arc to the next footprint); the posing solver finds the leg
joints frame by frame. Proportions follow the character: step length 0.45 of
the hip-knee-ankle leg length ``L``, step time ``0.55 s sqrt(L / 0.85 m)``
(Froude-similar walks for any size), stance 60 % of the cycle.

Assumes the builder's conventions (:func:`~modan_usd.character.humanoid.build_humanoid`):
identity rest rotations, Y up, facing +Z, soles on the ground at rest.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.reuse.kinematics import link_poses
from modan_usd.solvers.ik import IkOptions, Pin, Posture, solve_ik

STANCE = 0.6
HEEL_OFF = 0.38
REFERENCE_LEG_M = 0.85


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _foot_track(t: np.ndarray, period: float, offset: float, speed: float) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
    """Forward position of one foot's footprint (interpolated through a swing), swing fraction and phase."""
    cycles = t / period + offset
    k = np.floor(cycles)
    phase = cycles - k
    centre = lambda n: speed * period * (n + 0.5 * STANCE - offset)  # noqa: E731  mid-stance under the hip
    swing = np.clip((phase - STANCE) / (1.0 - STANCE), 0.0, 1.0)
    forward = centre(k) + (centre(k + 1) - centre(k)) * _smoothstep(swing)
    return forward, np.where(phase >= STANCE, swing, -1.0), phase


def synthetic_walk(kin: KinematicModel, n_frames: int, fps: float = 30.0) -> np.ndarray:
    """Configurations of a straight walk along +Z (module doc).

    Args:
        kin: Model of a humanoid preset (roles pelvis, thigh, shin, foot; arms optional).
        n_frames: Number of frames.
        fps: Frames per second.

    Returns:
        (n_frames, nq) configurations; both feet are exactly flat and still during their stances.

    Raises:
        InputError: For a character without the needed roles or with other rest conventions.
    """
    ch = kin.character
    role = {link.role: i for i, link in enumerate(ch.links) if link.role}
    needed = [f"{p}_{s}" for s in "lr" for p in ("thigh", "shin", "foot")]
    missing = [r for r in needed if r not in role]
    if missing or ch.links[0].joint_type != "free":
        raise InputError(f"the walk needs a free root and the roles {', '.join(needed)}; missing: "
                         f"{', '.join(missing) or 'free root'}")
    T_rest = link_poses(kin, kin.neutral()[None])[0]
    if np.abs(T_rest[:, :3, :3] - np.eye(3)).max() > 1e-6 or ch.up_axis != "Y":
        raise InputError("the walk needs the builder's rest conventions (identity rest rotations, Y up)")
    p = T_rest[:, :3, 3]
    leg = np.linalg.norm(p[role["shin_l"]] - p[role["thigh_l"]]) + np.linalg.norm(p[role["foot_l"]] - p[role["shin_l"]])
    step = 0.45 * leg
    period = 2.0 * 0.55 * np.sqrt(leg / REFERENCE_LEG_M)
    speed = 2.0 * step / period
    t = np.arange(n_frames) / fps
    # hip joints lowest in double support (a stance spans 1.2 steps of the root), highest at mid-stance
    low = 0.99 * np.sqrt(leg**2 - (STANCE * step) ** 2)
    high = min(0.98 * leg, low + 0.015 * leg)
    hip = low + (high - low) * 0.5 * (1.0 - np.cos(4.0 * np.pi * t / period))
    Q_raw = np.tile(kin.neutral(), (n_frames, 1))
    Q_raw[:, 1] = hip - (p[role["thigh_l"], 1] - p[role["foot_l"], 1])
    Q_raw[:, 2] = speed * t
    swing = np.sin(2.0 * np.pi * t / period)
    for side, sign in (("l", 1.0), ("r", -1.0)):
        if f"upper_arm_{side}" in role:
            i = role[f"upper_arm_{side}"]
            R = Rotation.from_rotvec(np.outer(sign * swing * 0.35, [1.0, 0.0, 0.0])) * \
                Rotation.from_rotvec([0.0, 0.0, -sign * np.radians(75.0)])
            Q_raw[:, kin.idx_q[i]:kin.idx_q[i] + 4] = R.as_quat()
        if f"forearm_{side}" in role and ch.links[role[f"forearm_{side}"]].joint_type == "revolute":
            Q_raw[:, kin.idx_q[role[f"forearm_{side}"]]] = 0.35
    for side in "lr":  # bent knees in the reference keep the solver away from the straight-leg singularity
        if ch.links[role[f"shin_{side}"]].joint_type == "revolute":
            Q_raw[:, kin.idx_q[role[f"shin_{side}"]]] = 0.3
    tracks = {side: _foot_track(t, period, offset, speed) for side, offset in (("l", 0.0), ("r", 0.5))}
    options = IkOptions(record_iterations=False, max_iterations=200)
    root_path = p[0] + Q_raw[:, :3]
    Q = np.empty_like(Q_raw)
    q = Q_raw[0].copy()
    # where heel-off left each foot: (ankle offset from its footprint, foot orientation)
    lift_from: dict[str, tuple[np.ndarray, Rotation]] = {}
    for f in range(n_frames):
        conditions = [Pin(ch.links[0].name, "both", p_world_target_m=root_path[f], R_world_target=np.eye(3))]
        for side in "lr":
            forward, swing, phase = (a[f] for a in tracks[side])
            foot = ch.links[role[f"foot_{side}"]].name
            flat = p[role[f"foot_{side}"]] + np.array([0.0, 0.0, forward])
            if swing >= 0.0:  # swing: from where heel-off left the foot to the next footprint, in an arc
                offset, R_from = lift_from.get(side, (np.zeros(3), Rotation.identity()))
                ease = float(_smoothstep(np.array(swing)))
                target = flat + (1.0 - ease) * offset + np.array([0.0, 0.08 * leg * np.sin(np.pi * swing), 0.0])
                level = float(_smoothstep(np.array(2.0 * swing)))
                R = Rotation.from_rotvec((1.0 - level) * R_from.as_rotvec()).as_matrix()
                conditions.append(Pin(foot, "position", p_world_target_m=target))
                conditions.append(Pin(foot, "orientation", R_world_target=R, level=1))  # best effort
            elif phase < HEEL_OFF:  # flat and still
                conditions.append(Pin(foot, "both", p_world_target_m=flat, R_world_target=np.eye(3)))
            else:  # heel-off: the foot turns about its toe (or its ankle without a toe link)
                toe = role.get(f"toe_{side}")
                if toe is not None:
                    conditions.append(Pin(ch.links[toe].name, "position", p_world_target_m=p[toe] + flat - p[
                        role[f"foot_{side}"]]))
                else:
                    conditions.append(Pin(foot, "position", p_world_target_m=flat))
        q0 = q.copy()
        q0[:7] = Q_raw[f, :7]
        q, report = solve_ik(kin, q0, [*conditions, Posture(Q_raw[f], level=2)], options)
        T = link_poses(kin, q[None])[0]
        for side in "lr":
            forward, swing, phase = (a[f] for a in tracks[side])
            if swing < 0.0 and phase >= HEEL_OFF:
                i = role[f"foot_{side}"]
                lift_from[side] = (T[i, :3, 3] - (p[i] + np.array([0.0, 0.0, forward])),
                                   Rotation.from_matrix(T[i, :3, :3]))
        Q[f] = q
    return Q
