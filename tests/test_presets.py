"""Studio presets: export, apply through composition, live edits, overrides, size scaling, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, digest, modan
from conftest import shared_file
from pxr import Sdf, Usd

import modan_usd
from modan_usd.usd.character_reader import read_character
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.preset_apply import apply_preset
from modan_usd.usd.presets import export_preset
from modan_usd.usd.rig import rig_file
from modan_usd.usd.stage_io import new_stage, save_stage_as

SIZES = {"small": (1.6, 55.0), "big": (1.9, 90.0)}
THIGH = "/Humanoid/Links/LeftUpLeg"


def _write(folder: Path, name: str, height: float, mass: float) -> Path:
    stage = new_stage()
    write_character(stage, modan_usd.build_humanoid(54, height, mass), with_meshes=False)
    return save_stage_as(stage, folder / f"{name}.usda")


@pytest.fixture()
def studio(tmp_path):
    """A preset exported from a 1.75 m / 70 kg humanoid, applied to a small and a big one."""
    export_preset(_write(tmp_path, "ref", 1.75, 70.0), tmp_path / "studio.usda")
    layers = {}
    for name, (height, mass) in SIZES.items():
        _write(tmp_path, name, height, mass)
        layers[name] = apply_preset(tmp_path / "studio.usda", tmp_path / f"{name}.usda",
                                    tmp_path / f"{name}_studio.usda").layer
    return tmp_path, layers


def _composed(*queries: tuple[Path, str, str]) -> list[float]:
    """Composed values read in a fresh process, so only what is on disk counts."""
    code = ("import json, sys, modan_usd; from pxr import Usd\n"
            "queries = json.loads(sys.argv[1]); stages = [Usd.Stage.Open(f) for f, _, _ in queries]\n"
            "print(json.dumps([s.GetPrimAtPath(p).GetAttribute(a).Get() for s, (_, p, a) in zip(stages, queries)]))")
    arg = json.dumps([[str(f), p, a] for f, p, a in queries])
    out = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def _edit_on_disk(path: Path, prim: str, attr: str, value: float) -> None:
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.GetAttributeAtPath(f"{prim}.{attr}").default = value
    assert layer.Save()


def test_preset_is_class_prims_per_role_not_arrays(studio):
    folder, _ = studio
    layer = Sdf.Layer.FindOrOpen(str(folder / "studio.usda"))
    [root] = layer.rootPrims
    assert root.name == "ModanPreset_studio" and root.specifier == Sdf.SpecifierClass
    roles = root.nameChildren["Roles"].nameChildren
    assert len(roles) == 21 and all(r.specifier == Sdf.SpecifierClass for r in roles)
    thigh = roles["thigh_l"]
    assert thigh.attributes["modan:limit:rotX:low"].default == pytest.approx(-120.0)
    assert thigh.attributes["modanPreset:massFraction"].default == pytest.approx(0.1416, rel=1e-5)
    assert not any(a.typeName.isArray for r in roles for a in r.attributes)


def test_sizes_scale_with_each_character(studio):
    folder, layers = studio
    for name, (height, mass) in SIZES.items():
        composed = read_character(Usd.Stage.Open(str(layers[name])))
        expected = modan_usd.build_humanoid(54, height, mass)
        assert composed.preset == "studio"
        assert composed.total_mass_kg == pytest.approx(mass, rel=1e-6)
        for got, want in zip(composed.links, expected.links, strict=True):
            assert got.mass_kg == pytest.approx(want.mass_kg, rel=1e-5)
            np.testing.assert_allclose(got.com_m, want.com_m, atol=1e-6 * height)
            np.testing.assert_allclose(got.inertia_kgm2, want.inertia_kgm2, atol=1e-6 * mass * height**2)
            assert got.max_torque_nm == pytest.approx(want.max_torque_nm, rel=1e-5)
            np.testing.assert_allclose(got.limit_low_rad, want.limit_low_rad, atol=1e-6)
        modan_usd.build_model(composed)


def test_editing_the_preset_layer_changes_every_character(studio):
    folder, layers = studio
    preset = folder / "studio.usda"
    _edit_on_disk(preset, "/ModanPreset_studio/Roles/thigh_l", "modan:limit:rotX:low", -95.0)
    _edit_on_disk(preset, "/ModanPreset_studio/Roles/thigh_l", "modan:stiffnessWeight", 3.0)
    _edit_on_disk(preset, "/ModanPreset_studio/Character", "modan:gravity", 1.62)
    assert "-95" in preset.read_text()
    queries = []
    for layer in layers.values():
        base = Path(str(layer).replace("_studio", ""))
        queries += [(layer, THIGH, "modan:limit:rotX:low"), (layer, THIGH, "modan:stiffnessWeight"),
                    (layer, "/Humanoid", "modan:gravity"), (base, THIGH, "modan:limit:rotX:low")]
    values = _composed(*queries)
    for i in range(len(layers)):
        assert values[4 * i:4 * i + 3] == pytest.approx([-95.0, 3.0, 1.62])
        # the character's own file still says otherwise: the preset beats its local opinions
        assert values[4 * i + 3] == pytest.approx(-120.0)


def test_override_in_stronger_layer_changes_that_link_only(studio):
    folder, layers = studio
    shot = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    shot.subLayerPaths.append("small_studio.usda")
    spec = Sdf.CreatePrimInLayer(shot, THIGH)
    Sdf.AttributeSpec(spec, "modan:stiffnessWeight", Sdf.ValueTypeNames.Float).default = 7.5
    shot.Save()
    _edit_on_disk(folder / "studio.usda", "/ModanPreset_studio/Roles/thigh_l", "modan:stiffnessWeight", 3.0)
    _edit_on_disk(folder / "studio.usda", "/ModanPreset_studio/Roles/thigh_r", "modan:stiffnessWeight", 3.0)
    values = _composed((folder / "shot.usda", THIGH, "modan:stiffnessWeight"),
                       (folder / "shot.usda", "/Humanoid/Links/RightUpLeg", "modan:stiffnessWeight"),
                       (layers["small"], THIGH, "modan:stiffnessWeight"),
                       (layers["big"], THIGH, "modan:stiffnessWeight"))
    assert values == pytest.approx([7.5, 3.0, 3.0, 3.0])  # the override wins on its link only


def test_reapply_refreshes_baked_values_and_keeps_overrides(studio):
    folder, layers = studio
    layer = Sdf.Layer.FindOrOpen(str(layers["small"]))
    spec = layer.GetPrimAtPath(THIGH)
    Sdf.AttributeSpec(spec, "modan:importance", Sdf.ValueTypeNames.Float).default = 4.0
    layer.Save()
    _edit_on_disk(folder / "studio.usda", "/ModanPreset_studio/Roles/thigh_l", "modanPreset:massFraction", 0.2)
    before = read_character(Usd.Stage.Open(str(layers["small"]))).link("LeftUpLeg").mass_kg
    apply_preset(folder / "studio.usda", folder / "small.usda", layers["small"])
    composed = read_character(Usd.Stage.Open(str(layers["small"])))
    thigh = composed.link("LeftUpLeg")
    assert thigh.importance == 4.0  # the layer's own override survives
    assert thigh.mass_kg > before * 1.3  # the new fraction is baked in, renormalized to the total
    assert composed.total_mass_kg == pytest.approx(55.0, rel=1e-6)
    text = layers["small"].read_text()
    assert text.count("@small.usda@") == 1 and text.count("@studio.usda@") == 1


def test_inputs_never_change(tmp_path):
    character, preset = _write(tmp_path, "c", 1.7, 65.0), tmp_path / "p.usda"
    export_preset(_write(tmp_path, "ref", 1.75, 70.0), preset)
    before = (digest(character), digest(preset))
    apply_preset(preset, character, tmp_path / "out.usda")
    assert (digest(character), digest(preset)) == before


def test_rig_presets_move_between_rigs_in_canonical_axes(tmp_path):
    cesium = rig_file(shared_file("usdskel/CesiumMan.usdz"), tmp_path / "cesium.usda")
    figure = rig_file(shared_file("usdskel/RiggedFigure.usdz"), tmp_path / "figure.usda")
    export_preset(tmp_path / "cesium.usda", tmp_path / "cesium_preset.usda")
    report = apply_preset(tmp_path / "cesium_preset.usda", tmp_path / "figure.usda", tmp_path / "fig_cesium.usda")
    assert len(report.matched) == 19
    assert report.character.total_mass_kg == pytest.approx(figure.character.total_mass_kg, rel=1e-6)

    def com_offsets(character):
        kin = modan_usd.build_model(character)
        T = modan_usd.link_placements(kin, kin.neutral())
        up = T[:, :3, 3] @ character.up_vector
        return np.einsum("nij,nj->ni", T[:, :3, :3], [lk.com_m for lk in character.links]) / np.ptp(up)

    # the two rigs orient their joint frames differently; the world offsets still agree
    np.testing.assert_allclose(com_offsets(report.character), com_offsets(cesium.character), atol=1e-6)


def test_builder_preset_on_rig_skips_other_joint_types(tmp_path):
    rig_file(shared_file("usdskel/CesiumMan.usdz"), tmp_path / "cesium.usda")
    export_preset(_write(tmp_path, "ref", 1.75, 70.0), tmp_path / "studio.usda")
    report = apply_preset(tmp_path / "studio.usda", tmp_path / "cesium.usda", tmp_path / "out.usda")
    assert len(report.joint_type_differs) == 6  # elbows, knees, toes are revolute in the builder
    assert report.character.total_mass_kg == pytest.approx(report.total_mass_kg, rel=1e-6)


def test_cli_export_apply(tmp_path):
    _write(tmp_path, "ref", 1.75, 70.0)
    _write(tmp_path, "small", 1.6, 55.0)
    made = modan("preset", "export", tmp_path / "ref.usda", "-o", tmp_path / "house.usda", "--json")
    assert made.returncode == 0, made.stderr
    assert json.loads(made.stdout)["name"] == "house"
    applied = modan("preset", "apply", tmp_path / "house.usda", tmp_path / "small.usda", "--json")
    assert applied.returncode == 0, applied.stderr
    payload = json.loads(applied.stdout)
    assert payload["layer"] == str(tmp_path / "small_house.usda") and len(payload["matched_links"]) == 21
    assert payload["total_mass_kg"] == pytest.approx(55.0, rel=1e-6)
    text = modan("preset", "apply", tmp_path / "house.usda", tmp_path / "small.usda", "--layer", tmp_path / "l.usda")
    assert text.returncode == 0 and "takes preset 'house'" in text.stdout


@pytest.mark.parametrize(("args", "fragments"), [
    (["preset", "export", "{tmp}/nothing.usda", "-o", "{tmp}/p.usda"], ["does not exist"]),
    (["preset", "export", "{tmp}/plain.usda", "-o", "{tmp}/plain.usda"], ["is the input file"]),
    (["preset", "apply", "{tmp}/plain.usda", "{tmp}/plain.usda", "-o", "{tmp}/o.usda"], ["not a MODAN preset"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/missing.usda", "-o", "{tmp}/o.usda"], ["does not exist"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/plain.usda", "--layer", "{tmp}/plain.usda"], ["character's own"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/plain.usda", "--layer", "{tmp}/p.usda"], ["is the preset"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/applied.usda", "-o", "{tmp}/o.usda"], ["already takes a preset"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/plain.usda", "-o", "{tmp}/o.usdz"], [".usdz"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/plain.usda", "--layer", "{tmp}/junk.usda"], ["not a readable"]),
    (["preset", "apply", "{tmp}/p.usda", "{tmp}/plain.usda", "-o", "{tmp}/o.usda", "--layer", "{tmp}/l.usda"],
     ["not allowed with"]),
])
def test_cli_bad_input_one_line_nothing_written(tmp_path, args, fragments):
    _write(tmp_path, "plain", 1.75, 70.0)
    (tmp_path / "junk.usda").write_text("not usd\n")
    export_preset(tmp_path / "plain.usda", tmp_path / "p.usda")
    apply_preset(tmp_path / "p.usda", tmp_path / "plain.usda", tmp_path / "applied.usda")
    before = {p.name: digest(p) for p in tmp_path.iterdir()}
    result = modan(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert_one_line_error(result, *fragments)
    assert {p.name: digest(p) for p in tmp_path.iterdir()} == before


def test_existing_edit_layer_that_sublayers_the_character_is_converted(tmp_path):
    from modan_usd.usd.stage_io import open_edit_stage, save_edit_layer

    character = _write(tmp_path, "c", 1.7, 65.0)
    export_preset(_write(tmp_path, "ref", 1.75, 70.0), tmp_path / "p.usda")
    _edit_on_disk(tmp_path / "p.usda", "/ModanPreset_p/Roles/thigh_r", "modan:stiffnessWeight", 6.0)
    edits = tmp_path / "edits.usda"
    stage = open_edit_stage(character, edits)  # the usual --layer of other commands: it sublayers the input
    stage.GetPrimAtPath(THIGH).GetAttribute("modan:importance").Set(2.5)
    save_edit_layer(stage, edits, character)
    apply_preset(tmp_path / "p.usda", character, edits)
    layer = Sdf.Layer.FindOrOpen(str(edits))
    assert list(layer.subLayerPaths) == ["p.usda"]  # the character moved from a sublayer to a reference
    composed = read_character(Usd.Stage.Open(str(edits)))
    assert composed.link("LeftUpLeg").importance == 2.5  # the layer's own edit still wins
    assert composed.link("RightUpLeg").stiffness_weight == 6.0  # the preset beats the character's own value
    assert composed.total_mass_kg == pytest.approx(65.0, rel=1e-6)
