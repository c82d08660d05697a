"""The viewer's background jobs and keyframe edits without a window."""

from __future__ import annotations

import hashlib
import threading
import time

import numpy as np
import pytest
from motions import vertical_jump
from test_render_support import humanoid_stage, save

from modan_usd import build_humanoid, build_model
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.pose_io import write_poses
from modan_usd.usd.stage_io import new_stage, save_stage_as

pytest.importorskip("moderngl")

from modan_usd_viewer.jobs import JobRunner, apply_outcome, interpolate_job, optimize_job  # noqa: E402
from modan_usd_viewer.state import Document  # noqa: E402


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----------------------------------------------------------------- the runner


def test_a_job_runs_in_the_background_with_progress_and_result():
    gate = threading.Event()

    def work(job):
        job.report(0.5, "half way")
        gate.wait(5)
        return 42

    runner = JobRunner()
    t0 = time.monotonic()
    job = runner.start("count", work)
    assert time.monotonic() - t0 < 0.5 and runner.busy and runner.poll() is None  # start returns at once
    with pytest.raises(RuntimeError, match="still running"):
        runner.start("other", work)
    for _ in range(100):
        if job.progress == 0.5:
            break
        time.sleep(0.01)
    assert job.progress == 0.5 and job.message == "half way" and not job.done
    gate.set()
    assert job.wait(5)
    assert runner.poll() is job and runner.poll() is None  # delivered once
    assert job.ok and job.result == 42 and job.progress == 1.0 and not runner.busy


def test_failures_and_cancel_keep_a_one_line_message():
    runner = JobRunner()

    def bad_input(job):
        raise InputError("the motion has 1 key(s)")

    job = runner.start("a", bad_input)
    job.wait(5)
    assert not job.ok and job.error == "the motion has 1 key(s)"

    def bug(job):
        return 1 / 0

    job = runner.start("b", bug)
    job.wait(5)
    assert job.error.startswith("ZeroDivisionError") and "\n" not in job.error

    def long(job):
        for i in range(1000):
            job.report(i / 1000)
            time.sleep(0.005)

    job = runner.start("c", long)
    job.cancel()
    job.wait(5)
    assert job.error == "c cancelled" and job.result is None


# ----------------------------------------------------------------- keys


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=12)
    return save(stage, tmp_path_factory.mktemp("jobs") / "walk.usda")


def test_add_and_delete_keys_in_the_layer(walk, tmp_path):
    base = sha(walk)
    doc = Document(walk, tmp_path / "keys.usda")
    assert doc.key_times().size == 0
    q5 = doc.current_q(5.0)
    assert doc.add_key(4.6) == 5.0 and doc.add_key(8.0) == 8.0
    assert list(doc.key_times()) == [5.0, 8.0] and doc.dirty
    doc.reload_motion()
    assert np.allclose(doc.base_q(5.0), q5, atol=1e-5)  # the key holds the pose shown there
    assert doc.delete_key(5.2) == 5.0 and list(doc.key_times()) == [8.0]
    assert doc.delete_key(3.0) is None
    doc.save()
    assert list(Document(walk, tmp_path / "keys.usda").key_times()) == [8.0]
    assert sha(walk) == base


# ----------------------------------------------------------------- the motion solvers as jobs


@pytest.fixture(scope="module")
def jump_keys(tmp_path_factory):
    kin = build_model(build_humanoid(54))
    keys = vertical_jump().keyframes()
    stage = new_stage()
    write_character(stage, kin.character)
    write_poses(stage, kin, keys.times_s * 30.0, keys.Q, key=True)
    return save_stage_as(stage, tmp_path_factory.mktemp("jump") / "jump_keys.usda"), keys


