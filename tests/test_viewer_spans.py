"""Recorded spans as USD layers (no window): undo, redo, mute with USD layer muting, keep, save."""

from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pytest
from test_render_support import humanoid_stage, save

pytest.importorskip("moderngl")

from modan_usd_viewer import span_layers  # noqa: E402
from modan_usd_viewer.state import Document, PoseDrag  # noqa: E402

FEET = ("LeftFoot", "RightFoot")


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=24)
    return save(stage, tmp_path_factory.mktemp("spans") / "walk.usda")


def _record(doc: Document, link: str, times, offset) -> object:
    drag = PoseDrag(doc.kin, doc.base_q(times[0]), link, FEET)
    rec = doc.recording
    rec.begin(link)
    for t in times:
        rec.add(t, drag.solve_over(doc.base_q(t), np.asarray(offset, dtype=float)))
    span = rec.end()
    span_layers.commit(doc, span)
    return span


def _shown(doc: Document, stage=None) -> np.ndarray:
    from modan_usd.usd.motion_io import read_motion

    return read_motion(stage or doc.edit_stage, doc.kin, doc.frames)[1]


def test_each_span_has_a_layer_that_muting_hides_and_unmuting_shows(walk, tmp_path):
    from modan_usd.usd.recording_layers import is_span_muted
    from modan_usd.usd.recording_layers import span_layers as attached

    before = sha(walk)
    doc = Document(walk, tmp_path / "rec.usda")
    a = _record(doc, "RightHand", [3, 4, 5, 6, 7, 8], [0.0, 0.15, 0.1])
    b = _record(doc, "LeftHand", [6, 7, 8, 9, 10], [0.0, 0.1, -0.1])
    assert attached(doc.edit_stage) == [b.layer.identifier, a.layer.identifier]  # strongest first
    np.testing.assert_allclose(_shown(doc), doc.recording.merged()[1], atol=1e-5)
    base = doc.base_Q
    assert np.abs(_shown(doc)[3] - base[3]).max() > 1e-2

    span_layers.set_muted(doc, 0, True)  # mute A: USD layer muting, B still shows
    assert is_span_muted(doc.edit_stage, a.layer) and a.muted
    shown = _shown(doc)
    np.testing.assert_allclose(shown[[3, 4, 5]], base[[3, 4, 5]], atol=1e-5)  # A's own frames: the base
    np.testing.assert_allclose(shown[9], b.poses[9.0], atol=1e-5)
    np.testing.assert_allclose(shown, doc.recording.merged()[1], atol=1e-5)
    assert np.abs(shown[9] - base[9]).max() > 1e-2  # B's frames still edited

    span_layers.set_muted(doc, 0, False)
    np.testing.assert_allclose(_shown(doc)[3], a.poses[3.0], atol=1e-5)
    span_layers.set_muted(doc, 1, True)  # mute the top span: A shows alone
    np.testing.assert_allclose(_shown(doc)[9], base[9], atol=1e-5)
    np.testing.assert_allclose(_shown(doc)[7], a.poses[7.0], atol=1e-5)
    span_layers.set_muted(doc, 1, False)
    with pytest.raises(IndexError):
        span_layers.set_muted(doc, 5, True)
    assert sha(walk) == before and not (tmp_path / "rec.usda").exists()


def test_undo_redo_take_the_layer_out_and_back(walk, tmp_path):
    from modan_usd.usd.recording_layers import span_layers as attached

    doc = Document(walk, tmp_path / "rec.usda")
    a = _record(doc, "RightHand", [2, 3, 4], [0.0, 0.15, 0.1])
    b = _record(doc, "RightHand", [3, 4, 5], [0.1, 0.0, 0.1])
    assert span_layers.undo(doc) is b and attached(doc.edit_stage) == [a.layer.identifier]
    np.testing.assert_allclose(_shown(doc)[5], doc.base_Q[5], atol=1e-5)
    np.testing.assert_allclose(_shown(doc)[3], a.poses[3.0], atol=1e-5)
    span_layers.set_muted(doc, 0, True)  # changed under the undone span: redo rewrites its layer
    assert span_layers.redo(doc) is b
    np.testing.assert_allclose(_shown(doc)[2], doc.base_Q[2], atol=1e-5)
    np.testing.assert_allclose(_shown(doc)[4], b.poses[4.0], atol=1e-5)
    assert span_layers.undo(doc) is b and span_layers.undo(doc) is a and span_layers.undo(doc) is None
    np.testing.assert_allclose(_shown(doc), doc.base_Q, atol=1e-5)
    assert attached(doc.edit_stage) == []


