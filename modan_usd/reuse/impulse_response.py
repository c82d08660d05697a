"""The body's response to an impulse: tracking dynamics toward the original motion, contacts held.

The perturbed motion is ``q_i = q0_i (+) b(t_i) delta_i`` (``pin.integrate``) with
``q0`` the original motion and ``delta`` (nv) a deviation that obeys, from the
hit frame on, the linearized tracking dynamics (``docs/impulse.md``)::

    M(q) delta'' + Kd delta' + Kp delta = 0,      delta(t0) = 0,  delta'(t0+) = dv
    kp_j = w_j omega^2 M_jj,  kd_j = 2 zeta omega sqrt(w_j) M_jj,  omega = 1 / tau

``w_j`` the stiffness weight of the link owning coordinate ``j`` (stiffer joints
track harder; every coordinate gets damping ratio ``zeta``). Integrated by
implicit Euler with the planted contact points held at their original
positions (a constrained step, then one Gauss-Newton projection), and
blended out: ``b = 1`` until ``fade_start_s`` after the hit, then a cosine ramp
to 0 at ``return_s``, so the motion is exactly the original from there on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_factor

from modan_usd.character.pinocchio_model import KinematicModel
from modan_usd.errors import InputError
from modan_usd.reuse.impulse import ImpulseJump, constrained_solve, impulse_jump, points_jacobian
from modan_usd.solvers.motion.contacts import ContactSchedule, detect_contacts

RETURN_TOLERANCE_M = 0.01


@dataclass(frozen=True)
class ResponseSettings:
    """Gains and timing of the response.

    Attributes:
        time_constant_s: ``tau``; ``omega = 1 / tau`` is the tracking frequency of a weight-1 joint.
        damping_ratio: ``zeta`` of every coordinate (1: critically damped).
        fade_start_s: Time after the hit when the blend-out starts; default ``4 tau``.
        return_s: Time after the hit when the motion is the original again; default ``8 tau``.
        substeps: Implicit Euler steps per frame.
    """

    time_constant_s: float = 0.3
    damping_ratio: float = 1.0
    fade_start_s: float | None = None
    return_s: float | None = None
    substeps: int = 1

    def resolved(self) -> tuple[float, float]:
        """``(fade_start_s, return_s)`` with the defaults filled in, checked."""
        tau = self.time_constant_s
        if not (np.isfinite(tau) and tau > 0.0 and np.isfinite(self.damping_ratio) and self.damping_ratio > 0.0):
            raise InputError("the response needs a time constant > 0 s and a damping ratio > 0")
        if self.substeps < 1:
            raise InputError(f"substeps {self.substeps} must be >= 1")
        ret = 8.0 * tau if self.return_s is None else float(self.return_s)
        fade = min(4.0 * tau, ret) if self.fade_start_s is None else float(self.fade_start_s)
        if not (0.0 <= fade <= ret):
            raise InputError(f"the blend-out must start ({fade:g} s) between the hit and the return ({ret:g} s)")
        return fade, ret


@dataclass(frozen=True)
class ImpulseResult:
    """The perturbed motion and its measurements.

    Attributes:
        Q: (F, nq) the perturbed motion (equal to the original before the hit frame).
        frame: The hit frame.
        jump: The velocity jump at the hit frame.
        contacts: The schedule whose planted points were held.
        deviation_m: (F,) largest distance of any link origin from the original, m.
        peak_deviation_m: Largest deviation, m.
        returned_s: Measured time after the hit from which the deviation stays below 1 cm, s
            (None if it never does within the motion).
        return_s: The documented return time (the blend reaches 0), s.
        fade_start_s: Start of the blend-out after the hit, s.
        skate_mm_per_frame: Largest horizontal motion of a planted point between two planted frames, mm.
        extra_skate_mm_per_frame: Same for the difference from the original's planted points, mm.
        contact_error_m: Largest distance of a planted point from its original position, m.
    """

    Q: np.ndarray
    frame: int
    jump: ImpulseJump
    contacts: ContactSchedule
    deviation_m: np.ndarray
    peak_deviation_m: float
    returned_s: float | None
    return_s: float
    fade_start_s: float
    skate_mm_per_frame: float
    extra_skate_mm_per_frame: float
    contact_error_m: float


def gains(kin: KinematicModel, M: np.ndarray, settings: ResponseSettings) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal PD gains ``(kp, kd)`` (nv,) from the stiffness weights and the inertia diagonal."""
    w = stiffness_per_coordinate(kin)
    omega = 1.0 / settings.time_constant_s
    d = np.diag(M)
    return w * omega * omega * d, 2.0 * settings.damping_ratio * omega * np.sqrt(w) * d


