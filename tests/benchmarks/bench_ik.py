"""Benchmark: one-operation posing against pin-pink and mink on the same character and tasks.

Scenario (all solvers): the 54-DOF humanoid preset (1.75 m, 70 kg) in its
rest T-pose, both feet pinned in 6-D at their rest placements, the left hand
dragged 30 cm (direction ``(-0.12, 0, 0.275)``, forward and inwards), joint
ranges active. "Converged" means, for every solver, with the same check on
its own kinematics after each iteration: both feet within 1e-4 m and 1e-3 rad
of their pins, the hand within 1e-4 m of its target. Afterwards every final
pose is converted to a MODAN configuration and checked again with Pinocchio,
including the joint ranges (rotation-vector box of every spherical joint,
angle of every revolute joint): ``limits_violated`` counts coordinates out of
range by more than 1e-6 rad, ``max_violation_rad`` gives the worst.

Rows (``name``): ``modan-drag``, ``pink-drag``, ``mink-drag``: time to converge
one 30 cm drag from the rest pose; ``modan-seq30``, ``pink-seq30``,
``mink-seq30``: a 30-frame drag (1 cm per frame, each frame converged and
warm-started from the previous one), total time. Each row has ``median_s``,
``min_s``, ``max_s``, ``n`` and extra fields; a solver that is not installed
gives a row with ``skipped``.

Competitors: pink solves a QP per iteration on the same ``pin.Model``
(``pink.Configuration``); mink on a MuJoCo model generated from the same
character (:func:`character_mjcf`: same bodies, joint placements, masses and
inertias; ball joints for spherical joints, hinges with ranges for revolute
ones). Neither handles a box on a ball joint's rotation vector, so both get
:class:`RotvecBoxLimit`-style limits (``G dq <= h`` from ``Jlog3``, exactly the
linearisation MODAN uses) next to their own configuration limit. Each is
tuned by a small grid over QP solver, damping and limit gain; the fastest
setting that converges with the ranges held is reported (``tuning``).

The solvers are timed round-robin in blocks (10 drags or 5 sequences of one
solver, after an untimed call, then the next solver) so that a busy machine
slows them alike while each block runs with warm caches. Run: ``modan bench ik`` or
``python -m tests.benchmarks.bench_ik [--json] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import KinematicModel, build_model, link_placements
from modan_usd.solvers.ik import Drag, DragSession, IkOptions, Pin

POS_TOL_M = 1e-4
ROT_TOL_RAD = 1e-3
DRAG_M = 0.30
DIRECTION = np.array([-0.12, 0.0, 0.275])
FRAMES = 30
MAX_ITERATIONS = 200
LIMIT_REPORT_TOL_RAD = 1e-6


# -- scenario ---------------------------------------------------------------------------------------------------
class Scenario:
    """The character, its rest pose, the pins and the drag targets."""

    def __init__(self) -> None:
        self.character = build_humanoid(54, 1.75, 70.0)
        self.kin: KinematicModel = build_model(self.character)
        self.q0 = self.kin.neutral()
        T = link_placements(self.kin, self.q0)
        self.feet = ("LeftFoot", "RightFoot")
        self.hand = "LeftHand"
        self.T_feet = {name: T[self.character.index(name)] for name in self.feet}
        self.p_hand0 = T[self.character.index(self.hand)][:3, 3].copy()
        step = DIRECTION / np.linalg.norm(DIRECTION) * DRAG_M
        self.target = self.p_hand0 + step
        self.sequence = [self.p_hand0 + step * (k + 1) / FRAMES for k in range(FRAMES)]
        self.limits = _limit_table(self.kin)

    def errors(self, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
        """Worst position (m) and orientation (rad) error of a MODAN configuration."""
        T = link_placements(self.kin, q)
        pos = float(np.linalg.norm(T[self.character.index(self.hand)][:3, 3] - target))
        rot = 0.0
        for name in self.feet:
            Tf = T[self.character.index(name)]
            pos = max(pos, float(np.linalg.norm(Tf[:3, 3] - self.T_feet[name][:3, 3])))
            rot = max(rot, float(np.linalg.norm(pin.log3(self.T_feet[name][:3, :3].T @ Tf[:3, :3]))))
        return pos, rot

    def violations(self, q: np.ndarray) -> tuple[int, float]:
        """Limit coordinates out of range by more than 1e-6 rad, and the worst excess (rad)."""
        v = pin.difference(self.kin.model, self.q0, q)
        c = v[self.limits["v_index"]]
        excess = np.maximum(self.limits["low"] - c, c - self.limits["high"])
        return int(np.sum(excess > LIMIT_REPORT_TOL_RAD)), float(max(0.0, excess.max()))


def _limit_table(kin: KinematicModel) -> dict[str, np.ndarray]:
    low, high, v_index, sph = [], [], [], []
    for i, link in enumerate(kin.character.links):
        if link.joint_type == "spherical":
            sph.append(i)
        if link.joint_type in ("spherical", "revolute"):
            n = 3 if link.joint_type == "spherical" else 1
            low += list(link.limit_low_rad)
            high += list(link.limit_high_rad)
            v_index += list(range(int(kin.idx_v[i]), int(kin.idx_v[i]) + n))
    return {"low": np.array(low), "high": np.array(high), "v_index": np.array(v_index, dtype=int),
            "spherical": np.array(sph, dtype=int)}


# -- shared limit maths for the competitors ---------------------------------------------------------------------
def quat_xyzw_to_rotvec(quats: np.ndarray) -> np.ndarray:
    """(n, 4) x, y, z, w quaternions -> (n, 3) principal rotation vectors."""
    w = quats[:, 3]
    sign = np.where(w < 0.0, -1.0, 1.0)
    xyz = quats[:, :3] * sign[:, None]
    n = np.linalg.norm(xyz, axis=1)
    angle = 2.0 * np.arctan2(n, np.abs(w))
    factor = np.where(n > 1e-9, angle / np.maximum(n, 1e-300), 2.0)
    return xyz * factor[:, None]


def jlog3_batch(rotvecs: np.ndarray) -> np.ndarray:
    """(n, 3, 3) ``Jr^-1(r)`` (= ``pin.Jlog3``): ``I + [r]x / 2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [r]x^2``."""
    t = np.linalg.norm(rotvecs, axis=1)
    K = np.zeros((len(rotvecs), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -rotvecs[:, 2], rotvecs[:, 1], -rotvecs[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = rotvecs[:, 2], -rotvecs[:, 1], rotvecs[:, 0]
    safe = np.maximum(t, 1e-9)
    coef = np.where(t > 1e-4, 1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)), 1.0 / 12.0)
    return np.eye(3) + 0.5 * K + coef[:, None, None] * (K @ K)


def box_inequalities(rotvecs: np.ndarray, v_cols: np.ndarray, low: np.ndarray, high: np.ndarray, nv: int,
                     gain: float) -> tuple[np.ndarray, np.ndarray]:
    """``G dq <= h`` for ``low <= r + Jlog3 dq <= high`` on every spherical joint (scaled by ``gain``)."""
    J = jlog3_batch(rotvecs)
    n = len(rotvecs)
    L = np.zeros((3 * n, nv))
    for k in range(n):
        L[3 * k:3 * k + 3, v_cols[k]:v_cols[k] + 3] = J[k]
    r = rotvecs.ravel()
    return np.vstack([L, -L]), np.concatenate([gain * (high - r), gain * (r - low)])


# -- MODAN ------------------------------------------------------------------------------------------------------
def modan_runner(sc: Scenario) -> tuple[Callable, Callable, dict]:
    options = IkOptions(position_tolerance_m=POS_TOL_M, orientation_tolerance_rad=ROT_TOL_RAD,
                        record_iterations=False)
    session = DragSession(sc.kin, sc.q0, [Pin(sc.feet[0]), Pin(sc.feet[1]), Drag(sc.hand, sc.p_hand0)], options)
    stats = {"iterations": 0}

    def drag() -> np.ndarray:
        session.reset()
        q, report = session.move(sc.target)
        stats["iterations"] = report.iterations
        return q

    def seq() -> np.ndarray:
        session.reset()
        for p in sc.sequence:
            q, _ = session.move(p)
        return q

    return drag, seq, {"tuning": "defaults; DragSession, reset (cold) before each drag; tolerances 1e-4 m, 1e-3 rad",
                       "stats": stats}


# -- pink -------------------------------------------------------------------------------------------------------
def pink_runner(sc: Scenario, solver: str, damping: float, gain: float) -> tuple[Callable, Callable, dict]:
    import pink
    from pink.limits import ConfigurationLimit, Limit

    model = sc.kin.model
    table = sc.limits
    sph_q = np.array([int(sc.kin.idx_q[i]) for i in table["spherical"]])
    sph_v = np.array([int(sc.kin.idx_v[i]) for i in table["spherical"]])
    n_sph = 3 * len(sph_q)
    low_s, high_s = table["low"][:n_sph], table["high"][:n_sph]

    class RotvecBoxLimit(Limit):
        def compute_qp_inequalities(self, configuration, dt):  # noqa: ANN001, ANN201
            quats = np.stack([configuration.q[i:i + 4] for i in sph_q])
            return box_inequalities(quat_xyzw_to_rotvec(quats), sph_v, low_s, high_s, model.nv, gain)

    data = pin.Data(model)
    configuration = pink.Configuration(model, data, sc.q0.copy())
    feet = [pink.FrameTask(name, position_cost=1.0, orientation_cost=1.0) for name in sc.feet]
    for task, name in zip(feet, sc.feet, strict=True):
        task.set_target(pin.SE3(sc.T_feet[name][:3, :3].copy(), sc.T_feet[name][:3, 3].copy()))
    hand = pink.FrameTask(sc.hand, position_cost=1.0, orientation_cost=0.0)
    tasks = [*feet, hand]
    limits = [ConfigurationLimit(model, config_limit_gain=gain), RotvecBoxLimit()]
    fids = {name: model.getFrameId(name) for name in (*sc.feet, sc.hand)}

    def converged(target: np.ndarray) -> bool:
        d = configuration.data
        if np.linalg.norm(d.oMf[fids[sc.hand]].translation - target) > POS_TOL_M:
            return False
        for name in sc.feet:
            M = d.oMf[fids[name]]
            T = sc.T_feet[name]
            if np.linalg.norm(M.translation - T[:3, 3]) > POS_TOL_M:
                return False
            if np.linalg.norm(pin.log3(T[:3, :3].T @ M.rotation)) > ROT_TOL_RAD:
                return False
        return True

    stats = {"iterations": 0}

    def solve_to(target: np.ndarray) -> None:
        hand.set_target(pin.SE3(np.eye(3), np.array(target, dtype=float)))
        for it in range(MAX_ITERATIONS):
            if converged(target):
                stats["iterations"] = it
                return
            v = pink.solve_ik(configuration, tasks, 1.0, solver=solver, damping=damping, limits=limits,
                              safety_break=False)
            configuration.integrate_inplace(v, 1.0)
        stats["iterations"] = MAX_ITERATIONS

    def drag() -> np.ndarray:
        configuration.update(sc.q0.copy())
        solve_to(sc.target)
        return configuration.q.copy()

    def seq() -> np.ndarray:
        configuration.update(sc.q0.copy())
        for p in sc.sequence:
            solve_to(p)
        return configuration.q.copy()

    return drag, seq, {"tuning": f"solver={solver}, damping={damping:g}, dt=1, limit gain={gain:g}", "stats": stats}


# -- mink -------------------------------------------------------------------------------------------------------
def character_mjcf(character) -> str:  # noqa: ANN001
    """MJCF of a character: same bodies, joint placements, masses and inertias.

    Spherical joints become ``ball`` joints (no range: MuJoCo's ball range is
    a cone; the box is added as a mink limit), revolute joints ``hinge``
    joints with their range, the free root a ``freejoint``. Joint frames are
    body frames, as in the character.
    """
    from scipy.spatial.transform import Rotation

    children: dict[int, list[int]] = {i: [] for i in range(len(character.links))}
    for i, link in enumerate(character.links):
        if link.parent >= 0:
            children[link.parent].append(i)

    def fmt(values) -> str:  # noqa: ANN001
        return " ".join(f"{float(x):.17g}" for x in values)

    def body(i: int, indent: str) -> list[str]:
        link = character.links[i]
        T = link.T_parent_joint
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        inertia = link.inertia_kgm2
        full = fmt((inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]))
        lines = [f'{indent}<body name="{link.name}" pos="{fmt(T[:3, 3])}" quat="{fmt((w, x, y, z))}">',
                 f'{indent}  <inertial pos="{fmt(link.com_m)}" mass="{link.mass_kg:.17g}" '
                 f'fullinertia="{full}"/>']
        if link.joint_type == "free":
            lines.append(f'{indent}  <freejoint name="{link.name}"/>')
        elif link.joint_type == "spherical":
            lines.append(f'{indent}  <joint name="{link.name}" type="ball"/>')
        elif link.joint_type == "revolute":
            lines.append(f'{indent}  <joint name="{link.name}" type="hinge" axis="{fmt(link.axis)}" '
                         f'range="{link.limit_low_rad[0]:.17g} {link.limit_high_rad[0]:.17g}"/>')
        for child in children[i]:
            lines += body(child, indent + "  ")
        lines.append(f"{indent}</body>")
        return lines

    return "\n".join([f'<mujoco model="{character.name}">', '  <compiler angle="radian" autolimits="true"/>',
                      "  <worldbody>", *body(0, "    "), "  </worldbody>", "</mujoco>"])


def mujoco_to_modan(sc: Scenario, mj_model, qpos: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """A MuJoCo ``qpos`` of :func:`character_mjcf` as a MODAN configuration."""
    q = sc.q0.copy()
    for i, link in enumerate(sc.character.links):
        if link.dof == 0:
            continue
        adr = int(mj_model.joint(link.name).qposadr[0])
        iq = int(sc.kin.idx_q[i])
        if link.joint_type == "free":
            R_rest, p_rest = link.T_parent_joint[:3, :3], link.T_parent_joint[:3, 3]
            w, x, y, z = qpos[adr + 3:adr + 7]
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            q[iq:iq + 3] = R_rest.T @ (qpos[adr:adr + 3] - p_rest)
            quat = pin.Quaternion(R_rest.T @ R)
            q[iq + 3:iq + 7] = [quat.x, quat.y, quat.z, quat.w]
        elif link.joint_type == "spherical":
            w, x, y, z = qpos[adr:adr + 4]
            q[iq:iq + 4] = [x, y, z, w]
        else:
            q[iq] = qpos[adr]
    return q


def mink_runner(sc: Scenario, solver: str, damping: float, gain: float) -> tuple[Callable, Callable, dict]:
    import mink
    import mujoco

    mj_model = mujoco.MjModel.from_xml_string(character_mjcf(sc.character))
    table = sc.limits
    names = [sc.character.links[i].name for i in table["spherical"]]
    ball_q = np.array([int(mj_model.joint(n).qposadr[0]) for n in names])
    ball_v = np.array([int(mj_model.joint(n).dofadr[0]) for n in names])
    n_sph = 3 * len(names)
    low_s, high_s = table["low"][:n_sph], table["high"][:n_sph]
    wxyz_to_xyzw = np.array([1, 2, 3, 0])

    class RotvecBoxLimit(mink.Limit):
        def compute_qp_inequalities(self, configuration, dt):  # noqa: ANN001, ANN201
            quats = np.stack([configuration.q[i:i + 4] for i in ball_q])[:, wxyz_to_xyzw]
            G, h = box_inequalities(quat_xyzw_to_rotvec(quats), ball_v, low_s, high_s, mj_model.nv, gain)
            return mink.Constraint(G=G, h=h)

    configuration = mink.Configuration(mj_model)
    qpos0 = mj_model.qpos0.copy()
    configuration.update(qpos0)
    feet = [mink.FrameTask(name, "body", position_cost=1.0, orientation_cost=1.0) for name in sc.feet]
    for task in feet:
        task.set_target_from_configuration(configuration)
    hand = mink.FrameTask(sc.hand, "body", position_cost=1.0, orientation_cost=0.0)
    tasks = [*feet, hand]
    limits = [mink.ConfigurationLimit(mj_model, gain=gain), RotvecBoxLimit()]
    body_ids = {name: mj_model.body(name).id for name in (*sc.feet, sc.hand)}

    def converged(target: np.ndarray) -> bool:
        d = configuration.data
        if np.linalg.norm(d.xpos[body_ids[sc.hand]] - target) > POS_TOL_M:
            return False
        for name in sc.feet:
            T = sc.T_feet[name]
            if np.linalg.norm(d.xpos[body_ids[name]] - T[:3, 3]) > POS_TOL_M:
                return False
            R = d.xmat[body_ids[name]].reshape(3, 3)
            if np.linalg.norm(pin.log3(T[:3, :3].T @ R)) > ROT_TOL_RAD:
                return False
        return True

    stats = {"iterations": 0}

    def solve_to(target: np.ndarray) -> None:
        hand.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.identity(), np.array(target, dtype=float)))
        for it in range(MAX_ITERATIONS):
            if converged(target):
                stats["iterations"] = it
                return
            v = mink.solve_ik(configuration, tasks, 1.0, solver, damping=damping, limits=limits)
            configuration.integrate_inplace(v, 1.0)
        stats["iterations"] = MAX_ITERATIONS

    def drag() -> np.ndarray:
        configuration.update(qpos0.copy())
        solve_to(sc.target)
        return mujoco_to_modan(sc, mj_model, configuration.q)

    def seq() -> np.ndarray:
        configuration.update(qpos0.copy())
        for p in sc.sequence:
            solve_to(p)
        return mujoco_to_modan(sc, mj_model, configuration.q)

    return drag, seq, {"tuning": f"solver={solver}, damping={damping:g}, dt=1, limit gain={gain:g}", "stats": stats}


# -- timing -----------------------------------------------------------------------------------------------------
def _time(fn: Callable[[], np.ndarray], repeats: int) -> tuple[list[float], np.ndarray]:
    q = fn()  # warm-up (imports, caches, first QP setup)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        q = fn()
        times.append(time.perf_counter() - t0)
    return times, q


def _row(name: str, sc: Scenario, times: list[float], q: np.ndarray, target: np.ndarray, extra: dict) -> dict:
    pos, rot = sc.errors(q, target)
    n_bad, worst = sc.violations(q)
    row = {"name": name, "median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
           "n": len(times), "final_error_m": pos, "final_error_rad": rot,
           "converged": bool(pos <= POS_TOL_M and rot <= ROT_TOL_RAD), "limits_violated": n_bad,
           "max_violation_rad": worst}
    row.update(extra)
    return row


def _skip(name: str, reason: str) -> dict:
    return {"name": name, "median_s": math.nan, "min_s": math.nan, "max_s": math.nan, "n": 0, "skipped": reason}


def _tune(make: Callable, sc: Scenario, grid: list[tuple]) -> tuple[tuple, str | None]:
    """The fastest setting of ``grid`` whose drag converges with the ranges held."""
    best, best_time, last_error = None, math.inf, None
    for setting in grid:
        try:
            drag, _, _ = make(sc, *setting)
            times, q = _time(drag, 3)
        except Exception as error:  # noqa: BLE001 - a QP solver may be missing or fail on a setting
            last_error = f"{type(error).__name__}: {error}"
            continue
        pos, rot = sc.errors(q, sc.target)
        n_bad, _ = sc.violations(q)
        if pos <= POS_TOL_M and rot <= ROT_TOL_RAD and n_bad == 0 and statistics.median(times) < best_time:
            best, best_time = setting, statistics.median(times)
    return best, (None if best is not None else (last_error or "no setting converged with the ranges held"))


def _available_qp_solvers() -> list[str]:
    try:
        import qpsolvers
    except ImportError:
        return []
    return [s for s in ("daqp", "quadprog", "proxqp") if s in qpsolvers.available_solvers]


def run(repeats: int = 100) -> list[dict]:
    """Run every row; see the module doc.

    The solvers are timed round-robin in blocks (10 drags or 5 sequences of
    one solver, after one untimed call, then the next solver), so that a busy
    machine slows them alike while each block runs with warm caches.

    Args:
        repeats: Timed repetitions of each drag (the 30-frame sequences use half, at least 3).

    Returns:
        One dict per row.
    """
    sc = Scenario()
    runners: dict[str, tuple[Callable, Callable, dict]] = {"modan": modan_runner(sc)}
    skipped: dict[str, str] = {}
    solvers = _available_qp_solvers()
    for label, module, make, gains in (("pink", "pink", pink_runner, (0.5, 1.0)),
                                       ("mink", "mink", mink_runner, (0.95, 1.0))):
        try:
            __import__(module)
        except ImportError:
            skipped[label] = f"{'pin-pink' if label == 'pink' else 'mink'} is not installed (pip install '.[bench]')"
            continue
        if not solvers:
            skipped[label] = "no QP solver (pip install daqp quadprog)"
            continue
        setting, problem = _tune(make, sc, [(s, d, g) for s in solvers for d in (1e-8, 1e-4) for g in gains])
        if setting is None:
            skipped[label] = problem or "failed"
            continue
        runners[label] = make(sc, *setting)
    times: dict[str, dict[str, list[float]]] = {label: {"drag": [], "seq30": []} for label in runners}
    finals: dict[str, dict[str, np.ndarray]] = {label: {} for label in runners}
    for kind, count in (("drag", repeats), ("seq30", max(3, repeats // 2))):
        for label, (drag, seq, _) in runners.items():  # warm-up
            finals[label][kind] = (drag if kind == "drag" else seq)()
        block = 10 if kind == "drag" else 5
        for start in range(0, count, block):
            for label, (drag, seq, _) in runners.items():
                fn = drag if kind == "drag" else seq
                fn()  # re-warm the caches after the other solvers' block
                for _ in range(min(block, count - start)):
                    t0 = time.perf_counter()
                    finals[label][kind] = fn()
                    times[label][kind].append(time.perf_counter() - t0)
    rows: list[dict] = []
    for label in ("modan", "pink", "mink"):
        if label in skipped:
            rows += [_skip(f"{label}-drag", skipped[label]), _skip(f"{label}-seq30", skipped[label])]
            continue
        drag, seq, info = runners[label]
        drag()  # once more, for the iteration count of a drag
        rows.append(_row(f"{label}-drag", sc, times[label]["drag"], finals[label]["drag"], sc.target,
                         {"tuning": info["tuning"], "iterations": info["stats"]["iterations"]}))
        rows.append(_row(f"{label}-seq30", sc, times[label]["seq30"], finals[label]["seq30"], sc.sequence[-1],
                         {"tuning": info["tuning"]}))
    return rows


def machine() -> str:
    """CPU model and library versions, one line."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            cpu = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    from importlib import metadata

    versions = [f"python {platform.python_version()}", f"numpy {np.__version__}", f"pinocchio {pin.__version__}"]
    for dist in ("scipy", "pin-pink", "mink", "mujoco", "qpsolvers", "quadprog", "daqp", "proxsuite"):
        try:
            versions.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            pass
    return f"{cpu}; " + ", ".join(versions)


def format_table(rows: list[dict]) -> str:
    """The rows as a Markdown table (times in ms)."""
    lines = ["| row | median ms | min ms | max ms | n | iters | final error m / rad | limits violated | note |",
             "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: | --- |"]
    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['name']} | - | - | - | 0 | - | - | - | skipped: {r['skipped']} |")
            continue
        lines.append(f"| {r['name']} | {1e3 * r['median_s']:.3f} | {1e3 * r['min_s']:.3f} | {1e3 * r['max_s']:.3f} | "
                     f"{r['n']} | {r.get('iterations', '')} | {r['final_error_m']:.1e} / {r['final_error_rad']:.1e} | "
                     f"{r['limits_violated']} | {r['tuning']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: print the table (or ``--json`` rows)."""
    parser = argparse.ArgumentParser(prog="bench_ik", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--repeats", type=int, default=100, help="timed repetitions per drag")
    args = parser.parse_args(argv)
    rows = run(args.repeats)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(machine())
        print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