def test_interpolate_then_optimize_in_the_background(jump_keys, tmp_path):
    path, keys = jump_keys
    base = sha(path)
    doc = Document(path, tmp_path / "jump_edit.usda")
    runner = JobRunner()

    job = runner.start("interpolate", interpolate_job(doc.edit_stage, doc.character))
    assert job.wait(300), "interpolate did not finish"
    assert job.ok, job.error
    outcome = job.result
    assert outcome.Q.shape[0] == 52 and outcome.metrics_after["key_deviation_mm"] < 1.0
    assert apply_outcome(doc.edit_stage, doc.kin, outcome)
    doc.reload_motion()
    assert list(doc.key_times()) == pytest.approx(list(keys.times_s * 30.0))

    job = runner.start("optimize", optimize_job(doc.edit_stage, doc.character, max_iter=3))
    progress_seen = []
    while not job.done:
        progress_seen.append(job.progress)
        time.sleep(0.05)
    assert job.ok, job.error
    outcome = job.result
    assert outcome.kind == "optimize" and set(outcome.metrics_before) == set(outcome.metrics_after)
    assert outcome.metrics_after["root_force_rms_N"] <= outcome.metrics_before["root_force_rms_N"]
    assert max(progress_seen) <= 1.0 and job.progress == 1.0
    assert apply_outcome(doc.edit_stage, doc.kin, outcome)
    from modan_usd.usd.motion_stage import read_results

    results = read_results(doc.edit_stage)
    assert results is not None and results["contact_forces_N"].shape[0] == 52
    assert sha(path) == base


def test_solver_inputs_are_checked_on_the_main_thread(walk, tmp_path):
    doc = Document(walk, tmp_path / "e.usda")
    with pytest.raises(StageError, match="key"):
        interpolate_job(doc.edit_stage, doc.character)  # no keys
    with pytest.raises(InputError):
        optimize_job(doc.edit_stage, doc.character, max_iter=0)


def test_plots_show_angles_and_after_optimize_torques_and_foot_forces(jump_keys, tmp_path):
    from modan_usd.usd.attribute_edit import read_result_samples
    from modan_usd_viewer.plots import link_series

    path, _ = jump_keys
    doc = Document(path, tmp_path / "plots.usda")
    runner = JobRunner()
    for name, work in (("interpolate", lambda: interpolate_job(doc.edit_stage, doc.character)),
                       ("optimize", lambda: optimize_job(doc.edit_stage, doc.character, max_iter=2))):
        job = runner.start(name, work())
        assert job.wait(300) and job.ok, job.error
        apply_outcome(doc.edit_stage, doc.kin, job.result)
        doc.reload_motion()
    frames, Q = doc.recording.merged()
    angles_only = link_series(doc.kin, "LeftUpLeg", frames, Q)
    assert [s.title for s in angles_only.series] == ["joint angles"]
    assert angles_only.series[0].values.shape == (len(frames), 3)
    results = read_result_samples(doc.edit_stage)
    foot = link_series(doc.kin, "LeftFoot", frames, Q, results)
    assert [s.title for s in foot.series] == ["joint angles", "joint torques", "contact forces"]
    torques, forces = foot.series[1], foot.series[2]
    assert torques.values.shape == (52, 3) and np.isfinite(torques.values).all()
    assert forces.values.shape[0] == 52 and forces.values.max() > 0  # the jump stands on its feet
    root = link_series(doc.kin, doc.link_names[0], frames, Q, results)
    assert [s.title for s in root.series] == ["joint angles", "root residual"]
    assert root.series[1].values.shape == (52, 2) and np.isfinite(root.series[1].values).all()
    assert read_result_samples(Document(path).edit_stage)["joint_torques"] is None


# ----------------------------------------------------------------- in the window (Xvfb)


