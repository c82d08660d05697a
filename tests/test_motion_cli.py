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