def test_save_merges_the_shown_spans_and_keeps_them_mutable(walk, tmp_path):
    from modan_usd.usd.stage_io import open_stage

    before = sha(walk)
    layer = tmp_path / "rec.usda"
    doc = Document(walk, layer)
    a = _record(doc, "RightHand", [3, 4, 5], [0.0, 0.15, 0.1])
    doc.save()
    np.testing.assert_allclose(_shown(doc, open_stage(layer))[4], a.poses[4.0], atol=1e-5)
    span_layers.set_muted(doc, 0, True)  # still mutable after the save
    np.testing.assert_allclose(_shown(doc)[4], doc.base_Q[4], atol=1e-5)
    doc.save()  # a muted span is not in the file
    np.testing.assert_allclose(_shown(doc, open_stage(layer)), doc.base_Q, atol=1e-5)
    reopened = Document(walk, layer)  # the saved layer, reopened as an existing layer, saves in place too
    b = _record(reopened, "LeftHand", [6, 7], [0.0, 0.1, 0.0])
    reopened.save()
    span_layers.set_muted(reopened, 0, True)
    np.testing.assert_allclose(_shown(reopened)[6], reopened.base_Q[6], atol=1e-5)  # root not flattened in memory
    on_disk = shutil.copy(layer, tmp_path / "copy.usda")  # this process's registry holds the layer as in memory
    np.testing.assert_allclose(_shown(reopened, open_stage(on_disk))[6], b.poses[6.0], atol=1e-5)
    assert sha(walk) == before


def test_keep_merges_into_the_recording_layer_and_drops_the_layers(walk, tmp_path):
    from modan_usd.usd.recording_layers import span_layers as attached
    from modan_usd.usd.stage_io import open_stage

    before = sha(walk)
    layer = tmp_path / "rec.usda"
    doc = Document(walk, layer)
    a = _record(doc, "RightHand", [3, 4, 5], [0.0, 0.15, 0.1])
    b = _record(doc, "LeftHand", [10, 11], [0.0, 0.1, 0.0])
    span_layers.set_muted(doc, 1, True)
    assert span_layers.keep(doc) == (1, 1)
    assert attached(doc.edit_stage) == [] and not doc.recording.spans
    shown = _shown(doc)
    np.testing.assert_allclose(shown[4], a.poses[4.0], atol=1e-5)
    np.testing.assert_allclose(shown[10], doc.base_Q[10], atol=1e-5)  # the muted span was dropped
    assert not np.allclose(shown[10], b.poses[10.0], atol=1e-3)
    np.testing.assert_allclose(doc.base_Q, shown, atol=1e-5)  # the kept motion is the new base
    assert not doc.edit_stage.GetMutedLayers()
    doc.save()
    np.testing.assert_allclose(_shown(doc, open_stage(layer)), shown, atol=1e-5)
    assert sha(walk) == before


# ----------------------------------------------------------------- optimize after recording


def test_optimize_after_recording_rewrites_the_span_window_only(walk, tmp_path):
    from modan_usd_viewer.jobs import JobRunner
    from modan_usd_viewer.span_optimize import PAD_FRAMES, apply_span_outcome, span_optimize_job

    before = sha(walk)
    doc = Document(walk, tmp_path / "opt.usda")
    span = _record(doc, "RightHand", [8, 9, 10, 11], [0.0, 0.15, 0.1])
    recorded = _shown(doc)
    job = JobRunner().start("optimize span", span_optimize_job(doc, 0, max_iter=3))
    assert job.wait(120) and job.ok, job.error
    outcome = job.result
    assert outcome.kind == "optimize_span" and outcome.span_index == 0 and outcome.metrics_after
    assert list(outcome.time_codes) == list(range(8 - PAD_FRAMES, 11 + PAD_FRAMES + 1))
    assert apply_span_outcome(doc, outcome)
    shown = _shown(doc)
    window = np.isin(doc.frames, outcome.time_codes)
    np.testing.assert_allclose(shown[~window], recorded[~window], atol=1e-5)  # outside the window: as recorded
    np.testing.assert_allclose(shown[window], outcome.Q, atol=1e-5)
    assert np.abs(shown[window] - recorded[window]).max() > 1e-4  # the optimizer changed the window
    assert sorted(span.poses) == list(outcome.time_codes)  # the span owns the optimized frames: mute hides them
    span_layers.set_muted(doc, 0, True)
    np.testing.assert_allclose(_shown(doc), doc.base_Q, atol=1e-5)
    assert sha(walk) == before