def test_window_edits_an_attribute_interpolates_optimizes_and_keys(jump_keys, tmp_path):
    """A scripted session: attribute edit, Interpolate, Optimize (background, waited for), + Key, Save."""
    import json

    from test_viewer_window import view

    from modan_usd.usd.attribute_edit import attribute_sources, read_result_samples
    from modan_usd.usd.motion_stage import read_samples
    from modan_usd.usd.stage_io import open_stage

    path, keys = jump_keys
    base = sha(path)
    layer, shot = tmp_path / "session.usda", tmp_path / "shot.png"
    script = [{"at": 1, "action": "select", "link": "LeftFoot"},
              {"at": 2, "action": "set_attribute", "link": "LeftFoot", "attr": "modan:mass", "value": 3.0},
              {"at": 2, "action": "set_attribute", "link": "LeftFoot", "attr": "modan:mass", "value": -1.0},
              {"at": 3, "action": "interpolate"}, {"at": 4, "action": "wait"},
              {"at": 5, "action": "optimize"}, {"at": 6, "action": "wait"},
              {"at": 7, "action": "time", "time": 20}, {"at": 8, "action": "add_key"}, {"at": 9, "action": "save"}]
    (tmp_path / "s.json").write_text(json.dumps(script))
    done = view(path, "--layer", layer, "--frames", 14, "--script", tmp_path / "s.json", "--screenshot", shot,
                timeout=300)
    assert done.returncode == 0, done.stderr
    assert shot.exists() and sha(path) == base
    stage = open_stage(layer)
    sources = attribute_sources(stage, "LeftFoot")
    assert sources["modan:mass"]["value"] == 3.0 and sources["modan:mass"]["layer"] == str(layer)  # -1 refused
    kin = build_model(build_humanoid(54))
    codes, _, is_key = read_samples(stage, kin)
    assert codes.size == 52
    assert np.allclose(codes[is_key], np.union1d(np.round(keys.times_s * 30.0, 6), [20.0]))
    assert read_result_samples(stage)["joint_torques"][1].shape[0] == 52


def test_window_typing_into_the_mass_field_writes_the_layer_and_revert_clears_it(jump_keys, tmp_path):
    """Real ImGui input: click the field, type, Enter; then the Revert button of another edit."""
    import json

    from test_viewer_window import view

    from modan_usd.usd.attribute_edit import attribute_sources
    from modan_usd.usd.stage_io import open_stage

    path, _ = jump_keys
    layer = tmp_path / "typed.usda"
    script = [{"at": 1, "action": "select", "link": "LeftFoot"},
              {"at": 3, "mouse_to_widget": "modan:mass"}, {"at": 4, "press": 0}, {"at": 5, "release": 0},
              {"at": 7, "text": "4.25"}, {"at": 9, "key": "enter"},
              {"at": 11, "action": "set_attribute", "link": "LeftFoot", "attr": "modan:importance", "value": 2.0},
              {"at": 13, "mouse_to_widget": "revert:modan:importance"}, {"at": 14, "press": 0},
              {"at": 15, "release": 0}, {"at": 17, "action": "save"}]
    (tmp_path / "s.json").write_text(json.dumps(script))
    done = view(path, "--layer", layer, "--frames", 19, "--script", tmp_path / "s.json")
    assert done.returncode == 0, done.stderr
    sources = attribute_sources(open_stage(layer), "LeftFoot")
    assert sources["modan:mass"]["value"] == pytest.approx(4.25)
    assert sources["modan:importance"]["layer"] == str(path)  # reverted: the character's value again


def test_a_failing_job_is_reported_and_changes_nothing(walk, tmp_path):
    from modan_usd_viewer.app import App

    app = App(Document(walk, tmp_path / "f.usda"))
    before = app.doc.edit_stage.GetRootLayer().ExportToString()
    app.run_interpolate()  # the walk has no keys: refused on the main thread
    assert "needs at least 2" in app.job_report and not app.jobs.busy

    def fails(job):
        raise InputError("the contacts cannot hold frame 3")

    app.jobs.start("optimize", fails).wait(5)
    app.poll_jobs()
    assert app.job_report == "optimize failed: the contacts cannot hold frame 3 (the motion is unchanged)"
    assert not app.doc.dirty and app.outcome is None
    assert app.doc.edit_stage.GetRootLayer().ExportToString() == before