def stiffness_per_coordinate(kin: KinematicModel) -> np.ndarray:
    """(nv,) the stiffness weight of the link owning each velocity coordinate (at least 1e-3)."""
    w = np.ones(kin.nv)
    for i, link in enumerate(kin.character.links):
        iv = int(kin.idx_v[i])
        if iv < 0:
            continue
        nv_j = int(kin.model.joints[int(kin.joint_ids[i])].nv)
        w[iv:iv + nv_j] = max(float(link.stiffness_weight), 1e-3)
    return w


def blend(s: np.ndarray, fade_start_s: float, return_s: float) -> np.ndarray:
    """The blend-out factor at times ``s`` after the hit: 1, a cosine ramp, then 0."""
    s = np.asarray(s, dtype=float)
    if return_s <= fade_start_s:
        return (s < return_s).astype(float)
    u = np.clip((s - fade_start_s) / (return_s - fade_start_s), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * u))


def apply_impulse(kin: KinematicModel, Q0: np.ndarray, fps: float, link: str, time_s: float,
                  impulse_Ns: np.ndarray, point_local_m: np.ndarray | None = None,
                  contacts: ContactSchedule | None = None,
                  settings: ResponseSettings | None = None) -> ImpulseResult:
    """Hit a moving character and let it respond and return to its motion.

    Args:
        kin: The kinematic model.
        Q0: (F, nq) the original motion, frame ``i`` at ``times_s[0] + i / fps`` with times from 0.
        fps: Frames per second.
        link: Name of the hit link.
        time_s: Impact time, s from the first frame (rounded to the nearest frame).
        impulse_Ns: (3,) impulse, world axes, N s.
        point_local_m: (3,) hit point in the link frame, m (default its centre of mass).
        contacts: Planted points per frame (default detected: :func:`detect_contacts`).
        settings: Gains and timing.

    Returns:
        The perturbed motion and its measurements.

    Raises:
        InputError: Unknown link, time outside the motion, bad numbers.
    """
    settings = settings or ResponseSettings()
    fade_start, return_s = settings.resolved()
    Q0 = np.atleast_2d(np.asarray(Q0, dtype=float))
    F = Q0.shape[0]
    if F < 2:
        raise InputError(f"an impulse needs a motion of at least 2 frames; got {F}")
    kin.character.index(link)
    duration = (F - 1) / fps
    if not (np.isfinite(time_s) and -0.5 / fps <= time_s <= duration + 0.5 / fps):
        raise InputError(f"impulse time {time_s:g} s is outside the motion (0-{duration:g} s)")
    k0 = int(np.clip(round(time_s * fps), 0, F - 1))
    contacts = detect_contacts(kin, Q0, fps) if contacts is None else contacts
    if contacts.n_frames != F:
        raise InputError(f"contact schedule has {contacts.n_frames} frames; the motion has {F}")
    points = contacts.points
    planted = contacts.planted
    model = kin.model
    data = kin.create_data()
    h = 1.0 / (fps * settings.substeps)

    def planted_at(i: int) -> list:
        return [points[p] for p in np.flatnonzero(planted[i])]

    jump = impulse_jump(kin, Q0[k0], link, impulse_Ns, point_local_m, planted_at(k0), data)
    delta = np.zeros((F, kin.nv))
    d, u = np.zeros(kin.nv), jump.dv.copy()
    for i in range(k0, F - 1):
        pts = planted_at(i + 1)
        for sub in range(settings.substeps):
            # base configuration at the end of this substep (along the frame's tangent step)
            frac = (sub + 1) / settings.substeps
            base = Q0[i + 1] if sub == settings.substeps - 1 else pin.interpolate(model, Q0[i], Q0[i + 1], frac)
            q = pin.integrate(model, base, d)
            M = np.array(pin.crba(model, data, q))
            M = np.triu(M) + np.triu(M, 1).T
            kp, kd = gains(kin, M, settings)
            factor = cho_factor(M + np.diag(h * kd + h * h * kp))
            b = M @ u - h * kp * d
            Jc = _constraint(kin, data, base, d, pts)[1] if pts else np.zeros((0, kin.nv))
            u, _ = constrained_solve(factor, Jc, b, np.zeros(Jc.shape[0]))  # planted points: no velocity
            d = d + h * u
            if pts:  # and no position error: where the original has them on this (sub)frame
                d = _project(kin, data, base, d, pts, _positions(kin, data, base, pts))
        delta[i + 1] = d
    s = (np.arange(F) - k0) / fps
    weight = np.where(s >= 0.0, blend(s, fade_start, return_s), 0.0)
    Q = Q0.copy()
    for i in range(k0, F):
        if weight[i] == 0.0:
            continue
        di = weight[i] * delta[i]
        pts = planted_at(i)
        if pts and weight[i] < 1.0:
            di = _project(kin, data, Q0[i], di, pts, _positions(kin, data, Q0[i], pts))
        Q[i] = pin.integrate(model, Q0[i], di)
    return _measure(kin, Q0, Q, fps, k0, jump, contacts, fade_start, return_s)


