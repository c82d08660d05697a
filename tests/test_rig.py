"""``modan rig`` on real UsdSkel assets and on synthetic skeletons: roles, masses, read-back, non-destruction."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, digest, modan
from conftest import shared_file
from pxr import Sdf, Usd, UsdGeom, UsdSkel

import modan_usd
from modan_usd.character.rig_estimate import BMI_KG_M2, estimate_links, reference_preset
from modan_usd.character.rig_roles import guess_roles, topology_roles
from modan_usd.usd.character_reader import read_character, read_skeleton, to_numpy
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.rig import rig_file
from modan_usd.usd.stage_io import new_stage, save_stage_as

ASSETS = ("CesiumMan", "RiggedFigure", "RiggedSimple")
LINK_ATTRS = ("modan:mass", "modan:centerOfMass", "modan:diagonalInertia", "modan:principalAxes",
              "modan:jointType", "modan:jointAxis", "modan:joint", "modan:role", "modan:stiffnessWeight",
              "modan:importance", "modan:maxTorque")


def _rest_world(character):
    kin = modan_usd.build_model(character)
    return modan_usd.link_placements(kin, kin.neutral())


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    """Each shared asset rigged once: (input path, output path, result, input digest before)."""
    folder = tmp_path_factory.mktemp("rig")
    out = {}
    for name in ASSETS:
        source = shared_file(f"usdskel/{name}.usdz")
        before = digest(source)
        result = rig_file(source, folder / f"{name}_rig.usda")
        out[name] = (source, folder / f"{name}_rig.usda", result, before)
    return out


def _usdskel_rest_m(stage):
    """UsdSkel's own rest-pose joint world transforms, translations in m (the independent reference)."""
    skel = read_skeleton(stage)
    query = UsdSkel.Cache().GetSkelQuery(skel.skeleton)
    W = to_numpy(query.ComputeJointWorldTransforms(UsdGeom.XformCache(), True))
    W[:, :3, 3] *= UsdGeom.GetStageMetersPerUnit(stage)
    return W


@pytest.mark.parametrize("name", ASSETS)
def test_output_reads_back_builds_and_matches_usdskel(rigged, name):
    source, output, _, before = rigged[name]
    character = read_character(Usd.Stage.Open(str(output)), require_links=True)
    kin = modan_usd.build_model(character)
    assert kin.model.nq == 7 + 4 * (len(character.links) - 1)
    T = modan_usd.link_placements(kin, kin.neutral())
    size = float(np.ptp(T[:, :3, 3], axis=0).max())
    W = _usdskel_rest_m(Usd.Stage.Open(str(source)))
    assert np.abs(T[:, :3, 3] - W[:, :3, 3]).max() < 1e-6 * size
    assert np.abs(T[:, :3, :3] - W[:, :3, :3]).max() < 1e-5  # float32 rest rotations
    assert digest(source) == before  # the input is never modified


@pytest.mark.parametrize("name", ASSETS)
def test_output_only_adds_modan_opinions_and_sublayers_input_relatively(rigged, name):
    source, output, result, _ = rigged[name]
    layer = Sdf.Layer.FindOrOpen(str(output))
    assert len(layer.subLayerPaths) == 1 and not os.path.isabs(layer.subLayerPaths[0])
    assert Path(layer.ComputeAbsolutePath(layer.subLayerPaths[0])).resolve() == source.resolve()
    source_stage = Usd.Stage.Open(str(source))
    src_meta = source_stage.GetRootLayer().pseudoRoot
    for key in ("upAxis", "metersPerUnit", "timeCodesPerSecond"):
        assert layer.pseudoRoot.GetInfo(key) == src_meta.GetInfo(key)
    assert layer.pseudoRoot.GetInfo("kilogramsPerUnit") == 1.0
    links_path = Sdf.Path(result.skel_root).AppendChild("Links")
    specs = []
    layer.Traverse(Sdf.Path.absoluteRootPath, specs.append)
    for path in specs:
        if path.IsPropertyPath():
            assert path.name.startswith("modan:"), path
            assert path.GetPrimPath() == result.skel_root or path.HasPrefix(links_path), path
        elif path.IsPrimPath() and not path.HasPrefix(links_path):
            spec = layer.GetPrimAtPath(path)
            assert spec.specifier == Sdf.SpecifierOver, path  # skeleton and meshes get no opinions


