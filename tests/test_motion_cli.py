"""``modan interpolate``, ``optimize`` and ``metrics`` end to end on a jump made from keys."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, digest, modan
from motions import vertical_jump

from modan_usd import build_humanoid, build_model
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_stage import read_results, read_samples
from modan_usd.usd.pose_io import write_poses
from modan_usd.usd.stage_io import new_stage, open_stage, save_stage_as


@pytest.fixture(scope="module")
def keyed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("motion")
    kin = build_model(build_humanoid(54))
    keys = vertical_jump().keyframes()
    stage = new_stage()
    write_character(stage, kin.character)
    write_poses(stage, kin, keys.times_s * 30.0, keys.Q, key=True)
    return save_stage_as(stage, folder / "jump_keys.usda"), keys


def test_interpolate_optimize_metrics(tmp_path, keyed):
    path, keys = keyed
    before = digest(path)
    interp = tmp_path / "interp.usda"
    result = modan("interpolate", path, "--layer", interp, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["frames"] == 52
    stage = open_stage(interp)
    kin = build_model(build_humanoid(54))
    codes, Q, is_key = read_samples(stage, kin)
    assert codes.size == 52 and is_key.sum() == keys.n_keys
    metrics = json.loads(modan("metrics", interp, "--json").stdout)
    assert set(metrics) >= {"root_force_rms_N", "skate_mm_per_frame", "jerk_rms", "key_deviation_mm"}

    optimized = tmp_path / "opt.usda"
    result = modan("optimize", interp, "--layer", optimized, "--json")
    assert result.returncode in (0, 1), result.stderr
    report = json.loads(result.stdout)
    b, a = report["metrics_before"], report["metrics_after"]
    assert a["root_force_rms_N"] <= 0.1 * b["root_force_rms_N"]
    assert a["key_deviation_mm"] <= 1.0 and a["range_violations"] == 0
    assert (tmp_path / "opt.report.json").exists() and (tmp_path / "opt.report.png").exists()
    results = read_results(open_stage(optimized))
    assert results is not None and results["contact_forces_N"].shape[0] == 52
    assert np.isfinite(results["contact_forces_N"]).all()
    assert digest(path) == before
    log = report["iteration_log"]
    assert len(log) == report["iterations"] and log[0]["iteration"] == 1
    assert {"correction_sq", "step", "merit", "stuck_correction_sq"} <= set(log[0])

    plain = tmp_path / "plain.usda"
    result = modan("optimize", interp, "--layer", plain, "--plain-relaxation", "--json")
    assert result.returncode in (0, 1), result.stderr
    k = kin.character.environment.relaxation
    assert max(r["step"] for r in log) > k  # by default the tail stretches some steps
    assert all(0.0 <= r["step"] <= k for r in json.loads(result.stdout)["iteration_log"])


@pytest.mark.parametrize(("command", "extra", "fragment"), [
    ("interpolate", [], "needs at least 2"),
    ("optimize", ["--relaxation", "1.5"], "strictly between 0 and 1"),
    ("optimize", ["--tolerance", "-1"], "non-negative"),
    ("optimize", ["--max-iter", "0"], ">= 1"),
])
def test_bad_input(tmp_path, keyed, command, extra, fragment):
    path, _ = keyed
    target = path
    if command == "interpolate":
        bare = tmp_path / "bare.usda"
        assert modan("new", "-o", bare).returncode == 0
        target = bare
    else:
        target = tmp_path / "interp.usda"
        assert modan("interpolate", path, "--layer", target).returncode == 0
    layer = tmp_path / "out.usda"
    assert_one_line_error(modan(command, target, *extra, "--layer", layer), fragment)
    assert not layer.exists()


@pytest.mark.parametrize("command", ["interpolate", "optimize"])
def test_the_input_as_layer_is_refused_before_any_work(tmp_path, keyed, command):
    path, _ = keyed
    target = path
    if command == "optimize":
        target = tmp_path / "interp.usda"
        assert modan("interpolate", path, "--layer", target).returncode == 0
    before = digest(target)
    result = modan(command, target, "--layer", target)  # the optimizer's progress bar once ran first
    assert_one_line_error(result, "is the input file")
    assert digest(target) == before


def test_a_frame_rate_that_would_make_a_huge_grid_is_refused_before_any_work(tmp_path, keyed):
    path, _ = keyed
    layer = tmp_path / "out.usda"
    result = modan("interpolate", path, "--fps", "1e9", "--layer", layer, timeout=60)  # was out of memory
    assert_one_line_error(result, "1e+09 fps", "frames (at most 200000); choose a lower fps")
    assert not layer.exists()


def test_interpolate_holds_the_stage_pins_over_their_range(tmp_path, keyed):
    """A ModanPin (kind pin) with a target over time codes 3..9 holds on those frames; --no-stored-pins ignores it."""
    from modan_usd.character.annotations import StoredPin
    from modan_usd.character.pinocchio_model import link_placements
    from modan_usd.usd.annotations_io import write_pins
    from modan_usd.usd.character_reader import find_skel_root

    path, keys = keyed
    kin = build_model(build_humanoid(54))
    hand = kin.character.index("LeftHand")
    free = tmp_path / "free.usda"
    assert modan("interpolate", path, "--layer", free).returncode == 0
    _, Q_free, _ = read_samples(open_stage(free), kin)
    target = link_placements(kin, Q_free[3])[hand, :3, 3] + np.array([0.0, 0.03, 0.0])
    stage = open_stage(path)
    write_pins(stage, find_skel_root(stage), kin.character,
               [StoredPin("HandPin", "LeftHand", mode="position", p_world_target_m=target, importance=10.0,
                          start_time=3.0, end_time=9.0)])
    pinned = save_stage_as(stage, tmp_path / "pinned_keys.usda")
    before = digest(pinned)
    out = tmp_path / "interp.usda"
    result = modan("interpolate", pinned, "--layer", out, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["stored_pins"] == ["HandPin"]
    codes, Q, _ = read_samples(open_stage(out), kin)
    p = np.array([link_placements(kin, q)[hand, :3, 3] for q in Q])
    inside = (codes >= 3) & (codes <= 9)
    assert np.linalg.norm(p[inside] - target, axis=1).max() < 2e-3
    assert np.linalg.norm(p[codes == 12] - target, axis=1).min() > 0.01  # after the range: free again
    ignored = tmp_path / "ignored.usda"
    result = modan("interpolate", pinned, "--layer", ignored, "--no-stored-pins", "--json")
    assert json.loads(result.stdout)["stored_pins"] == []
    np.testing.assert_allclose(read_samples(open_stage(ignored), kin)[1], Q_free, atol=1e-6)
    assert digest(pinned) == before
