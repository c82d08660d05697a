"""Exaggeration: the chosen joints' deviation from the neutral pose grows by the amount; contacts and ranges stay."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modan_usd import build_humanoid, build_model, link_placements
from modan_usd.errors import InputError
from modan_usd.reuse.exaggerate import exaggerate
from modan_usd.reuse.ranges import range_excess_rad
from modan_usd.reuse.walk import synthetic_walk

FPS = 30.0


@lru_cache(maxsize=1)
def walk():
    kin = build_model(build_humanoid(54, 1.75, 70.0))
    return kin, synthetic_walk(kin, 90, FPS)


def deviation_rms(kin, Q, name: str) -> float:
    """RMS angle of a spherical joint from its own mean rotation (chordal mean, computed here), rad."""
    i = kin.character.index(name)
    R = Rotation.from_quat(Q[:, kin.idx_q[i]:kin.idx_q[i] + 4])
    mean = R.mean()
    return float(np.sqrt(np.mean(np.sum((mean.inv() * R).as_rotvec() ** 2, axis=1))))


def positions(kin, Q, names):
    idx = [kin.character.index(n) for n in names]
    return np.array([link_placements(kin, q)[idx, :3, 3] for q in Q])


@pytest.mark.parametrize("amount", [0.5, 1.0])
def test_custom_deviation_grows_by_the_amount_and_contacts_stay(amount):
    kin, Q = walk()
    chosen = ["upper_arm_l", "upper_arm_r", "Spine1"]
    result = exaggerate(kin, Q, FPS, style="custom", amount=amount, roles=chosen)
    for name in ("LeftArm", "RightArm", "Spine1"):
        assert deviation_rms(kin, result.Q, name) == pytest.approx((1 + amount) * deviation_rms(kin, Q, name), rel=0.01)
    for name in ("Neck", "LeftShoulder"):  # not chosen: unchanged
        assert deviation_rms(kin, result.Q, name) == pytest.approx(deviation_rms(kin, Q, name), abs=1e-4)
    assert result.plants and result.hold.not_converged == 0
    feet = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
    before, after = positions(kin, Q, feet), positions(kin, result.Q, feet)
    for plant in result.plants:  # every plant of the input holds, exactly where the input stood
        k = feet.index(plant.link)
        assert np.abs(after[plant.start:plant.stop, k] - before[plant.start:plant.stop, k]).max() < 1e-4
    assert range_excess_rad(kin, result.Q) <= 1e-9


def test_proud_and_dejected_walks():
    kin, Q = walk()
    proud = exaggerate(kin, Q, FPS, style="proud", amount=1.0)
    dejected = exaggerate(kin, Q, FPS, style="dejected", amount=1.0)
    names = ["Head", "Hips", "LeftFoot"]
    base, up, down = (positions(kin, X, names) for X in (Q, proud.Q, dejected.Q))
    lean = [float(np.mean(P[:, 0, 2] - P[:, 1, 2])) for P in (base, up, down)]  # head ahead of the hips, m
    assert lean[1] < lean[0] - 0.02 and lean[2] > lean[0] + 0.04  # chest up / forward lean
    pitch = []
    for X in (Q, proud.Q, dejected.Q):  # the face direction (head's +Z) up (+) or down (-)
        R = np.array([link_placements(kin, q)[kin.character.index("Head"), :3, :3] for q in X[::10]])
        pitch.append(float(np.mean(R[:, 1, 2])))
    assert pitch[1] > pitch[0] > pitch[2]
    swing = [deviation_rms(kin, X, "LeftArm") for X in (Q, proud.Q, dejected.Q)]
    assert swing[1] > 1.4 * swing[0] and swing[2] < 0.6 * swing[0]
    stride = [float(P[-1, 1, 2] - P[0, 1, 2]) for P in (base, up, down)]
    assert stride[1] == pytest.approx(1.15 * stride[0], rel=0.02) and stride[2] == pytest.approx(0.8 * stride[0],
                                                                                                 rel=0.02)
    for result in (proud, dejected):
        assert result.hold.worst_residual_m < 0.002 and range_excess_rad(kin, result.Q) <= 1e-9
        P = positions(kin, result.Q, ["LeftFoot"])[:, 0]
        for plant in (p for p in result.plants if p.link == "LeftFoot"):
            path = np.array([plant.target(f) for f in range(plant.start, plant.stop)])
            assert np.abs(P[plant.start:plant.stop] - path).max() < 0.002
            assert np.ptp(path[:, 1]) < 0.01  # on the ground: the input's own plant, moved by the stride


def test_amount_zero_leaves_the_walk_as_it_is():
    kin, Q = walk()
    result = exaggerate(kin, Q, FPS, style="proud", amount=0.0)
    P0, P1 = positions(kin, Q[::5], ["Head", "LeftHand"]), positions(kin, result.Q[::5], ["Head", "LeftHand"])
    assert np.abs(P0 - P1).max() < 1e-6


def test_bad_styles_roles_and_amounts():
    kin, Q = walk()
    with pytest.raises(InputError, match="'Tail' is neither a link nor a role"):
        exaggerate(kin, Q, FPS, style="custom", amount=1.0, roles=["Tail"])
    with pytest.raises(InputError, match="needs --roles"):
        exaggerate(kin, Q, FPS, style="custom", amount=1.0)
    with pytest.raises(InputError, match="must be a number >= 0"):
        exaggerate(kin, Q, FPS, style="proud", amount=-1.0)
    with pytest.raises(InputError, match="--amount 1e\\+09 is out of range; valid: 0 to 10"):
        exaggerate(kin, Q, FPS, style="proud", amount=1e9)
    with pytest.raises(InputError, match="style 'happy' does not exist"):
        exaggerate(kin, Q, FPS, style="happy", amount=1.0)