@pytest.mark.parametrize("name", ASSETS)
def test_every_attribute_authored_and_physically_valid(rigged, name):
    _, output, result, _ = rigged[name]
    stage = Usd.Stage.Open(str(output))
    root = stage.GetPrimAtPath(result.skel_root)
    assert "ModanCharacterAPI" in root.GetAppliedSchemas()
    prims = list(root.GetChild("Links").GetChildren())
    assert len(prims) == len(result.character.links)
    for prim in prims:
        for attr in LINK_ATTRS:
            assert prim.GetAttribute(attr).HasAuthoredValue(), (prim.GetPath(), attr)
        if prim.GetAttribute("modan:jointType").Get() == "spherical":
            for dof in ("rotX", "rotY", "rotZ"):
                low = prim.GetAttribute(f"modan:limit:{dof}:low").Get()
                assert low < 0 < prim.GetAttribute(f"modan:limit:{dof}:high").Get() == -low
    for link in result.character.links:
        moments = np.linalg.eigvalsh(link.inertia_kgm2)
        assert link.mass_kg > 0 and (moments > 0).all()
        assert moments.max() <= moments.sum() - moments.max() + 1e-9  # triangle inequality
    assert result.character.links[0].joint_type == "free"
    assert all(link.joint_type == "spherical" for link in result.character.links[1:])


@pytest.mark.parametrize(("name", "height"), [("CesiumMan", 1.507), ("RiggedFigure", 1.450)])
def test_humanoid_assets_get_roles_sides_and_plausible_mass(rigged, name, height):
    _, _, result, _ = rigged[name]
    character = result.character
    roles = [link.role for link in character.links]
    assert all(roles) and len(set(roles)) == len(roles)
    assert result.dof == 48 and character.preset == "humanoid48"
    for link in character.links:  # the asset's own L/R naming agrees with the geometric sides
        if "_L" in link.name:
            assert link.role.endswith("_l"), link.name
        if "_R" in link.name:
            assert link.role.endswith("_r"), link.name
    assert result.height_source == "geometry" and result.height_m == pytest.approx(height, abs=0.01)
    assert character.total_mass_kg == pytest.approx(BMI_KG_M2 * result.height_m**2, rel=1e-5)
    assert 35.0 < character.total_mass_kg < 70.0
    fractions = {link.role: link.mass_kg / 70.0 for link in reference_preset(48).links}
    for link in character.links:
        assert link.mass_kg / character.total_mass_kg == pytest.approx(fractions[link.role], rel=1e-4)
    T = _rest_world(character)
    com = {link.role: T[i, :3, :3] @ link.com_m + T[i, :3, 3] for i, link in enumerate(character.links)}
    for role in (r for r in roles if r.endswith("_l")):  # points owned by mirrored joints mirror
        mirrored = com[role[:-2] + "_r"] * np.array([-1.0, 1.0, 1.0])
        assert np.linalg.norm(com[role] - mirrored) < 0.03, role


def test_rigged_simple_two_bones(rigged):
    _, _, result, _ = rigged["RiggedSimple"]
    assert [link.role for link in result.character.links] == ["pelvis", "spine_lower"]
    assert result.height_m == pytest.approx(9.15, abs=0.01)
    assert result.character.total_mass_kg == pytest.approx(BMI_KG_M2 * result.height_m**2, rel=1e-5)