def _positions(kin: KinematicModel, data: pin.Data, q: np.ndarray, pts: list) -> np.ndarray:
    pin.computeJointJacobians(kin.model, data, q)
    pin.updateFramePlacements(kin.model, data)
    return points_jacobian(kin, data, pts)[0]


def _constraint(kin: KinematicModel, data: pin.Data, base: np.ndarray, d: np.ndarray,
                pts: list) -> tuple[np.ndarray, np.ndarray]:
    """Planted point positions at ``base (+) d`` and their Jacobian with respect to ``d``."""
    q = pin.integrate(kin.model, base, d)
    pin.computeJointJacobians(kin.model, data, q)
    pin.updateFramePlacements(kin.model, data)
    p, J = points_jacobian(kin, data, pts)
    return p, J @ pin.dIntegrate(kin.model, base, d, pin.ArgumentPosition.ARG1)


def _project(kin: KinematicModel, data: pin.Data, base: np.ndarray, d: np.ndarray, pts: list,
             targets: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Gauss-Newton steps (inertia-weighted, minimum norm) putting the planted points on their targets."""
    for _ in range(iterations):
        p, J = _constraint(kin, data, base, d, pts)
        e = (p - targets).ravel()
        if np.abs(e).max() < 1e-9:
            break
        M = np.array(pin.crba(kin.model, data, pin.integrate(kin.model, base, d)))
        M = np.triu(M) + np.triu(M, 1).T
        step, _ = constrained_solve(cho_factor(M), J, np.zeros(kin.nv), -e)
        d = d + step
    return d


def _measure(kin: KinematicModel, Q0: np.ndarray, Q: np.ndarray, fps: float, k0: int, jump: ImpulseJump,
             contacts: ContactSchedule, fade_start: float, return_s: float) -> ImpulseResult:
    from modan_usd.solvers.motion.contacts import contact_positions

    origins0, origins = _origins(kin, Q0), _origins(kin, Q)
    dev = np.linalg.norm(origins - origins0, axis=-1).max(axis=1)
    above = np.flatnonzero(dev >= RETURN_TOLERANCE_M)
    returned = None
    if above.size == 0:
        returned = 0.0
    elif above[-1] < len(dev) - 1:
        returned = float((above[-1] + 1 - k0) / fps)
    C, C0 = contact_positions(kin, Q, contacts.points), contact_positions(kin, Q0, contacts.points)
    up = kin.character.up_vector
    both = contacts.planted[1:] & contacts.planted[:-1]

    def horizontal(X: np.ndarray) -> np.ndarray:
        step = np.diff(X, axis=0)
        return np.linalg.norm(step - (step @ up)[..., None] * up, axis=-1)

    skate = float(horizontal(C)[both].max() * 1000.0) if both.any() else 0.0
    extra = float(horizontal(C - C0)[both].max() * 1000.0) if both.any() else 0.0
    err = float(np.linalg.norm(C - C0, axis=-1)[contacts.planted].max()) if contacts.planted.any() else 0.0
    return ImpulseResult(Q=Q, frame=k0, jump=jump, contacts=contacts, deviation_m=dev,
                         peak_deviation_m=float(dev.max()), returned_s=returned, return_s=return_s,
                         fade_start_s=fade_start, skate_mm_per_frame=skate, extra_skate_mm_per_frame=extra,
                         contact_error_m=err)


def _origins(kin: KinematicModel, Q: np.ndarray) -> np.ndarray:
    """(F, n_links, 3) world positions of every link's joint origin."""
    data = kin.create_data()
    out = np.empty((Q.shape[0], len(kin.character.links), 3))
    for f, q in enumerate(Q):
        pin.framesForwardKinematics(kin.model, data, q)
        for k, fid in enumerate(kin.frame_ids):
            out[f, k] = data.oMf[int(fid)].translation
    return out
