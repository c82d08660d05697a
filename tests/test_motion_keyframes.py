"""Keyframes and motions: validation with one clear line, the frame grid, read-only arrays."""

from __future__ import annotations

import numpy as np
import pytest
from motions import humanoid

from modan_usd.errors import InputError
from modan_usd.solvers.motion.keyframes import Keyframes, Motion, frame_grid, validate_configurations


def _q(n: int = 2) -> np.ndarray:
    return np.tile(humanoid().neutral(), (n, 1))


def test_keyframes_hold_read_only_arrays():
    keys = Keyframes([0.0, 0.5], _q())
    assert keys.n_keys == 2
    with pytest.raises(ValueError):
        keys.Q[0, 0] = 1.0


@pytest.mark.parametrize(("times", "message"), [
    ([0.0], "at least 2 keys; got 1"),
    ([0.0, 0.5, 0.4], "key 2 at t=0.4 s is out of order"),
    ([0.0, 0.5, 0.5], "key 2 at t=0.5 s is duplicated"),
    ([0.0, float("nan")], "non-finite time"),
])
def test_bad_key_times_are_refused_in_one_line(times, message):
    with pytest.raises(InputError) as info:
        Keyframes(times, _q(len(times)))
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_non_finite_configuration_is_refused():
    Q = _q()
    Q[1, 4] = np.inf
    with pytest.raises(InputError, match="key 1 has a non-finite configuration"):
        Keyframes([0.0, 1.0], Q)


def test_wrong_shape_is_refused():
    with pytest.raises(InputError, match="shape"):
        Keyframes([0.0, 1.0, 2.0], _q(2))


def test_frame_grid_puts_keys_on_frames():
    times, frames = frame_grid(Keyframes([0.0, 0.4, 1.0], _q(3)), 30.0)
    assert frames.tolist() == [0, 12, 30]
    assert times.size == 31 and times[12] == 0.4


def test_frame_grid_refuses_keys_between_frames():
    with pytest.raises(InputError, match="not on the 30 fps frame grid"):
        frame_grid(Keyframes([0.0, 0.41], _q()), 30.0)


@pytest.mark.parametrize("fps", [0.0, -30.0, float("nan")])
def test_bad_fps_is_refused(fps):
    with pytest.raises(InputError, match="fps"):
        frame_grid(Keyframes([0.0, 1.0], _q()), fps)


def test_motion_checks_its_grid_and_mask():
    Q = _q(3)
    with pytest.raises(InputError, match="1/fps"):
        Motion([0.0, 0.1, 0.3], Q, [True, False, True], 10.0)
    with pytest.raises(InputError, match="key_mask"):
        Motion([0.0, 0.1, 0.2], Q, [True, False], 10.0)
    motion = Motion([0.0, 0.1, 0.2], Q, [True, False, True], 10.0)
    assert motion.key_indices.tolist() == [0, 2] and motion.dt_s == pytest.approx(0.1)
    assert motion.keyframes().n_keys == 2


def test_validate_configurations_normalises_and_refuses_bad_quaternions():
    kin = humanoid()
    Q = _q()
    Q[0, 3:7] *= 1.0005
    out = validate_configurations(kin, Q)
    assert np.linalg.norm(out[0, 3:7]) == pytest.approx(1.0)
    Q[1, 3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(InputError, match="norm 2"):
        validate_configurations(kin, Q)
    with pytest.raises(InputError, match="columns"):
        validate_configurations(kin, Q[:, :-1])