def test_a_failed_span_optimize_is_reported_and_changes_nothing(walk, tmp_path):
    from modan_usd.errors import InputError
    from modan_usd_viewer.app import App
    from modan_usd_viewer.jobs import MotionOutcome
    from modan_usd_viewer.span_optimize import apply_span_outcome, span_optimize_job

    app = App(Document(walk, tmp_path / "fail.usda"))
    span = _record(app.doc, "RightHand", [8, 9], [0.0, 0.1, 0.0])
    shown = _shown(app.doc)

    def fails(job):
        raise InputError("the contacts cannot hold frame 9")

    app.jobs.start("optimize span", fails).wait(5)
    app.poll_jobs()
    assert app.job_report == "optimize span failed: the contacts cannot hold frame 9 (the motion is unchanged)"
    diverged = MotionOutcome(
        "optimize_span", np.array([8.0, 9.0]), np.zeros((2, app.doc.kin.nq)), "diverged", write=False, span_index=0
    )
    assert not apply_span_outcome(app.doc, diverged)
    np.testing.assert_allclose(_shown(app.doc), shown, atol=1e-6)
    assert sorted(span.poses) == [8.0, 9.0]
    with pytest.raises(InputError):
        span_optimize_job(app.doc, 4)
    app.run_span_optimize(7)  # an unknown span: refused in the status line
    assert "refused" in app.state.status and not app.jobs.busy


def test_span_layers_keep_the_time_codes_of_a_30_fps_stage(tmp_path):
    """A new layer has 24 time codes per second; USD would time-scale a span layer of another rate."""
    from test_render_support import walk_q

    from modan_usd import build_humanoid, build_model
    from modan_usd.usd.character_writer import write_character
    from modan_usd.usd.motion_io import write_motion
    from modan_usd.usd.stage_io import new_stage, save_stage_as

    kin = build_model(build_humanoid(54))
    stage = new_stage(time_codes_per_second=30.0)
    write_character(stage, kin.character)
    times = np.arange(30, dtype=float)
    write_motion(stage, kin, times, walk_q(kin, times), "/Humanoid/Animations/Walk")
    doc = Document(save_stage_as(stage, tmp_path / "walk30.usda"), tmp_path / "rec.usda")
    assert doc.fps == 30.0
    span = _record(doc, "RightHand", [10, 11, 12, 13, 14], [0.05, 0.2, 0.0])
    hand = doc.link_names.index("RightHand")
    shown = _shown(doc)
    for t in (0, 12, 14, 20):
        want = span.poses[float(t)] if float(t) in span.poses else doc.base_Q[t]
        np.testing.assert_allclose(doc.link_positions(shown[t])[hand], doc.link_positions(want)[hand], atol=1e-5)


def test_a_key_added_over_a_pending_span_keeps_it(walk, tmp_path):
    doc = Document(walk, tmp_path / "k.usda")
    span = _record(doc, "RightHand", [5, 6, 7], [0.0, 0.15, 0.1])
    assert doc.add_key(6.0) == 6.0 and not doc.recording.spans  # kept into the layer first
    hand = doc.link_names.index("RightHand")
    shown = _shown(doc)
    for t in (5, 6, 7):
        np.testing.assert_allclose(
            doc.link_positions(shown[t])[hand], doc.link_positions(span.poses[float(t)])[hand], atol=1e-5
        )
    assert list(doc.key_times()) == [6.0]
