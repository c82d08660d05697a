"""Impacts (issue 8 part 6): velocity jump against the dynamics, return to the motion, contacts held, CLI."""

from __future__ import annotations

import json
import time

import numpy as np
import pinocchio as pin
import pytest
from cli_helpers import assert_one_line_error, digest, modan

from modan_usd.reuse.impulse import impulse_jump
from modan_usd.reuse.impulse_response import RETURN_TOLERANCE_M, ResponseSettings, apply_impulse
from modan_usd.solvers.motion import ContactPoint, examples

HIT = np.array([6.0, 0.0, -4.0])  # N s, sideways and backwards on the head


@pytest.fixture(scope="module")
def kin():
    return examples.humanoid()


@pytest.fixture(scope="module")
def walk(kin):
    return examples.walk(kin, steps=6)  # 97 frames, 3.2 s


def _aba_jump(kin, q, link, J, point_local):
    """Velocity jump by ABA: an impulsive force ``J / eps`` for ``eps`` gives ``eps * (ddq(f) - ddq(0))``."""
    model, data = kin.model, kin.create_data()
    pin.framesForwardKinematics(model, data, q)
    idx = kin.character.index(link)
    T = data.oMf[int(kin.frame_ids[idx])]
    p = T.act(np.asarray(point_local, dtype=float))
    jid = int(kin.joint_ids[idx])
    f_world = pin.Force(J, np.cross(p, J))  # about the world origin
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[jid] = data.oMi[jid].actInv(f_world)
    v = np.zeros(kin.nv)
    tau = np.zeros(kin.nv)
    a_f = pin.aba(model, data, q, v, tau, pin.StdVec_Force(fext)).copy()
    a_0 = pin.aba(model, data, q, v, tau).copy()
    return a_f - a_0, p


def _point_velocity(kin, q, link, point_local, v):
    data = kin.create_data()
    fid = int(kin.frame_ids[kin.character.index(link)])
    pin.forwardKinematics(kin.model, data, q, v)
    pin.updateFramePlacements(kin.model, data)
    R = data.oMf[fid].rotation
    vel = pin.getFrameVelocity(kin.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return vel.linear + np.cross(vel.angular, R @ np.asarray(point_local))


def test_free_floating_jump_matches_aba(kin, walk):
    q = walk.Q[20]
    point = np.array([0.02, 0.08, 0.05])
    jump = impulse_jump(kin, q, "Head", HIT, point)
    dv_aba, p = _aba_jump(kin, q, "Head", HIT, point)
    assert np.allclose(jump.point_world_m, p, atol=1e-12)
    assert np.linalg.norm(jump.dv - dv_aba) <= 1e-6 * np.linalg.norm(dv_aba)
    n = HIT / np.linalg.norm(HIT)
    along = _point_velocity(kin, q, "Head", point, dv_aba) @ n  # the dynamics' hit-point velocity jump
    assert abs(along - np.linalg.norm(HIT) / jump.effective_mass_kg) <= 1e-6 * abs(along)
    # a free body: the momentum grows by the impulse exactly
    h = pin.computeCentroidalMomentum(kin.model, kin.create_data(), q, jump.dv).linear
    assert np.allclose(h, HIT, rtol=1e-9, atol=1e-9)


def test_planted_feet_jump_matches_impulse_dynamics(kin, walk):
    q = walk.Q[20]
    # three non-collinear points on each foot hold it as a rigid 6-D contact
    points = [ContactPoint(f"{s}Foot.{k}", f"{s}Foot", off) for s in ("Left", "Right")
              for k, off in enumerate(([0.0, -0.05, 0.0], [0.05, -0.05, 0.1], [-0.05, -0.05, 0.1]))]
    jump = impulse_jump(kin, q, "Head", HIT, None, points)
    # Pinocchio's impact dynamics on the free jump with both feet's frame Jacobians (12 rows)
    dv_free, _ = _aba_jump(kin, q, "Head", HIT, kin.character.links[kin.character.index("Head")].com_m)
    data = kin.create_data()
    pin.computeJointJacobians(kin.model, data, q)
    pin.updateFramePlacements(kin.model, data)
    Jc = np.vstack([pin.getFrameJacobian(kin.model, data, int(kin.frame_ids[kin.character.index(f"{s}Foot")]),
                                         pin.ReferenceFrame.LOCAL_WORLD_ALIGNED) for s in ("Left", "Right")])
    dv_ref = pin.impulseDynamics(kin.model, data, q, dv_free, Jc, 0.0, 0.0).copy()
    assert np.linalg.norm(jump.dv - dv_ref) <= 1e-6 * np.linalg.norm(dv_ref)
    assert np.abs(Jc @ jump.dv).max() <= 1e-9  # the feet do not move
    for s in ("Left", "Right"):
        assert np.linalg.norm(_point_velocity(kin, q, f"{s}Foot", [0.05, -0.05, 0.1], jump.dv)) <= 1e-9
    head_com = kin.character.links[kin.character.index("Head")].com_m
    n = HIT / np.linalg.norm(HIT)
    along = _point_velocity(kin, q, "Head", head_com, dv_ref) @ n
    assert abs(along - np.linalg.norm(HIT) / jump.effective_mass_kg) <= 1e-6 * abs(along)
    free = impulse_jump(kin, q, "Head", HIT)
    assert jump.effective_mass_kg > free.effective_mass_kg  # holding the feet makes the head heavier


def test_walk_hit_on_head_returns_and_feet_hold(kin, walk):
    result = apply_impulse(kin, walk.Q, walk.fps, "Head", 0.5, HIT)
    k0 = result.frame
    assert k0 == 15
    assert np.array_equal(result.Q[:k0], walk.Q[:k0])
    # the response is real: several centimetres
    assert result.peak_deviation_m > 0.05
    # back within 1 cm (every link origin) within the documented time (8 tau = 2.4 s), and the measured time
    assert result.return_s == pytest.approx(2.4)
    end = k0 + int(round(result.return_s * walk.fps))
    assert end < walk.n_frames
    assert result.deviation_m[end:].max() < RETURN_TOLERANCE_M
    assert result.returned_s is not None and result.returned_s <= result.return_s
    # no foot slides: planted points move < 2 mm per frame and stay where the original has them
    assert result.skate_mm_per_frame < 2.0
    assert result.extra_skate_mm_per_frame < 0.01
    assert result.contact_error_m < 1e-6
    # the hit point's velocity jumps by impulse / effective mass along the impulse, as in the motion
    n = HIT / np.linalg.norm(HIT)
    assert result.jump.point_velocity_jump_mps @ n == pytest.approx(np.linalg.norm(HIT)
                                                                   / result.jump.effective_mass_kg, rel=1e-9)


def test_stiffer_tracking_returns_sooner(kin, walk):
    slow = apply_impulse(kin, walk.Q, walk.fps, "Head", 0.5, HIT, settings=ResponseSettings(0.3, return_s=2.6))
    fast = apply_impulse(kin, walk.Q, walk.fps, "Head", 0.5, HIT, settings=ResponseSettings(0.15, return_s=2.6))
    assert fast.peak_deviation_m < slow.peak_deviation_m
    assert fast.returned_s < slow.returned_s


def test_time_linear_in_frames(kin):
    long = examples.walk(kin, steps=18)  # ~300 frames
    assert long.n_frames >= 289
    short_q = long.Q[:100]
    t0 = time.perf_counter()
    apply_impulse(kin, short_q, long.fps, "Head", 1.0, HIT)
    t_short = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = apply_impulse(kin, long.Q, long.fps, "Head", 1.0, HIT)
    t_long = time.perf_counter() - t0
    assert result.Q.shape == long.Q.shape
    assert t_long < 2.0  # seconds, 300 frames
    assert t_long < 6.0 * t_short * long.n_frames / 100


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"link": "Tail"}, "Tail"),
    ({"time_s": 9.0}, "outside the motion"),
    ({"time_s": -1.0}, "outside the motion"),
])
def test_bad_input(kin, walk, kwargs, fragment):
    from modan_usd.errors import InputError

    args = {"link": "Head", "time_s": 0.5} | kwargs
    with pytest.raises(InputError, match=fragment):
        apply_impulse(kin, walk.Q, walk.fps, args["link"], args["time_s"], HIT)


