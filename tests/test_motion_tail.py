"""The tail extrapolation of the relaxation (modan_usd/solvers/motion/tail.py) and its line-search candidate."""

from __future__ import annotations

from dataclasses import replace

import motions
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from modan_usd.solvers.motion import OptimizeOptions, OptimizeStatus, detect_contacts_at_keys, optimize_motion
from modan_usd.solvers.motion.line_search import Backtracking
from modan_usd.solvers.motion.tail import BOOST_CAP, TAIL_GATE, tail_boost

RNG = np.random.default_rng(7)


def test_a_geometric_tail_is_summed():
    # d_n = rho^n v: the plain steps still to come add up to k d_n / (1 - rho)
    v = RNG.normal(size=(6, 10))
    index = np.array([0, 0, 0, -1, 1, 1])
    for rho, expected in [(0.5, 2.0), (0.75, 4.0), (0.8, 5.0), (0.95, BOOST_CAP)]:
        boost = tail_boost(index, 2, v, np.array([True, True]), rho * v)
        np.testing.assert_allclose(boost, [expected, expected], rtol=1e-12)


def test_no_stretch_outside_a_geometric_tail():
    v = RNG.normal(size=(4, 8))
    index = np.array([0, 0, 1, 1])
    plain = np.array([True, True])
    w = v.copy()
    w[2:] = RNG.normal(size=(2, 8))  # segment 1 turns: its corrections are not aligned
    w[2:] -= (np.sum(w[2:] * v[2:]) / np.sum(v[2:] ** 2)) * v[2:]
    boost = tail_boost(index, 2, v, plain, 0.5 * np.concatenate([v[:2], w[2:]]))
    assert boost[0] == 2.0 and boost[1] == 1.0
    assert (tail_boost(index, 2, v, plain, -0.5 * v) == 1.0).all()  # oscillating
    assert (tail_boost(index, 2, v, plain, 1.2 * v) == 1.0).all()  # growing
    assert (tail_boost(index, 2, v, np.array([False, True]), 0.5 * v) == [1.0, 2.0]).all()  # last step not plain


def test_held_frames_do_not_count():
    v = RNG.normal(size=(3, 5))
    w = 0.5 * v
    w[1] = -10.0 * v[1]  # a held frame's correction (zero in a real pass) must not enter the ratio
    boost = tail_boost(np.array([0, -1, 0]), 1, v, np.array([True]), w)
    np.testing.assert_allclose(boost, [2.0])


@settings(max_examples=200, deadline=None)
@given(arrays(float, (5, 4), elements=st.floats(-1e3, 1e3)), arrays(float, (5, 4), elements=st.floats(-1e3, 1e3)),
       arrays(bool, 2))
def test_the_stretch_is_between_1_and_its_cap(d_prev, d_now, plain):
    boost = tail_boost(np.array([0, 1, -1, 1, 0]), 2, d_prev, plain, d_now)
    assert np.isfinite(boost).all() and (boost >= 1.0).all() and (boost <= BOOST_CAP).all()


def test_a_stretched_candidate_halves_then_the_plain_ones_follow():
    plain = Backtracking(2, 2)
    search = Backtracking(2, 2, boost=np.array([5.0, 1.0]))
    seen = []
    for _ in range(5):
        seen.append(search.factors[0].tolist())
        np.testing.assert_array_equal(search.factors[1], plain.factors[1])
        search.update(np.array([False, True]))
        plain.update(np.array([False, True]))
    assert seen == [[5.0, 5.0], [2.5, 2.5], [1.25, 1.25], [1.0, 1.0], [1.0, 0.0]]


def _walk30():
    kin = motions.humanoid(54)
    short = motions.cut(motions.walk(kin, steps=2), 30)
    return kin, short, detect_contacts_at_keys(kin, short)


def test_the_tail_takes_fewer_passes_and_leaves_the_run_before_it_as_it_was():
    kin, short, contacts = _walk30()
    plain = optimize_motion(kin, short, contacts, OptimizeOptions(tail_extrapolation=False))
    tail = optimize_motion(kin, short, contacts)
    assert plain.status is OptimizeStatus.CONVERGED and tail.status is OptimizeStatus.CONVERGED
    assert len(tail.iterations) <= 0.7 * len(plain.iterations)  # measured 17 against 29
    # the passes before the tail (C >= TAIL_GATE * epsilon) are the plain relaxation's, bit for bit
    eps = kin.character.environment.epsilon
    before = next(i for i, r in enumerate(plain.iterations) if r.correction_sq < TAIL_GATE * eps)
    assert before >= 3
    assert tail.iterations[:before] == plain.iterations[:before]
    # the first pass in the tail starts from the same motion; only the step it takes may differ
    assert replace(tail.iterations[before], step=0.0) == replace(plain.iterations[before], step=0.0)
    k = kin.character.environment.relaxation
    assert max(r.step for r in tail.iterations) > k  # some segment took a stretched step
    rms = [np.sqrt(np.mean(np.sum(r.root_residual[:, :3] ** 2, axis=1))) for r in (plain, tail)]
    assert rms[1] < 2.0 * rms[0]  # measured 0.23 N against 0.21 N
