"""Interpolation: configuration space (the fast path), link poses (paper 3.4.2) and dynamic interpolation."""

from __future__ import annotations

import numpy as np
import pytest
from motions import humanoid, random_configurations, vertical_jump
from scipy.spatial.transform import Rotation, Slerp

from modan_usd.errors import InputError
from modan_usd.solvers.motion import (
    Keyframes,
    configurations_from_link_poses,
    interpolate_configurations,
    interpolate_dynamic,
    interpolate_geometric,
    interpolate_link_poses,
    link_poses,
)
from modan_usd.solvers.motion.finite_differences import velocities_accelerations
from modan_usd.solvers.motion.layout import joint_layout


@pytest.fixture(scope="module")
def kin():
    return humanoid()


@pytest.fixture(scope="module")
def keys(kin):
    return vertical_jump(kin).keyframes()


@pytest.mark.parametrize("method", ["linear", "spline"])
def test_keys_are_reproduced_exactly(kin, keys, method):
    for fn in (interpolate_configurations, interpolate_geometric):
        motion = fn(kin, keys, 30.0, method)
        np.testing.assert_allclose(motion.Q[motion.key_indices], keys.Q, atol=1e-14)
        np.testing.assert_allclose(motion.times_s[motion.key_indices], keys.times_s)


def test_linear_is_slerp_per_joint_and_lerp_for_scalars(kin, keys):
    motion = interpolate_configurations(kin, keys, 30.0, "linear")
    layout = joint_layout(kin)
    for slot in layout.quat_q:
        ref = Slerp(keys.times_s, Rotation.from_quat(keys.Q[:, slot:slot + 4]))(motion.times_s)
        got = Rotation.from_quat(motion.Q[:, slot:slot + 4])
        assert np.abs((ref.inv() * got).magnitude()).max() < 1e-9
    for col in [0, 1, 2, *layout.rev_q]:
        np.testing.assert_allclose(motion.Q[:, col], np.interp(motion.times_s, keys.times_s, keys.Q[:, col]),
                                   atol=1e-12)


def test_spline_has_no_velocity_jump_at_keys(kin, keys):
    # a velocity jump shows as an acceleration ~ jump / h at the key: 4x larger at 4x the frame rate;
    # a C1 curve's second differences stay bounded
    def key_acceleration(method, fps):
        motion = interpolate_configurations(kin, keys, fps, method)
        _, A = velocities_accelerations(kin, motion.Q, fps)
        return np.abs(A[motion.key_indices[1:-1]]).max()

    assert key_acceleration("linear", 120.0) / key_acceleration("linear", 30.0) > 3.5
    assert key_acceleration("spline", 120.0) / key_acceleration("spline", 30.0) < 1.5


def test_link_pose_interpolation_lerps_positions_and_slerps_orientations(kin, keys):
    T = link_poses(kin, keys.Q)
    times = np.linspace(keys.times_s[0], keys.times_s[-1], 23)
    out = interpolate_link_poses(keys.times_s, T, times, "linear")
    for i in (0, 7, 16):
        for d in range(3):
            np.testing.assert_allclose(out[:, i, d, 3], np.interp(times, keys.times_s, T[:, i, d, 3]), atol=1e-12)
        ref = Slerp(keys.times_s, Rotation.from_matrix(T[:, i, :3, :3]))(times).as_matrix()
        np.testing.assert_allclose(out[:, i, :3, :3], ref, atol=1e-9)


def test_spline_link_poses_pass_through_keys(kin, keys):
    T = link_poses(kin, keys.Q)
    out = interpolate_link_poses(keys.times_s, T, keys.times_s, "spline")
    np.testing.assert_allclose(out, T, atol=1e-9)


def test_configurations_from_link_poses_recover_orientations(kin):
    Q = random_configurations(kin, 5)
    layout = joint_layout(kin)
    for slot in layout.sph_q:  # revolute joints only rotate about their axes, so any q is consistent
        Q[:, slot:slot + 4] = Rotation.random(5, random_state=1).as_quat()
    T = link_poses(kin, Q)
    back = link_poses(kin, configurations_from_link_poses(kin, T))
    np.testing.assert_allclose(back[..., :3, :3], T[..., :3, :3], atol=1e-9)
    np.testing.assert_allclose(back[:, 0], T[:, 0], atol=1e-9)
    np.testing.assert_allclose(back[..., :3, 3], T[..., :3, 3], atol=1e-9)


def test_unknown_method_lists_the_valid_ones(kin, keys):
    with pytest.raises(InputError, match="methods are: linear, spline"):
        interpolate_configurations(kin, keys, 30.0, "cubic")


def test_dynamic_interpolation_pins_chosen_links(kin, keys):
    short = Keyframes(keys.times_s[:2], keys.Q[:2])
    links = ("Hips", "LeftToeBase", "RightToeBase")
    motion, reports = interpolate_dynamic(kin, short, 30.0, links=links)
    assert len(reports) == motion.n_frames - 2
    T = interpolate_link_poses(short.times_s, link_poses(kin, short.Q), motion.times_s)
    got = link_poses(kin, motion.Q)
    idx = [kin.character.index(name) for name in links]
    err = np.linalg.norm(got[:, idx][..., :3, 3] - T[:, idx][..., :3, 3], axis=-1)
    assert err.max() < 1e-3


def test_posing_pins_hold_over_their_time_range(kin, keys):
    """A pin over [0.1, 0.3] s (between the first two keys): without a target the hand stays where it was at the
    range's first frame; with one it is there; outside the range the hand follows the interpolation again."""
    from modan_usd.solvers.ik import Pin

    short = Keyframes(keys.times_s[:2], keys.Q[:2])
    hand = kin.character.index("LeftHand")
    free, _ = interpolate_dynamic(kin, short, 30.0)
    inside = (free.times_s >= 0.1 - 1e-9) & (free.times_s <= 0.3 + 1e-9)
    p_free = link_poses(kin, free.Q)[:, hand, :3, 3]
    assert np.ptp(p_free[inside], axis=0).max() > 0.01  # the interpolation moves the hand meanwhile

    held, reports = interpolate_dynamic(kin, short, 30.0, pins=[(Pin("LeftHand", "position"), 0.1, 0.3)])
    p = link_poses(kin, held.Q)[:, hand, :3, 3]
    first = np.flatnonzero(inside)[0]
    np.testing.assert_allclose(p[inside], np.repeat(p[first][None], inside.sum(), axis=0), atol=2e-4)
    np.testing.assert_allclose(p[~inside], p_free[~inside], atol=1e-6)  # frames outside the range: unchanged

    target = p_free[first] + np.array([0.0, 0.03, 0.02])
    aimed, _ = interpolate_dynamic(kin, short, 30.0, pins=[(Pin("LeftHand", "position", p_world_target_m=target,
                                                                 level=0, importance=10.0), 0.1, 0.3)])
    p = link_poses(kin, aimed.Q)[:, hand, :3, 3]
    assert np.linalg.norm(p[inside] - target, axis=1).max() < 2e-3
    with pytest.raises(InputError, match="LeftHnd"):
        interpolate_dynamic(kin, short, 30.0, pins=[(Pin("LeftHnd"), 0.0, 1.0)])