# --------------------------------------------------------------------------- CLI


@pytest.fixture(scope="module")
def walk_stage(tmp_path_factory, kin, walk):
    from modan_usd.usd.character_writer import write_character
    from modan_usd.usd.pose_io import write_poses
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    stage = new_stage()
    write_character(stage, kin.character)
    write_poses(stage, kin, np.arange(walk.n_frames, dtype=float), walk.Q)
    return save_stage_as(stage, tmp_path_factory.mktemp("impulse") / "walk.usda")


def test_cli_end_to_end(tmp_path, kin, walk, walk_stage):
    from modan_usd.usd.motion_stage import read_samples
    from modan_usd.usd.stage_io import open_stage

    before = digest(walk_stage)
    out = tmp_path / "hit.usda"
    result = modan("impulse", walk_stage, "--link", "Head", "--at", "0.5", "--impulse", "6,0,-4", "-o", out,
                   "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["frame"] == 15 and report["returned_by_end"]
    assert report["skate_mm_per_frame"] < 2.0 and report["contact_error_m"] < 1e-6
    assert report["returned_within_1cm_s"] <= report["return_s"]
    _, Q, _ = read_samples(open_stage(out), kin)
    expected = apply_impulse(kin, walk.Q, walk.fps, "Head", 0.5, HIT).Q
    assert Q.shape == walk.Q.shape
    assert np.abs(Q - expected).max() < 1e-5  # float32 joint rotations on the stage
    assert np.abs(Q[:15] - walk.Q[:15]).max() < 1e-5
    assert digest(walk_stage) == before
    text = modan("impulse", walk_stage, "--link", "Head", "--at", "0.5", "--impulse", "6,0,-4", "-o",
                 tmp_path / "hit2.usdc")
    assert text.returncode == 0, text.stderr
    assert "effective mass" in text.stdout


@pytest.mark.parametrize(("extra", "fragment"), [
    (["--link", "Tail", "--at", "0.5", "--impulse", "1,0,0"], "Tail"),
    (["--link", "Head", "--at", "7.5", "--impulse", "1,0,0"], "outside the motion"),
    (["--link", "Head", "--at", "-0.2", "--impulse", "1,0,0"], "outside the motion"),
    (["--link", "Head", "--at", "0.5", "--impulse", "1,0"], "--impulse"),
    (["--link", "Head", "--at", "0.5", "--impulse", "1,0,0", "--point", "a,b,c"], "--point"),
    (["--link", "Head", "--at", "0.5", "--impulse", "1e9,0,0"], "the response is made for at most 50 m/s"),
])
def test_cli_bad_input(tmp_path, walk_stage, extra, fragment):
    before = digest(walk_stage)
    out = tmp_path / "bad.usda"
    result = modan("impulse", walk_stage, *extra, "-o", out)
    assert_one_line_error(result, fragment)
    assert not out.exists()
    assert digest(walk_stage) == before


def test_cli_refuses_to_overwrite_input(walk_stage):
    before = digest(walk_stage)
    result = modan("impulse", walk_stage, "--link", "Head", "--at", "0.5", "--impulse", "1,0,0", "-o", walk_stage)
    assert_one_line_error(result, "input")
    assert digest(walk_stage) == before