def _unrigged_builder(tmp_path: Path, dof: int, rename: bool, *, meters_per_unit: float = 1.0,
                      z_up: bool = False, meshes: bool = False) -> Path:
    """A plain UsdSkel humanoid (no MODAN prims), optionally with meaningless joint names, other units, Z up."""
    character = modan_usd.build_humanoid(dof, 1.75, 70.0)
    if rename:
        links = []
        for i, link in enumerate(character.links):
            path = f"{links[link.parent].joint_path}/j{i}" if link.parent >= 0 else f"j{i}"
            links.append(link.with_(name=f"j{i}", joint_path=path))
        character = character.with_links(links)
    character = character.with_(meters_per_skel_unit=meters_per_unit)
    stage = new_stage(up_axis="Z" if z_up else "Y", meters_per_unit=meters_per_unit)
    write_character(stage, character, with_meshes=meshes)
    stage.RemovePrim("/Humanoid/Links")
    stage.GetPrimAtPath("/Humanoid").RemoveAPI("ModanCharacterAPI")
    for attr in stage.GetPrimAtPath("/Humanoid").GetAuthoredAttributes():
        stage.GetPrimAtPath("/Humanoid").RemoveProperty(attr.GetName())
    if z_up:  # stand the Y-up builder up along +Z with a prim transform (it then faces -Y)
        UsdGeom.Xformable(stage.GetPrimAtPath("/Humanoid")).AddRotateXOp().Set(90.0)
    return save_stage_as(stage, tmp_path / f"plain{dof}.usda")


@pytest.mark.parametrize(("meters_per_unit", "z_up"), [(1.0, False), (0.01, False), (0.01, True), (1.0, True)])
def test_rig_units_and_up_axis_with_rigid_meshes(tmp_path, meters_per_unit, z_up):
    path = _unrigged_builder(tmp_path, 48, True, meters_per_unit=meters_per_unit, z_up=z_up, meshes=True)
    result = rig_file(path, tmp_path / "out.usda")
    assert [link.role for link in result.character.links] == [lk.role for lk in modan_usd.build_humanoid(48).links]
    assert result.height_source == "geometry" and result.skinned_points > 0
    assert result.height_m == pytest.approx(1.75, abs=0.05)  # capsule meshes slightly overshoot the stature
    assert result.character.total_mass_kg == pytest.approx(BMI_KG_M2 * result.height_m**2, rel=1e-5)
    assert all(src.inertia == "points" for src in result.sources)
    readback = read_character(Usd.Stage.Open(str(tmp_path / "out.usda")))
    assert readback.up_axis == ("Z" if z_up else "Y")
    np.testing.assert_allclose([lk.mass_kg for lk in readback.links], [lk.mass_kg for lk in result.character.links],
                               rtol=1e-6)


@pytest.mark.parametrize("dof", [40, 48, 54])
def test_topology_heuristic_recovers_builder_roles_without_names(dof):
    character = modan_usd.build_humanoid(dof)
    T = _rest_world(character)
    parents = np.array([link.parent for link in character.links])
    names = [f"j{i}" for i in range(len(parents))]
    assert topology_roles(parents, T[:, :3, 3], character.up_vector, names) == [lk.role for lk in character.links]
    # the same skeleton in a Z-up world facing -Y: sides still come out right
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    z_up = T[:, :3, 3] @ R.T
    assert topology_roles(parents, z_up, np.array([0, 0, 1.0]), names) == [lk.role for lk in character.links]


def test_names_win_and_roles_are_unique():
    character = modan_usd.build_humanoid(54)
    T = _rest_world(character)
    parents = np.array([link.parent for link in character.links])
    names = [f"mixamorig:{link.name}" for link in character.links]
    guesses = guess_roles(names, parents, T[:, :3, 3], character.up_vector)
    assert [g.role for g in guesses] == [link.role for link in character.links]
    assert {g.source for g in guesses} == {"name"}


@pytest.mark.parametrize("rename", [False, True])
def test_rig_without_geometry_uses_joint_extent(tmp_path, rename):
    path = _unrigged_builder(tmp_path, 54, rename)
    result = rig_file(path, tmp_path / "out.usda")
    assert result.height_source == "joints" and result.skinned_points == 0
    assert result.height_m == pytest.approx(1.75, rel=1e-3)  # the builder's own proportions
    assert result.dof == 54
    built = modan_usd.build_humanoid(54, 1.75, 70.0)
    masses = [link.mass_kg * BMI_KG_M2 * 1.75**2 / 70.0 for link in built.links]
    assert [link.mass_kg for link in result.character.links] == pytest.approx(masses, rel=1e-3)


