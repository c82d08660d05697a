"""The backflip test motion: nine keys placed from the physics of a standing back tuck.

A 1.75 m, 70 kg body with the preset's torque limits can turn once in the
air only if the stance phases do their share, so the keys follow a centroidal
plan instead of being posed by eye:

* **Push** (crouch to take-off, ``T_p``): the centre of mass starts at rest at
  the bottom of a deep counter-movement and leaves at the flight's take-off
  velocity ``v``. With a push that grows through the stance,
  ``c''(s) ~ s^n`` (``s = t / T_p``), ``c(s) = c_0 + v T_p s^{n+2} / (n+2)``: the
  crouch is ``d = v T_p / (n + 2)`` below the take-off key and the mid-push key
  on that curve. The trunk turns back from leaning forward to leaning back and
  the arms swing forward and up, so the backward angular momentum builds over
  the whole push (the ground force passes in front of the centre of mass)
  instead of at the take-off key.
* **Flight**: the centre of mass on the parabola from take-off to touch-down,
  the centroidal angular momentum ``L`` constant, chosen by shooting so that the
  body turns exactly once; a tight tuck (hips and knees flexed, hands on the
  shins) lowers the inertia and the rate the turn needs.
* **Landing** (touch-down to the bottom of the absorption, ``T_a``): the centre
  of mass decelerates from the touch-down velocity ``v_td`` to rest with a
  braking force that fades, ``c''(s) ~ (1 - s)^n``, over ``d = |v_td| T_a / (n + 2)``;
  the body lands leaning forward and is still turning back, so the trunk
  comes up while the rotation is braked. A slow rise to standing follows.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.solvers.motion.configuration import interpolate_configurations
from modan_usd.solvers.motion.examples import (
    FPS,
    Foot,
    G,
    Poser,
    Rx,
    arms,
    balance,
    com,
    humanoid,
    motion_from_keys,
    place_flight_key,
    secant_root,
)
from modan_usd.solvers.motion.keyframes import Keyframes, Motion

# key frames (30 fps): stand, crouch, mid-push, take-off, tuck, tuck, touch-down, absorbed, standing
FRAMES = (0, 14, 19, 24, 29, 35, 42, 49, 64)
CROUCH_COM_M = 0.78  # centre-of-mass height at the bottom of the counter-movement
METHOD = "linear"
TAKEOFF_ACCEL = 12.0  # vertical CoM acceleration as the feet leave (the push fades), m/s^2
BRAKE_EXPONENT = 1.2  # n of the braking profile c'' ~ (1 - s)^n


def _at_height(kin: KinematicModel, build, height_m: float, knee0: float, z_com: float, z0: float) -> np.ndarray:
    """The key ``build(knee, root_z)`` with its centre of mass at ``(height_m, z_com)`` (secant on the knee)."""

    def at(knee: float) -> np.ndarray:
        return balance(kin, lambda z: build(knee, z), z_com, z0)

    return at(secant_root(lambda knee: com(kin, at(knee))[1] - height_m, knee0, knee0 + 0.1))


def push_profile(v_mps: float, T_s: float, d_m: float, end_accel_mps2: float):
    """The push's vertical CoM path from rest: ``c''(s) = a_0 + a_1 s + a_2 s^2`` on ``s = t / T`` in [0, 1].

    The three coefficients give the take-off velocity ``v`` (``T int c'' ds = v``), the travel ``d``
    (``T^2 int (1 - s) c'' ds = d``) and the acceleration as the feet leave (``c''(1)``, the push
    fading). Returns ``s -> c(s) - c(0)``, m.
    """
    A = np.array([[1.0, 1.0, 1.0], [1.0, 1 / 2, 1 / 3], [1 / 2, 1 / 6, 1 / 12]])
    a0, a1, a2 = np.linalg.solve(A, [end_accel_mps2, v_mps / T_s, d_m / T_s**2])
    return lambda s: T_s**2 * (a0 * s**2 / 2 + a1 * s**3 / 6 + a2 * s**4 / 12)


def backflip(kin: KinematicModel | None = None) -> Motion:
    """A standing back tuck from nine keys (see the module docstring for where each key comes from)."""
    kin = kin or humanoid()
    P = Poser(kin)
    x = P.hip_offset["Left"][0]
    flat = (Foot("Left", "flat", (x, 0, 0)), Foot("Right", "flat", (-x, 0, 0)))
    zt = P.toe_offset[2]
    toes = (Foot("Left", "toe", (x, 0, zt), pitch=0.45), Foot("Right", "toe", (-x, 0, zt), pitch=0.45))
    t = {
        name: f / FPS
        for name, f in zip(
            ("stand", "crouch", "mid", "off", "tuck1", "tuck2", "land", "absorb", "up"), FRAMES, strict=True
        )
    }
    stand = balance(kin, lambda z: P.key((0, z), Rx(0.0), flat, stance="Left", knee=0.1, upper={**arms()}), 0.06)
    takeoff = balance(
        kin,
        lambda z: P.key(
            (0, z),
            Rx(-0.3),
            toes,
            stance="Left",
            knee=0.1,
            upper={"Spine": Rx(-0.1), **arms(down=1.1, forward_left=1.5, forward_right=1.5, elbow=0.2)},
        ),
        zt - 0.07,
        0.0,
    )
    # the flight: touch-down pose first (its height fixes the parabola)
    land_lean = 0.5
    land = balance(
        kin,
        lambda z: P.key(
            (0, z),
            Rx(land_lean),
            flat,
            stance="Left",
            knee=0.35,
            upper={"Spine": Rx(0.2), **arms(down=0.6, forward_left=1.0, forward_right=1.0, elbow=0.3)},
        ),
        0.13,
        -0.1,
    )
    c_off, c_land = com(kin, takeoff), com(kin, land)
    flight = t["land"] - t["off"]
    v_com = (c_land - c_off) / flight + np.array([0.0, 0.5 * G * flight, 0.0])
    # the push: crouch at rest d below take-off, mid-push on the curve c(s) = c0 + v T s^(n+2) / (n+2)
    T_p = t["off"] - t["crouch"]
    y_crouch = CROUCH_COM_M
    push = push_profile(v_com[1], T_p, c_off[1] - y_crouch, TAKEOFF_ACCEL)
    y_mid = y_crouch + push((t["mid"] - t["crouch"]) / T_p)

    def crouch_build(knee: float, z: float) -> np.ndarray:
        return P.key(
            (0, z),
            Rx(1.1),
            flat,
            stance="Left",
            knee=knee,
            upper={"Spine": Rx(0.15), **arms(down=1.1, forward_left=-0.9, forward_right=-0.9, elbow=0.2)},
        )

    def mid_build(knee: float, z: float) -> np.ndarray:
        return P.key(
            (0, z),
            Rx(0.85),
            flat,
            stance="Left",
            knee=knee,
            upper={"Spine": Rx(0.05), **arms(down=1.1, forward_left=0.4, forward_right=0.4, elbow=0.2)},
        )

    crouch = _at_height(kin, crouch_build, y_crouch, 1.1, 0.05, -0.15)
    mid = _at_height(kin, mid_build, y_mid, 0.9, 0.05, -0.1)
    # the landing: braked to rest d below touch-down
    v_td = v_com[1] - G * flight
    T_a, m = t["absorb"] - t["land"], BRAKE_EXPONENT
    y_absorb = c_land[1] - abs(v_td) * T_a / (m + 2)

    def absorb_build(knee: float, z: float) -> np.ndarray:
        return P.key(
            (0, z),
            Rx(1.05),
            flat,
            stance="Left",
            knee=knee,
            upper={"Spine": Rx(0.3), **arms(down=0.9, forward_left=0.8, forward_right=0.8, elbow=0.4)},
        )

    absorb = _at_height(kin, absorb_build, y_absorb, 1.0, 0.07, -0.12)
    up = balance(kin, lambda z: P.key((0, z), Rx(0.0), flat, stance="Left", knee=0.1, upper={**arms()}), 0.06)
    # tucked: hips and knees flexed, hands on the shins
    tuck = P.configuration(
        P.root_rest,
        Rx(0.0),
        {
            "Spine": Rx(0.6),
            **arms(down=1.2, forward_left=1.3, forward_right=1.3, elbow=1.3),
            **{f"{side}UpLeg": Rx(-2.05) for side in ("Left", "Right")},
            **{f"{side}Leg": 2.3 for side in ("Left", "Right")},
            **{f"{side}Foot": Rx(0.5) for side in ("Left", "Right")},
        },
    )
    # the first tuck key is three quarters of the way from the take-off pose into the tuck, so that the
    # joints slow into the tuck over two segments instead of stopping at one key
    partial = interpolate_configurations(kin, Keyframes(np.array([0.0, 1.0]), np.array([takeoff, tuck])), 4.0).Q[3]
    flight_times = (t["tuck1"], t["tuck2"], t["land"])

    def flight_keys(L: float) -> list[np.ndarray]:
        out, prev, t_prev = [], takeoff, t["off"]
        for t_key, pose in zip(flight_times, (partial, tuck, land), strict=True):
            q = place_flight_key(kin, takeoff, t["off"], v_com, pose, t_key, np.array([L, 0.0, 0.0]), prev, t_prev)
            out.append(q)
            prev, t_prev = q, t_key
        return out

    def miss(L: float) -> float:
        """Pitch left over at touch-down (rad): the landing key's orientation minus one full back turn."""
        end = flight_keys(L)[-1]
        return float((Rotation.from_quat(end[3:7]) * Rotation.from_quat(land[3:7]).inv()).as_rotvec()[0])

    a, b = -35.0, -45.0
    fa, fb = miss(a), miss(b)
    for _ in range(12):
        if abs(fb) < 1e-7 or fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        fb = miss(b)
    tuck1, tuck2, _ = flight_keys(b)
    keys = [stand, crouch, mid, takeoff, tuck1, tuck2, land, absorb, up]
    return motion_from_keys(kin, list(t.values()), keys, METHOD)
