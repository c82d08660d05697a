"""Property tests of one-operation posing over random poses, pin sets and targets (hypothesis, derandomized).

Every example draws a start pose inside the joint ranges, a random set of
pins (some at the current placement, some moved, some contradicting each
other), drags (some unreachable), sometimes a posture or a balance
condition, on random levels with random importances. Properties:

* no NaN, unit quaternions, every joint range held (to 1e-9 rad);
* no diverging step: along the accepted iterations of the main loop the
  highest level's cost never rises beyond its drift allowance;
* levels undisturbed: each higher level ends at least as well as when it is
  solved alone (every condition met alone is met, and its cost is within
  1 % of its own compromise, the precision of a compromise);
* importance: of two pins pulling one point of a link two ways (root locked,
  so reach and joint ranges bind), making one more important never lets it
  end farther from its target (the exchange argument of weighted
  least squares: with weights (a, b) and (b, a), a > b, the optima satisfy
  r_a(a, b) <= r_a(b, a)). That the more important of the two also ends
  closer than the other holds only while the compromise is not held by a
  joint range or by reach; tests/test_ik.py checks it on such a case.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modan_usd.character.humanoid import build_humanoid
from modan_usd.character.pinocchio_model import build_model, link_placements
from modan_usd.solvers.ik import CenterOfMass, Drag, IkOptions, IkStatus, Pin, Posture, solve_ik
from modan_usd.solvers.ik.limits import JointLimits

PROFILE = {"derandomize": True, "deadline": None, "database": None,
           "suppress_health_check": [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]}
FAST = IkOptions(max_iterations=8, record_iterations=True)


@pytest.fixture(scope="module")
def models():
    return {dof: build_model(build_humanoid(dof, 1.75, 70.0)) for dof in (40, 54)}


def random_pose(kin, rng, spread=0.7):
    limits = JointLimits(kin)
    v = np.zeros(kin.nv)
    mid, half = 0.5 * (limits.low + limits.high), 0.5 * (limits.high - limits.low)
    v[limits.v_index] = mid + spread * half * rng.uniform(-1.0, 1.0, limits.size)
    v[:3] = rng.normal(0.0, 0.1, 3)
    v[3:6] = rng.normal(0.0, 0.3, 3)
    return pin.integrate(kin.model, kin.neutral(), v)


def random_rotation(rng, scale):
    return pin.exp3(rng.normal(0.0, scale, 3))


def random_conditions(kin, q, rng, n_pins, n_drags, levels):
    """Pins and drags on distinct links (two pins may share a link and contradict)."""
    names = list(kin.character.link_names)
    T = link_placements(kin, q)
    chosen = rng.choice(len(names), size=n_pins + n_drags, replace=False)
    conditions = []
    for k, index in enumerate(chosen):
        name = names[index]
        level = int(rng.integers(0, levels))
        importance = float(rng.choice([0.5, 1.0, 3.0]))
        point = rng.normal(0.0, 0.05, 3) if rng.random() < 0.3 else np.zeros(3)
        if k < n_pins:
            hold = str(rng.choice(["both", "both", "position", "orientation"]))
            moved = rng.random() < 0.4
            p = T[index][:3, :3] @ point + T[index][:3, 3] + (rng.normal(0.0, 0.3, 3) if moved else 0.0)
            R = random_rotation(rng, 0.5) @ T[index][:3, :3] if moved else None
            conditions.append(Pin(name, hold=hold, point_m=point, p_world_target_m=p, R_world_target=R,
                                  importance=importance, level=level))
            if rng.random() < 0.25:  # a contradicting second pin on the same link
                conditions.append(Pin(name, hold="position", point_m=point, p_world_target_m=p + rng.normal(0, 0.3, 3),
                                      importance=importance, level=level))
        else:
            far = rng.random() < 0.3
            p = T[index][:3, 3] + rng.normal(0.0, 1.5 if far else 0.2, 3)
            R = random_rotation(rng, 0.5) @ T[index][:3, :3] if rng.random() < 0.3 else None
            conditions.append(Drag(name, p, R_world_target=R, point_m=point, importance=importance, level=level))
    return conditions


def assert_sane(kin, q, report):
    assert np.all(np.isfinite(q))
    limits = JointLimits(kin)
    c = limits.coordinates(q)
    bad = limits.violations(c, 1e-9)
    assert bad.size == 0, [(limits.names[i], c[i], limits.low[i], limits.high[i]) for i in bad]
    for i, link in enumerate(kin.character.links):
        if link.joint_type in ("spherical", "free"):
            iq = int(kin.idx_q[i]) + (3 if link.joint_type == "free" else 0)
            assert abs(np.linalg.norm(q[iq:iq + 4]) - 1.0) < 1e-9
    assert isinstance(report.status, IkStatus)
    for r in report.residuals:
        assert np.isfinite(r.position_error_m) and np.isfinite(r.orientation_error_rad)
    assert all(np.isfinite(c) for c in report.cost_per_level)


def assert_no_divergence(report, conditions):
    """Accepted iterations of the main loop never raise the top level's cost beyond its drift allowance.

    The allowance is the solver's: a nearly met level may drift by a 1 cm-equivalent cost
    (``0.5 * sum(importance) * 0.01^2``), an unmet one by 1e-5 of its cost.
    """
    if not report.records:
        return
    active = [c for c in conditions if c.importance > 0.0]
    top = min(c.level for c in active)
    drift = 0.5 * sum(c.importance for c in active if c.level == top and not isinstance(c, Posture)) * 0.01**2
    main = [r for r in report.records if r.levels == max(x.levels for x in report.records)]
    costs = [r.cost_per_level[0] for r in main if r.accepted]
    for before, after in zip(costs, costs[1:], strict=False):
        allowance = drift if before <= drift else 1e-5 * before
        assert after <= before + allowance + 1e-9, (before, after)


@settings(max_examples=1000, **PROFILE)
@given(seed=st.integers(0, 2**32 - 1), n_pins=st.integers(0, 4), n_drags=st.integers(0, 2),
       levels=st.integers(1, 3), extras=st.sampled_from(["none", "posture", "com", "both"]),
       dof=st.sampled_from([40, 54]))
def test_random_problems_never_nan_never_leave_the_ranges(models, seed, n_pins, n_drags, levels, extras, dof):
    kin = models[dof]
    rng = np.random.default_rng(seed)
    q0 = random_pose(kin, rng)
    conditions = random_conditions(kin, q0, rng, n_pins, n_drags, levels)
    if extras in ("posture", "both"):
        conditions.append(Posture(reference=str(rng.choice(["rest", "start"])), level=levels))
    if extras in ("com", "both"):
        conditions.append(CenterOfMass(p_world_target_m=rng.normal(0.0, 0.1, 3), level=int(rng.integers(0, levels))))
    q, report = solve_ik(kin, q0, conditions, FAST)
    assert_sane(kin, q, report)
    assert_no_divergence(report, conditions)


@settings(max_examples=500, **PROFILE)
@given(seed=st.integers(0, 2**32 - 1), n_high=st.integers(1, 3), n_low=st.integers(1, 3))
def test_lower_levels_never_disturb_higher_ones(models, seed, n_high, n_low):
    kin = models[40]
    rng = np.random.default_rng(seed)
    q0 = random_pose(kin, rng)
    conditions = random_conditions(kin, q0, rng, n_high, n_low, 1)
    high = [c for c in conditions if isinstance(c, Pin)]
    low = [type(c)(**{**c.__dict__, "level": 1}) for c in conditions if isinstance(c, Drag)]
    if rng.random() < 0.5:
        low.append(Posture(reference="rest", level=2))
    options = IkOptions(max_iterations=15, record_iterations=False)
    q_alone, alone = solve_ik(kin, q0, high, options)
    q_all, full = solve_ik(kin, q0, high + low, options)
    assert_sane(kin, q_all, full)
    if not alone.unmet:  # a feasible higher level stays exactly met
        assert all(r.met for r in full.residuals[:len(high)]), full.summary()
    else:  # an infeasible one keeps its compromise (to the 1 % a compromise is solved to)
        assert full.cost_per_level[0] <= 1.01 * alone.cost_per_level[0] + 1e-9, (alone.cost_per_level,
                                                                                 full.cost_per_level)


@settings(max_examples=800, **PROFILE)
@given(seed=st.integers(0, 2**32 - 1), ratio=st.sampled_from([2.0, 4.0, 10.0]), dof=st.sampled_from([40, 54]))
def test_residuals_order_by_importance(models, seed, ratio, dof):
    """Two pins pull one point of a random link two ways; the root is locked, so reach and ranges bind."""
    kin = models[dof]
    rng = np.random.default_rng(seed)
    q0 = random_pose(kin, rng)
    T = link_placements(kin, q0)
    names = kin.character.link_names
    link = str(rng.choice(names[1:]))
    p = T[names.index(link)][:3, 3]
    a, b = p + rng.normal(0.0, 0.15, 3), p + rng.normal(0.0, 0.15, 3)
    options = IkOptions(max_iterations=30, record_iterations=False, joint_weights={names[0]: float("inf")})

    def solve(ia, ib):
        pins = [Pin(link, hold="position", p_world_target_m=a, importance=ia),
                Pin(link, hold="position", p_world_target_m=b, importance=ib)]
        q, report = solve_ik(kin, q0, pins, options)
        assert_sane(kin, q, report)
        return report.residuals[0].position_error_m, report.residuals[1].position_error_m

    ra_strong, rb_weak = solve(ratio, 1.0)
    ra_weak, rb_strong = solve(1.0, ratio)
    tol = 1e-4
    assert ra_strong <= ra_weak + tol
    assert rb_strong <= rb_weak + tol