def test_unknown_roles_without_geometry_share_mass_by_length():
    character = modan_usd.build_humanoid(40)
    T = _rest_world(character)
    roles = [link.role for link in character.links]
    roles[1] = ""  # the spine is unknown: its mass follows its segment length
    links, sources = estimate_links(list(character.links), T, roles, np.zeros((0, 3)), np.zeros(0, dtype=int),
                                    dof=40, total_mass_kg=70.0, height_m=1.75)
    assert sum(link.mass_kg for link in links) == pytest.approx(70.0)
    assert sources[1].mass == "length" and sources[0].mass == "preset"
    assert all(link.mass_kg > 0 for link in links)


def test_mass_and_preset_options(tmp_path):
    source = shared_file("usdskel/CesiumMan.usdz")
    result = rig_file(source, tmp_path / "c.usda", dof=54, mass_kg=80.0)
    assert result.character.preset == "humanoid54" and result.mass_source == "given"
    assert result.character.total_mass_kg == pytest.approx(80.0, rel=1e-5)  # clavicles folded into the spine


def test_cli_rig_json(tmp_path):
    source = shared_file("usdskel/CesiumMan.usdz")
    out = tmp_path / "cesium.usda"
    result = modan("rig", source, "-o", out, "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["output"] == str(out) and len(payload["links"]) == 19
    assert payload["preset"] == "humanoid48" and payload["height_source"] == "geometry"
    assert {link["role_source"] for link in payload["links"]} == {"topology"}
    text = modan("rig", source, "-o", tmp_path / "again.usda")
    assert text.returncode == 0 and "19 links" in text.stdout


@pytest.mark.parametrize(("args", "fragments"), [
    (["rig", "{tmp}/nothing.usda", "-o", "{tmp}/out.usda"], ["does not exist"]),
    (["rig", "{tmp}/notusd.usda", "-o", "{tmp}/out.usda"], ["not a readable USD file"]),
    (["rig", "{tmp}/empty.usda", "-o", "{tmp}/out.usda"], ["no SkelRoot"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/out.usda"], ["already has MODAN link prims"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/rigged.usda"], ["is the input file"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/out.usdz"], [".usdz"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/out.usda", "--prim", "/Nope"], ["SkelRoot '/Nope'", "/Humanoid"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/out.usda", "--preset", "41"], ["invalid choice"]),
    (["rig", "{tmp}/rigged.usda", "-o", "{tmp}/out.usda", "--mass", "-1"], ["> 0"]),
])
def test_cli_bad_input_one_line_no_output(tmp_path, args, fragments):
    (tmp_path / "notusd.usda").write_text("this is not usd\n")
    (tmp_path / "empty.usda").write_text("#usda 1.0\n")
    stage = new_stage()
    write_character(stage, modan_usd.build_humanoid(40), with_meshes=False)
    save_stage_as(stage, tmp_path / "rigged.usda")
    before = {p.name: digest(p) for p in tmp_path.iterdir()}
    result = modan(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert_one_line_error(result, *fragments)
    assert {p.name: digest(p) for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize(("extra", "fragment"), [
    (["--mass", "1e300"], "--mass 1e+300 kg is out of range; valid: 0.1 to 100000 kg"),  # was a Pinocchio traceback
    (["--mass", "1e-300"], "--mass 1e-300 kg is out of range"),  # was a 0 kg character
    (["--height", "1e9"], "the character would be 1e+09 m tall (--height); valid: 0.05 to 50 m"),  # was accepted
    (["--height", "1e-9"], "valid: 0.05 to 50 m"),  # was "cannot estimate the height ... give --height"
])
def test_cli_sizes_no_character_can_have_are_refused(tmp_path, extra, fragment):
    source = _unrigged_builder(tmp_path, 40, rename=False)
    before = {p.name: digest(p) for p in tmp_path.iterdir()}
    result = modan("rig", source, "-o", tmp_path / "out.usda", *extra)
    assert_one_line_error(result, fragment)
    assert {p.name: digest(p) for p in tmp_path.iterdir()} == before
