"""The attribute editor without a window: authoring, sources (override / preset / character), revert."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from test_render_support import humanoid_stage, save

import modan_usd
from modan_usd.errors import InputError
from modan_usd.usd.attribute_edit import attribute_sources, revert_link_attribute, set_link_attribute
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.preset_apply import apply_preset
from modan_usd.usd.presets import export_preset
from modan_usd.usd.stage_io import new_stage, open_edit_stage, save_stage_as

THIGH = "LeftUpLeg"


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    stage, _ = humanoid_stage(54, frames=6)
    return save(stage, tmp_path_factory.mktemp("attrs") / "walk.usda")


@pytest.fixture(scope="module")
def preset_applied(tmp_path_factory):
    """A 1.6 m character taking a preset exported from a 1.75 m one (through composition)."""
    folder = tmp_path_factory.mktemp("preset")
    for name, height, mass in (("ref", 1.75, 70.0), ("small", 1.6, 55.0)):
        stage = new_stage()
        write_character(stage, modan_usd.build_humanoid(54, height, mass), with_meshes=False)
        save_stage_as(stage, folder / f"{name}.usda")
    export_preset(folder / "ref.usda", folder / "studio.usda")
    apply_preset(folder / "studio.usda", folder / "small.usda", folder / "small_studio.usda")
    return folder


def test_override_shows_the_edit_layer_and_revert_shows_the_character(walk, tmp_path):
    stage = open_edit_stage(walk, tmp_path / "edit.usda")
    edit_layer = stage.GetEditTarget().GetLayer().identifier
    before = attribute_sources(stage, THIGH)
    assert before["modan:mass"]["kind"] == "character" and before["modan:mass"]["layer"] == str(walk)
    assert {"modan:centerOfMass", "modan:maxTorque", "modan:limit:rotX:low"} <= set(before)

    set_link_attribute(stage, THIGH, "modan:mass", 12.5)
    set_link_attribute(stage, THIGH, "modan:limit:rotX:low", -60.0)
    set_link_attribute(stage, THIGH, "modan:centerOfMass", (0.0, -0.2, 0.01))
    after = attribute_sources(stage, THIGH)
    assert after["modan:mass"] == {"value": 12.5, "layer": edit_layer, "kind": "override"}
    assert after["modan:limit:rotX:low"]["kind"] == "override" and after["modan:limit:rotX:low"]["value"] == -60.0
    assert np.allclose(after["modan:centerOfMass"]["value"], (0.0, -0.2, 0.01))
    assert after["modan:limit:rotX:high"]["kind"] == "character"  # only the edited values move

    assert revert_link_attribute(stage, THIGH, "modan:mass")
    assert not revert_link_attribute(stage, THIGH, "modan:mass")  # nothing left to clear
    reverted = attribute_sources(stage, THIGH)
    assert reverted["modan:mass"] == before["modan:mass"]
    assert reverted["modan:limit:rotX:low"]["kind"] == "override"
    for attr in ("modan:limit:rotX:low", "modan:centerOfMass"):
        revert_link_attribute(stage, THIGH, attr)
    assert attribute_sources(stage, THIGH) == before
    assert "LeftUpLeg" not in stage.GetRootLayer().ExportToString()  # no empty overs left behind


@pytest.mark.parametrize(("attr", "value"), [
    ("modan:mass", 0.0), ("modan:mass", -1.0), ("modan:mass", math.nan), ("modan:mass", "heavy"),
    ("modan:stiffnessWeight", -0.1), ("modan:importance", math.inf), ("modan:maxTorque", -5.0),
    ("modan:limit:rotX:low", 40.0),  # above rotX high (30 deg)
    ("modan:limit:rotX:high", -130.0),  # below rotX low (-120 deg)
    ("modan:centerOfMass", (0.0, math.nan, 0.0)), ("modan:centerOfMass", (0.0, 1.0)),
    ("modan:jointType", 1.0), ("modan:limit:angle:low", -10.0),  # a ball joint has no angle limit
])
def test_bad_values_are_refused_and_nothing_is_written(walk, tmp_path, attr, value):
    stage = open_edit_stage(walk, tmp_path / "edit.usda")
    text = stage.GetRootLayer().ExportToString()
    with pytest.raises(InputError):
        set_link_attribute(stage, THIGH, attr, value)
    assert stage.GetRootLayer().ExportToString() == text


def test_unknown_link_is_an_input_error(walk, tmp_path):
    stage = open_edit_stage(walk, tmp_path / "edit.usda")
    with pytest.raises(InputError, match="LeftUpLeg"):
        set_link_attribute(stage, "LeftUpLg", "modan:mass", 3.0)


def test_a_preset_applied_character_shows_kind_preset_and_revert_returns_to_it(preset_applied, tmp_path):
    folder = preset_applied
    stage = open_edit_stage(folder / "small_studio.usda", tmp_path / "edit.usda")
    sources = attribute_sources(stage, THIGH)
    limit = sources["modan:limit:rotX:low"]
    assert limit["kind"] == "preset" and limit["layer"] == str(folder / "studio.usda")
    assert sources["modan:mass"]["kind"] == "preset"  # scaled by apply into its _ModanScaled_ class
    set_link_attribute(stage, THIGH, "modan:limit:rotX:low", -100.0)
    assert attribute_sources(stage, THIGH)["modan:limit:rotX:low"]["kind"] == "override"
    revert_link_attribute(stage, THIGH, "modan:limit:rotX:low")
    assert attribute_sources(stage, THIGH)["modan:limit:rotX:low"] == limit


# ----------------------------------------------------------------- the viewer's document and rows

pytest.importorskip("moderngl")


def test_document_edit_rereads_the_character_and_saves_only_the_layer(walk, tmp_path):
    from modan_usd_viewer.state import Document

    layer = tmp_path / "walk_edit.usda"
    doc = Document(walk, layer)
    base = sha(walk)
    kin_before = doc.kin
    doc.set_attribute(THIGH, "modan:mass", 11.0)
    doc.set_attribute(THIGH, "modan:limit:rotX:high", 20.0)
    assert doc.dirty and doc.kin is not kin_before
    assert doc.link(THIGH).mass_kg == pytest.approx(11.0)
    assert math.degrees(doc.link(THIGH).limit_high_rad[0]) == pytest.approx(20.0)
    assert doc.attribute_sources(THIGH)["modan:mass"] | {"value": 0} == {"value": 0, "kind": "override",
                                                                        "layer": str(layer)}
    with pytest.raises(InputError):
        doc.set_attribute(THIGH, "modan:mass", -2.0)
    doc.save()
    assert sha(walk) == base
    reopened = Document(walk, layer)
    assert reopened.link(THIGH).mass_kg == pytest.approx(11.0)
    assert reopened.revert_attribute(THIGH, "modan:mass")
    assert reopened.attribute_sources(THIGH)["modan:mass"]["kind"] == "character"
    assert reopened.link(THIGH).mass_kg == pytest.approx(Document(walk).link(THIGH).mass_kg)


def test_editor_rows_have_labels_units_and_sources():
    from modan_usd_viewer.attributes import editor_rows

    rows = editor_rows({
        "modan:mass": {"value": 9.9, "layer": "/x/walk.usda", "kind": "character"},
        "modan:centerOfMass": {"value": (0.0, -0.1, 0.0), "layer": "/x/e.usda", "kind": "override"},
        "modan:limit:rotX:low": {"value": -120.0, "layer": "/x/studio.usda", "kind": "preset"},
        "modan:maxTorque": {"value": 1.0, "layer": "", "kind": "fallback"},
    })
    assert [(r.label, r.unit) for r in rows] == [("mass", "kg"), ("centre of mass", "m"), ("limit x low", "deg"),
                                                 ("max torque", "N m")]
    assert [r.can_revert for r in rows] == [False, True, False, False]
    assert rows[1].is_vector and not rows[0].is_vector
    assert rows[2].source_text == "preset (studio.usda)" and rows[3].source_text == "fallback"
