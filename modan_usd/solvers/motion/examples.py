"""Example motions made from the humanoid presets in configuration space, keys placed by hand (demo and tests).

Every key is a configuration built from joint angles chosen here (sagittal
hip, knee, ankle and toe angles, spine lean, arm carriage) with a small
two-link leg solver that puts each foot exactly where the key wants it
(flat, on its heel or on its toes at a planted spot). Keys in a flight phase
get their root placement from physics so that keeping them is possible: the
centre of mass on the parabola through take-off and landing, and the root
orientation from the centroidal angular momentum held constant over the
flight (the jump's is zero; the backflip's is chosen so that the body turns
once). Everything else is interpolated by the solvers under test.

Conventions of the presets (Y up, facing +Z, the character's left on +X):
rotations about +X are negative for hip flexion, positive for knee flexion,
positive for ankle plantarflexion and spine flexion; the toe angle is
negative in extension.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import KinematicModel, build_model
from modan_usd.solvers.motion.configuration import interpolate_configurations
from modan_usd.solvers.motion.contacts import ContactPoint
from modan_usd.solvers.motion.joint_ranges import check_ranges
from modan_usd.solvers.motion.keyframes import Keyframes, Motion
from modan_usd.solvers.motion.layout import joint_layout

FPS = 30.0
G = 9.80665


def Rx(angle: float) -> Rotation:
    """Rotation about +X by ``angle`` rad."""
    return Rotation.from_rotvec([angle, 0.0, 0.0])


def Rz(angle: float) -> Rotation:
    """Rotation about +Z by ``angle`` rad."""
    return Rotation.from_rotvec([0.0, 0.0, angle])


@lru_cache(maxsize=4)
def humanoid(dof: int = 54) -> KinematicModel:
    """The kinematic model of a 1.75 m, 70 kg preset (cached)."""
    return build_model(build_humanoid(dof, 1.75, 70.0))


@dataclass(frozen=True)
class Foot:
    """Where a foot goes in a key.

    mode: ``flat`` (anchor = ankle's ground projection), ``toe`` (anchor = the toe joint, toes flat),
    ``heel`` (anchor = heel centre on the ground) or ``free`` (anchor = the ankle itself).
    """

    side: str
    mode: str
    anchor: tuple[float, float, float]
    pitch: float = 0.0
    toe: float | None = None


class Poser:
    """Builds configurations of a humanoid preset from joint angles and foot placements."""

    def __init__(self, kin: KinematicModel) -> None:
        self.kin = kin
        ch = kin.character
        self.ch = ch
        off = {link.name: link.T_parent_joint[:3, 3].copy() for link in ch.links}
        self.root_rest = off["Hips"]
        self.hip_offset = {s: off[f"{s}UpLeg"] for s in ("Left", "Right")}
        self.L1 = float(np.linalg.norm(off["LeftLeg"]))
        self.L2 = float(np.linalg.norm(off["LeftFoot"]))
        self.toe_offset = off["LeftToeBase"]
        # rest ankle height above the sole (the T-pose stands on y = 0)
        self.ankle_height = float(self.root_rest[1] + off["LeftUpLeg"][1] + off["LeftLeg"][1] + off["LeftFoot"][1])
        self.toe_height = self.ankle_height + float(off["LeftToeBase"][1])
        self.heel_local = np.array([0.0, -self.ankle_height, -0.25 * self._foot_length()])

    def _foot_length(self) -> float:
        from modan_usd.character.geometry import segment_end_m

        toe = self.ch.index("LeftToeBase")
        tip = self.toe_offset + segment_end_m(self.ch, toe)
        return float(tip[2]) / 0.75

    def ankle_of(self, foot: Foot) -> np.ndarray:
        a = np.asarray(foot.anchor, dtype=float)
        if foot.mode == "flat":
            return a + np.array([0.0, self.ankle_height, 0.0])
        if foot.mode == "toe":
            return a + np.array([0.0, self.toe_height, 0.0]) - Rx(foot.pitch).apply(self.toe_offset)
        if foot.mode == "heel":
            return a - Rx(foot.pitch).apply(self.heel_local)
        if foot.mode == "free":
            return a
        raise ValueError(foot.mode)

    def leg(self, side: str, R_root: Rotation, hip: np.ndarray, foot: Foot) -> dict[str, object]:
        ankle = self.ankle_of(foot)
        d = ankle - hip
        psi = np.arctan2(d[0], -d[1])
        dv = np.hypot(d[0], d[1])
        D = np.hypot(dv, d[2])
        c = (D * D - self.L1 ** 2 - self.L2 ** 2) / (2 * self.L1 * self.L2)
        if c > 1.0 - 1e-9:
            raise ValueError(f"{side} leg cannot reach: {D:.4f} m > {self.L1 + self.L2:.4f} m")
        knee = float(np.arccos(np.clip(c, -1.0, 1.0)))
        phi = np.arctan2(-d[2], dv)
        beta = np.arctan2(self.L2 * np.sin(knee), self.L1 + self.L2 * np.cos(knee))
        thigh = Rz(psi) * Rx(phi - beta)
        shank = thigh * Rx(knee)
        foot_world = Rx(foot.pitch)
        toe = foot.toe if foot.toe is not None else (-foot.pitch if foot.pitch > 0 and foot.mode == "toe" else 0.0)
        return {f"{side}UpLeg": R_root.inv() * thigh, f"{side}Leg": knee,
                f"{side}Foot": shank.inv() * foot_world, f"{side}ToeBase": toe}

    def hip_world(self, side: str, root_pos: np.ndarray, R_root: Rotation) -> np.ndarray:
        return root_pos + R_root.apply(self.hip_offset[side])

    def root_height_for_knee(self, side: str, root_xz: tuple[float, float], R_root: Rotation, foot: Foot,
                             knee: float) -> float:
        """Root height at which the given leg has the given knee flexion."""
        ankle = self.ankle_of(foot)
        D = np.sqrt(self.L1 ** 2 + self.L2 ** 2 + 2 * self.L1 * self.L2 * np.cos(knee))
        probe = np.array([root_xz[0], 0.0, root_xz[1]])
        hip0 = self.hip_world(side, probe, R_root)
        horizontal = np.hypot(ankle[0] - hip0[0], ankle[2] - hip0[2])
        return float(ankle[1] + np.sqrt(max(D * D - horizontal ** 2, 0.0)) - hip0[1])

    def key_auto(self, root_xz: tuple[float, float], R_root: Rotation, feet: tuple[Foot, ...], *,
                 upper: dict[str, object], knee_min: float = 0.1) -> np.ndarray:
        """A key whose root is as high as both legs allow with every knee bent at least ``knee_min``."""
        y = min(self.root_height_for_knee(f.side, root_xz, R_root, f, knee_min) for f in feet)
        return self.key(root_xz, R_root, feet, stance=feet[0].side, knee=knee_min, upper=upper, root_height=y)

    def configuration(self, root_pos: np.ndarray, R_root: Rotation, joints: dict[str, object]) -> np.ndarray:
        kin = self.kin
        q = kin.neutral()
        q[0:3] = np.asarray(root_pos) - self.root_rest
        q[3:7] = R_root.as_quat()
        for name, value in joints.items():
            i = self.ch.index(name)
            iq = int(kin.idx_q[i])
            if self.ch.links[i].joint_type == "spherical":
                q[iq:iq + 4] = value.as_quat() if isinstance(value, Rotation) else Rotation.from_rotvec(value).as_quat()
            else:
                q[iq] = float(value)
        return q

    def key(self, root_xz: tuple[float, float], R_root: Rotation, feet: tuple[Foot, ...], *, stance: str,
            knee: float, upper: dict[str, object], root_height: float | None = None) -> np.ndarray:
        """A key: the stance leg's knee fixes the root height, then both legs reach their feet."""
        stance_foot = next(f for f in feet if f.side == stance)
        y = root_height if root_height is not None else self.root_height_for_knee(stance, root_xz, R_root,
                                                                                   stance_foot, knee)
        root = np.array([root_xz[0], y, root_xz[1]])
        joints = dict(upper)
        for foot in feet:
            joints.update(self.leg(foot.side, R_root, self.hip_world(foot.side, root, R_root), foot))
        return self.configuration(root, R_root, joints)


def _joints_of(P: Poser, q: np.ndarray) -> dict[str, object]:
    """Every joint value of a configuration, as the poser takes them."""
    out: dict[str, object] = {}
    for i, link in enumerate(P.ch.links):
        iq = int(P.kin.idx_q[i])
        if link.joint_type == "spherical":
            out[link.name] = Rotation.from_quat(q[iq:iq + 4])
        elif link.joint_type == "revolute":
            out[link.name] = float(q[iq])
    return out


def secant_root(f, a: float, b: float) -> float:
    """A root of ``f`` by the secant method from ``a`` and ``b``: ``|f| < 1e-6`` or 30 steps.

    The test keys' one-dimensional fits (a centre of mass placed forward or at a height); a few key builds each.
    """
    fa, fb = f(a), f(b)
    for _ in range(30):
        if abs(fb) < 1e-6 or fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        fb = f(b)
    return b


def balance(kin: KinematicModel, build, target_z: float, z0: float = 0.0) -> np.ndarray:
    """The key ``build(root_z)`` whose centre of mass lies at ``target_z`` (forward), by the secant method."""
    return build(secant_root(lambda z: com(kin, build(z))[2] - target_z, z0 - 0.05, z0 + 0.05))


def arms(down: float = 1.25, forward_left: float = 0.0, forward_right: float = 0.0, elbow: float = 0.3,
         raise_: float = 0.0) -> dict[str, object]:
    """Arm carriage: down from the T-pose by ``down`` rad, swung forward (+) or back (-)."""
    return {
        "LeftArm": Rx(-forward_left) * Rz(-down + raise_), "RightArm": Rx(-forward_right) * Rz(down - raise_),
        "LeftForeArm": elbow, "RightForeArm": elbow,
    }


def com(kin: KinematicModel, q: np.ndarray) -> np.ndarray:
    return pin.centerOfMass(kin.model, kin.create_data(), q).copy()


def motion_from_keys(kin: KinematicModel, times: list[float], keys: list[np.ndarray],
                     method: str = "linear") -> Motion:
    report = check_ranges(joint_layout(kin), np.array(keys))
    assert report.count == 0, f"keys {report.frames} leave their ranges by up to {report.worst_rad:.3f} rad"
    return interpolate_configurations(kin, Keyframes(np.array(times), np.array(keys)), FPS, method)


# --------------------------------------------------------------------------- flight keys from physics


def _zero_momentum_root(kin: KinematicModel, q0: np.ndarray, q1: np.ndarray, L_world: np.ndarray,
                        duration: float, steps: int = 60) -> np.ndarray:
    """Integrate the root orientation along a joint path q0 -> q1 (slerp) holding the angular momentum.

    The root position is irrelevant to the angular momentum about the CoM; joints follow the
    configuration-space interpolation; the root's angular velocity solves ``h_ang(v) = L``.
    Returns q1 with the root orientation reached.
    """
    model, data = kin.model, kin.create_data()
    keys = Keyframes(np.array([0.0, duration]), np.array([q0, q1]))
    path = interpolate_configurations(kin, keys, steps / duration).Q
    q = q0.copy()
    dt = duration / steps
    for i in range(steps):
        joints_next = path[i + 1].copy()
        joints_next[:7] = q[:7]
        v_j = pin.difference(model, q, joints_next) / dt  # joint rates; root part zero
        pin.computeCentroidalMap(model, data, q)
        Ag = data.Ag
        # angular rows: Ag[3:] (v_root + v_j) = L, with the root's angular velocity (local) unknown
        A_ang = Ag[3:, 3:6]
        omega = np.linalg.solve(A_ang, L_world - Ag[3:] @ v_j)
        v = v_j.copy()
        v[3:6] = omega
        q = pin.integrate(model, q, v * dt)
        q[7:] = path[i + 1][7:]
    return q


def place_flight_key(kin: KinematicModel, q_takeoff: np.ndarray, t_takeoff: float, com_velocity: np.ndarray,
                     q_pose: np.ndarray, t_key: float, L_world: np.ndarray, q_prev: np.ndarray,
                     t_prev: float) -> np.ndarray:
    """Put a flight pose where the ballistic CoM and the held angular momentum say it must be."""
    q = _zero_momentum_root(kin, q_prev, q_pose, L_world, t_key - t_prev)
    c0 = com(kin, q_takeoff)
    dt = t_key - t_takeoff
    c_target = c0 + com_velocity * dt + 0.5 * np.array([0.0, -G, 0.0]) * dt * dt
    q[0:3] += c_target - com(kin, q)
    return q


# --------------------------------------------------------------------------- the motions


def vertical_jump(kin: KinematicModel | None = None) -> Motion:
    """Stand, crouch, push onto the toes, fly (a small tuck at the apex), land on the toes, recover."""
    kin = kin or humanoid()
    P = Poser(kin)
    x = P.hip_offset["Left"][0]
    flat = (Foot("Left", "flat", (x, 0, 0)), Foot("Right", "flat", (-x, 0, 0)))
    up_arms = arms(down=1.2, elbow=0.3)
    mid_foot = 0.06
    stand = balance(kin, lambda z: P.key((0, z), Rx(0.0), flat, stance="Left", knee=0.1, upper={**up_arms}), mid_foot)
    crouch = balance(kin, lambda z: P.key((0, z), Rx(0.75), flat, stance="Left", knee=0.85, upper={
        "Spine": Rx(0.1), **arms(down=1.2, forward_left=-0.5, forward_right=-0.5, elbow=0.3)}), 0.11, -0.12)
    # toe-off: heels up 30 deg, toes flat on the ground under the toe joints
    zt = P.toe_offset[2]
    toes = (Foot("Left", "toe", (x, 0, zt), pitch=0.5), Foot("Right", "toe", (-x, 0, zt), pitch=0.5))
    # on the toes the centre of pressure must stay between the ball line and the toe tips, close to
    # the ball line (the toe joint is weak): the centre of mass goes there and stays there in flight
    ball_z = zt - (P.toe_height - 0.0) * np.sin(0.5) + 0.004
    push = balance(kin, lambda z: P.key((0, z), Rx(0.05), toes, stance="Left", knee=0.12, upper={
        "Spine": Rx(0.0), **arms(down=0.6, forward_left=0.6, forward_right=0.6, elbow=0.2)}), ball_z, 0.03)
    land = push.copy()
    t = [f / FPS for f in (0, 12, 21, 31, 40, 51)]
    flight = t[3] - t[2]
    vy = 0.5 * G * flight
    tuck_pose = P.configuration(push[:3] + P.root_rest, Rotation.from_quat(push[3:7]), {
        **_joints_of(P, push), "Spine": Rx(0.0), **arms(down=0.5, forward_left=0.7, forward_right=0.7, elbow=0.3)})
    t_apex = 0.5 * (t[2] + t[3])
    apex = place_flight_key(kin, push, t[2], np.array([0.0, vy, 0.0]), tuck_pose, t_apex, np.zeros(3), push, t[2])
    absorb = balance(kin, lambda z: P.key((0, z), Rx(0.6), flat, stance="Left", knee=0.75, upper={
        "Spine": Rx(0.05), **arms(down=1.0, forward_left=0.3, forward_right=0.3, elbow=0.4)}), 0.11, -0.09)
    times = [t[0], t[1], t[2], t_apex, t[3], t[4], t[5]]
    keys = [stand, crouch, push, apex, land, absorb, stand]
    return motion_from_keys(kin, times, keys)


def place_com(kin: KinematicModel, build, target_xz: tuple[float, float], start_xz: tuple[float, float]) -> np.ndarray:
    """The key ``build(root_xz)`` whose centre of mass has the given horizontal position (fixed point)."""
    xz = np.array(start_xz, dtype=float)
    for _ in range(20):
        q = build(tuple(xz))
        c = com(kin, q)
        err = np.array(target_xz) - c[[0, 2]]
        if np.abs(err).max() < 1e-5:
            break
        xz += err
    return q


def walk(kin: KinematicModel | None = None, steps: int = 2, bob_m: float = 0.02, sink_m: float = 0.01,
         key_frames: tuple[int, ...] = (0, 4, 8, 12), trail_pitch: float = 0.45, stride: float = 0.55) -> Motion:
    """A walk of ``steps`` steps at about 1 m/s, five keys per step.

    Per step of the stance foot S (16 frames): heel strike (S on its heel, the other foot W on its
    toes behind), loading (S flat, W leaving the ground), mid-stance (W passing), late stance (S
    still flat, W reaching), push-off (S on its toes); then W's heel strike starts the next step.
    The poses are chosen by hand; the keys' centre of mass is put where a linear inverted pendulum
    over a centre of pressure rolling from heel to ball (the textbook model of walking) has it, so
    that the keys can be kept.
    """
    kin = kin or humanoid()
    P = Poser(kin)
    foot_x = 0.06

    step_frames = 16
    T = step_frames / FPS
    L = P._foot_length()
    zt = P.toe_offset[2]
    keys, times = [], []
    sides = ("Left", "Right")
    z = 0.0  # flat ankle position of the current stance foot
    upper = {"Spine": Rx(0.04)}
    omega = np.sqrt(G / 0.95)
    # centre of pressure (ahead of the stance ankle): rolls from behind the ankle to the ball line
    # while the foot is flat, then stays on the ball line once the heel has lifted
    t_heel = key_frames[3] / FPS - T / 2

    def cop(tau: float) -> float:
        return float(np.interp(tau, [-T / 2, t_heel, T / 2], [-0.02, zt - 0.002, zt + 0.005]))

    def shoot(c0: float, v0: float, until: float, n: int = 400) -> tuple[float, float]:
        c, v, tau = c0, v0, -T / 2
        dt = (until + T / 2) / n
        ch, sh = np.cosh(omega * dt), np.sinh(omega * dt)
        for _ in range(n):
            p = cop(tau + 0.5 * dt)
            c, v = p + (c - p) * ch + v * sh / omega, (c - p) * omega * sh + v * ch
            tau += dt
        return c, v

    # periodic gait: c(T/2) = c(-T/2) + stride and v(T/2) = v(-T/2) (linear in the start state)
    base = np.array(shoot(0.0, 0.0, T / 2))
    dc = np.array(shoot(1.0, 0.0, T / 2)) - base
    dv = np.array(shoot(0.0, 1.0, T / 2)) - base
    A = np.column_stack([dc - [1.0, 0.0], dv - [0.0, 1.0]])
    c_start, v_start = np.linalg.solve(A, np.array([stride, 0.0]) - base)

    def side_x(side: str) -> float:
        return foot_x if side == "Left" else -foot_x

    def pendulum(px: float, ankle_z: float, tau: float) -> tuple[float, float]:
        cz = ankle_z + (shoot(c_start, v_start, tau)[0] if tau > -T / 2 else c_start)
        cx = px * (1.0 - np.cosh(omega * tau) / np.cosh(omega * T / 2))
        return cx, cz

    # the lowest pelvis height: the heel-strike double stance with both legs just reaching
    low = min(P.root_height_for_knee(f.side, (0.0, -stride / 2 + 0.03), Rx(0.0), f, 0.1) for f in (
        Foot("Left", "heel", (foot_x, 0, -0.25 * L), pitch=-0.25), Foot("Right", "toe", (-foot_x, 0, -stride + zt),
                                                                           pitch=0.45)))
    for s_index in range(steps + 1):
        st, sw = sides[s_index % 2], sides[(s_index + 1) % 2]
        xs, xw = side_x(st), side_x(sw)
        swing = 0.2 * np.sign(xs)  # arms swing against the legs
        t0 = s_index * T
        def swing_z(f: int, z: float = z) -> float:
            """The swing ankle moves at a steady pace from behind (toe-off) to ahead (heel strike)."""
            return z - 0.88 * stride + 1.76 * stride * f / step_frames

        specs = [
            ((Foot(st, "heel", (xs, 0, z - 0.25 * L), pitch=-0.25),
              Foot(sw, "toe", (xw, 0, z - stride + zt), pitch=trail_pitch)),
             arms(forward_left=-swing, forward_right=swing)),
            ((Foot(st, "flat", (xs, 0, z)), Foot(sw, "free", (xw, 0.2, swing_z(3)), pitch=0.6)),
             arms(forward_left=-0.6 * swing, forward_right=0.6 * swing)),
            ((Foot(st, "flat", (xs, 0, z)), Foot(sw, "free", (xw, 0.16, swing_z(7)), pitch=0.35)),
             arms(forward_left=-0.1 * swing, forward_right=0.1 * swing)),
            ((Foot(st, "flat", (xs, 0, z)), Foot(sw, "free", (xw, 0.12, swing_z(12)), pitch=0.15)),
             arms(forward_left=0.4 * swing, forward_right=-0.4 * swing)),
            ((Foot(st, "toe", (xs, 0, z + zt), pitch=0.25), Foot(sw, "free", (xw, 0.11, swing_z(14)),
                                                               pitch=-0.05)),
             arms(forward_left=0.8 * swing, forward_right=-0.8 * swing)),
        ]
        n_keys = 1 if s_index == steps else len(key_frames)
        for j in range(n_keys):
            feet, arm = specs[j]

            tau = key_frames[j] / FPS - T / 2
            target = pendulum(xs, z, tau)

            # the pelvis sinks smoothly towards double support (vertical acceleration well below g)
            bob = 0.5 * (1.0 + np.cos(2.0 * np.pi * tau / T))

            def build(xz, feet=feet, arm=arm, bob=bob):
                reach = min(P.root_height_for_knee(f.side, xz, Rx(0.0), f, 0.1) for f in feet)
                return P.key(xz, Rx(0.0), feet, stance=feet[0].side, knee=0.1, upper={**upper, **arm},
                             root_height=min(reach, low - sink_m + bob_m * bob))

            keys.append(place_com(kin, build, target, (target[0], target[1] - 0.02)))
            times.append(t0 + key_frames[j] / FPS)
        z += stride
    return motion_from_keys(kin, times, keys)


def stand_up(kin: KinematicModel | None = None) -> tuple[Motion, tuple[ContactPoint, ...]]:
    """Rise from a chair: seated, lean forward, seat-off, rising, standing.

    Returns the motion and the seat contact points (under each thigh, on a seat at the seated
    key's height) to add to the foot points. Once the seat is left the centre of mass is kept over
    the feet, as people do when they stand up slowly.
    """
    kin = kin or humanoid()
    P = Poser(kin)
    x = P.hip_offset["Left"][0]
    flat = (Foot("Left", "flat", (x, 0, 0.0)), Foot("Right", "flat", (-x, 0, 0.0)))
    mid_foot = 0.07
    root_seated = (0.0, -P.L1 + 0.02)
    y_seat = P.root_height_for_knee("Left", root_seated, Rx(0.0), flat[0], 0.5 * np.pi)
    seated = P.key(root_seated, Rx(0.05), flat, stance="Left", knee=0.5 * np.pi, root_height=y_seat,
                   upper={"Spine": Rx(0.05), **arms(down=1.3, forward_left=0.3, forward_right=0.3, elbow=0.9)})
    lean = P.key(root_seated, Rx(0.4), flat, stance="Left", knee=0.5 * np.pi, root_height=y_seat,
                 upper={"Spine": Rx(0.3), **arms(down=1.3, forward_left=0.8, forward_right=0.8, elbow=0.6)})
    seat_off = balance(kin, lambda z: P.key((0.0, z), Rx(0.8), flat, stance="Left", knee=1.2, upper={
        "Spine": Rx(0.4), **arms(down=1.3, forward_left=0.9, forward_right=0.9, elbow=0.5)}), mid_foot, -0.3)
    rising = balance(kin, lambda z: P.key((0.0, z), Rx(0.4), flat, stance="Left", knee=0.8, upper={
        "Spine": Rx(0.2), **arms(down=1.3, forward_left=0.5, forward_right=0.5, elbow=0.4)}), mid_foot, -0.1)
    standing = balance(kin, lambda z: P.key((0.0, z), Rx(0.0), flat, stance="Left", knee=0.1, upper={
        **arms()}), mid_foot, 0.0)
    times = [f / FPS for f in (0, 15, 27, 39, 54)]
    motion = motion_from_keys(kin, times, [seated, lean, seat_off, rising, standing])
    # seat points under the thighs, in the thigh frames, at the seated key's height
    data = kin.create_data()
    pin.framesForwardKinematics(kin.model, data, seated)
    points = []
    for side in ("Left", "Right"):
        fid = int(kin.frame_ids[kin.character.index(f"{side}UpLeg")])
        T = data.oMf[fid]
        for frac, name in ((0.15, "seat_back"), (0.45, "seat_front")):
            local = np.array([0.0, -frac * P.L1, -0.07])
            points.append((f"{side}UpLeg.{name}", f"{side}UpLeg", local, float((T.act(local))[1])))
    # each point rests on the seat at its own height in the seated key (the thighs are not quite level)
    return motion, tuple(ContactPoint(n, link, local, surface_m=height) for n, link, local, height in points)


from modan_usd.solvers.motion.example_backflip import backflip  # noqa: E402, F401  (built from the helpers above)
