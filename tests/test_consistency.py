"""The structure consistency checker (paper function 7): presets pass, each injected defect is found."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdSkel, UsdValidation, Vt

import modan_usd
from modan_usd.character.consistency import (
    DEFAULT_ASYMMETRY_TOLERANCE,
    check_character,
    check_inertia,
    check_limits,
    mirrored_limits,
)
from modan_usd.errors import InputError, StageError
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.consistency import (
    MODAN_VALIDATORS,
    VALIDATOR_KEYWORD,
    CheckReport,
    check_stage,
    check_stage_file,
)
from modan_usd.usd.stage_io import new_stage, save_stage_as
from tests.conftest import shared_file

ROOT = "/Humanoid"
LINKS = f"{ROOT}/Links"


@pytest.fixture(scope="module")
def humanoid54() -> modan_usd.Character:
    return modan_usd.build_humanoid(54, 1.75, 70.0)


@pytest.fixture()
def stage(humanoid54: modan_usd.Character) -> Usd.Stage:
    """A fresh, valid 54-DOF humanoid stage to inject one defect into."""
    st = new_stage()
    write_character(st, humanoid54)
    return st


def issue_codes(report: CheckReport) -> tuple[set[str], set[str]]:
    return {i.code for i in report.errors}, {i.code for i in report.warnings}


def assert_only(report: CheckReport, code: str, *, severity: str = "error", path: str | None = None) -> None:
    errors, warnings = issue_codes(report)
    expected = ({code}, set()) if severity == "error" else (set(), {code})
    assert (errors, warnings) == expected, [i.format() for i in report.issues]
    if path is not None:
        assert {i.path for i in report.issues} == {path}, [i.format() for i in report.issues]


# ---------------------------------------------------------------- presets


@pytest.mark.parametrize("dof", modan_usd.PRESET_DOFS)
def test_every_preset_passes_in_memory_and_on_stage(humanoids, dof: int) -> None:
    assert check_character(humanoids[dof]) == []
    st = new_stage()
    write_character(st, humanoids[dof])
    report = check_stage(st)
    assert report.ok and report.errors == () and report.warnings == (), [i.format() for i in report.issues]


@pytest.mark.parametrize("dof", modan_usd.PRESET_DOFS)
def test_presets_mirror_exactly(humanoids, dof: int) -> None:
    character = humanoids[dof]
    for link in character.links:
        if link.name.startswith("Right"):
            left = character.link("Left" + link.name.removeprefix("Right"))
            low, high = mirrored_limits(link)
            np.testing.assert_allclose(low, left.limit_low_rad)
            np.testing.assert_allclose(high, left.limit_high_rad)


# ---------------------------------------------------------------- injected defects, one per test


def test_non_positive_mass(stage: Usd.Stage) -> None:
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:mass").Set(-1.0)
    report = check_stage(stage)
    assert_only(report, "mass.non_positive", path=f"{LINKS}/Spine")
    assert "mass is -1 kg; must be > 0" in report.errors[0].format()
    assert report.errors[0].link == "Spine"


def test_non_finite_mass(stage: Usd.Stage) -> None:
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:mass").Set(float("nan"))
    assert_only(check_stage(stage), "mass.not_finite", path=f"{LINKS}/Spine")


def test_limit_low_not_below_high(stage: Usd.Stage) -> None:
    prim = stage.GetPrimAtPath(f"{LINKS}/Spine")
    prim.GetAttribute("modan:limit:rotX:low").Set(30.0)
    prim.GetAttribute("modan:limit:rotX:high").Set(10.0)
    assert_only(check_stage(stage), "limit.low_ge_high", path=f"{LINKS}/Spine")


def test_rest_pose_outside_limits(stage: Usd.Stage) -> None:
    prim = stage.GetPrimAtPath(f"{LINKS}/Spine")
    prim.GetAttribute("modan:limit:rotX:low").Set(10.0)
    prim.GetAttribute("modan:limit:rotX:high").Set(20.0)
    assert_only(check_stage(stage), "rest.outside_limits", path=f"{LINKS}/Spine")


def test_rest_pose_on_a_bound_is_inside(humanoid54: modan_usd.Character) -> None:
    link = humanoid54.link("Spine").with_(limit_low_rad=np.zeros(3), limit_high_rad=np.radians([10.0, 10.0, 10.0]))
    assert check_limits(link) == []
    link = link.with_(limit_low_rad=np.radians([-10.0, -10.0, -10.0]), limit_high_rad=np.zeros(3))
    assert check_limits(link) == []


def test_missing_link_prim(stage: Usd.Stage) -> None:
    stage.RemovePrim(f"{LINKS}/Spine")
    report = check_stage(stage)
    assert_only(report, "link.missing_prim", path=f"{ROOT}/Skeleton")
    assert "missing link prim for joint 'Hips/Spine'" in report.errors[0].message


def test_two_link_prims_for_one_joint(stage: Usd.Stage) -> None:
    layer = stage.GetRootLayer()
    assert Sdf.CopySpec(layer, f"{LINKS}/Spine", layer, f"{LINKS}/SpineCopy")
    report = check_stage(stage)
    assert_only(report, "link.duplicate_joint", path=f"{LINKS}/SpineCopy")
    assert f"{LINKS}/Spine" in report.errors[0].message


def test_link_prim_naming_no_joint(stage: Usd.Stage) -> None:
    layer = stage.GetRootLayer()
    assert Sdf.CopySpec(layer, f"{LINKS}/Spine", layer, f"{LINKS}/Extra")
    stage.GetPrimAtPath(f"{LINKS}/Extra").GetAttribute("modan:joint").Set("Hips/Nope")
    report = check_stage(stage)
    assert_only(report, "link.unknown_joint", path=f"{LINKS}/Extra")
    assert "joints are: Hips, Hips/Spine" in report.errors[0].message


def test_inertia_violating_triangle_inequality(stage: Usd.Stage) -> None:
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:diagonalInertia").Set(Gf.Vec3f(1, 1, 5))
    assert_only(check_stage(stage), "inertia.triangle_inequality", path=f"{LINKS}/Spine")


def test_inertia_not_positive_definite(stage: Usd.Stage) -> None:
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:diagonalInertia").Set(Gf.Vec3f(-0.01, 0.2, 0.2))
    assert_only(check_stage(stage), "inertia.not_positive_definite", path=f"{LINKS}/Spine")


def test_inertia_not_symmetric_in_memory(humanoid54: modan_usd.Character) -> None:
    inertia = np.diag([0.1, 0.1, 0.1])
    inertia[0, 1] = 0.01
    codes = [i.code for i in check_inertia(humanoid54.link("Spine").with_(inertia_kgm2=inertia))]
    assert codes == ["inertia.not_symmetric"]


@pytest.mark.parametrize(("prim", "attribute"), [
    (f"{LINKS}/Spine", "modan:stiffnessWeight"),
    (f"{LINKS}/Spine", "modan:limit:rotY:high"),
    (ROOT, "modan:gravity"),
])
def test_attribute_not_authored(stage: Usd.Stage, prim: str, attribute: str) -> None:
    assert stage.GetPrimAtPath(prim).GetAttribute(attribute).Clear()
    report = check_stage(stage)
    assert_only(report, "attribute.missing", path=prim)
    assert attribute in report.errors[0].message


@pytest.mark.parametrize(("key", "code"), [
    ("metersPerUnit", "stage.missing_meters_per_unit"),
    ("upAxis", "stage.missing_up_axis"),
])
def test_missing_units_or_up_axis_metadata(stage: Usd.Stage, key: str, code: str) -> None:
    stage.GetRootLayer().pseudoRoot.ClearInfo(key)
    assert not stage.HasAuthoredMetadata(key)
    assert_only(check_stage(stage), code, path="/")


def test_missing_kilograms_per_unit_is_a_warning(stage: Usd.Stage) -> None:
    stage.GetRootLayer().pseudoRoot.ClearInfo("kilogramsPerUnit")
    report = check_stage(stage)
    assert_only(report, "stage.missing_kilograms_per_unit", severity="warning", path="/")
    assert report.ok


def _append_root_joint(stage: Usd.Stage, name: str) -> None:
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath(f"{ROOT}/Skeleton"))
    for attr in (skeleton.GetJointsAttr(), skeleton.GetJointNamesAttr()):
        attr.Set(Vt.TokenArray([*attr.Get(), name]))
    for attr in (skeleton.GetRestTransformsAttr(), skeleton.GetBindTransformsAttr()):
        attr.Set(Vt.Matrix4dArray([*attr.Get(), Gf.Matrix4d(1.0)]))


def test_skeleton_with_two_roots(stage: Usd.Stage) -> None:
    _append_root_joint(stage, "Extra")
    layer = stage.GetRootLayer()  # give the new joint its own (root-like) link prim, so only the tree is wrong
    assert Sdf.CopySpec(layer, f"{LINKS}/Hips", layer, f"{LINKS}/Extra")
    stage.GetPrimAtPath(f"{LINKS}/Extra").GetAttribute("modan:joint").Set("Extra")
    report = check_stage(stage)
    assert_only(report, "skeleton.multiple_roots", path=f"{ROOT}/Skeleton")
    assert "Hips, Extra" in report.errors[0].message


def test_skeleton_listing_a_joint_twice(stage: Usd.Stage) -> None:
    _append_root_joint(stage, "Hips/Spine")
    assert_only(check_stage(stage), "skeleton.duplicate_joint", path=f"{ROOT}/Skeleton")


def test_left_right_asymmetry_is_a_warning(stage: Usd.Stage) -> None:
    mass = stage.GetPrimAtPath(f"{LINKS}/LeftArm").GetAttribute("modan:mass")
    mass.Set(mass.Get() * 1.5)
    report = check_stage(stage)
    assert_only(report, "symmetry.mass", severity="warning", path=f"{LINKS}/LeftArm")
    assert report.ok
    assert check_stage(stage, asymmetry_tolerance=0.5).issues == ()
    assert check_stage(stage, asymmetry_tolerance=DEFAULT_ASYMMETRY_TOLERANCE).warnings == report.warnings


def test_asymmetric_limits_are_compared_mirrored(stage: Usd.Stage) -> None:
    # the right arm's rotY is the left one negated and swapped; authoring the left values on the right is asymmetric
    prim = stage.GetPrimAtPath(f"{LINKS}/RightArm")
    prim.GetAttribute("modan:limit:rotY:low").Set(-130.0)
    prim.GetAttribute("modan:limit:rotY:high").Set(45.0)
    assert_only(check_stage(stage), "symmetry.limit", severity="warning", path=f"{LINKS}/LeftArm")


def test_invalid_usdskel_binding(stage: Usd.Stage) -> None:
    mesh = stage.GetPrimAtPath(f"{ROOT}/Geom/Spine")
    assert mesh.RemoveAPI(UsdSkel.BindingAPI)
    report = check_stage(stage)
    assert_only(report, "usdSkel.MissingSkelBindingAPI", path=f"{ROOT}/Geom/Spine")
    assert "usdSkelValidators:SkelBindingApiAppliedValidator" in report.errors[0].message


def test_usdskel_binding_outside_a_skel_root(stage: Usd.Stage) -> None:
    UsdSkel.BindingAPI.Apply(stage.DefinePrim("/Stray", "Mesh"))
    assert_only(check_stage(stage), "usdSkel.InvalidSkelBindingAPIApply", path="/Stray")


# ---------------------------------------------------------------- further schema and value defects


def _set(path: str, attribute: str, value: object) -> Callable[[Usd.Stage], None]:
    return lambda st: st.GetPrimAtPath(path).GetAttribute(attribute).Set(value)


@pytest.mark.parametrize(("inject", "code", "path"), [
    (lambda st: st.GetPrimAtPath(f"{LINKS}/Spine").RemoveAPI("ModanJointLimitAPI", "rotY"),
     "limit.missing_instance", f"{LINKS}/Spine"),
    (lambda st: st.GetPrimAtPath(f"{LINKS}/LeftLeg").ApplyAPI("ModanJointLimitAPI", "rotX"),
     "limit.unexpected_instance", f"{LINKS}/LeftLeg"),
    (_set(f"{LINKS}/Spine", "modan:jointType", "ball"), "link.invalid_joint_type", f"{LINKS}/Spine"),
    (_set(f"{LINKS}/Hips", "modan:jointType", "fixed"), None, None),  # a fixed root is allowed
    (_set(f"{LINKS}/Spine", "modan:stiffnessWeight", -1.0), "stiffness.negative", f"{LINKS}/Spine"),
    (_set(f"{LINKS}/Spine", "modan:importance", -1.0), "importance.negative", f"{LINKS}/Spine"),
    (_set(f"{LINKS}/Spine", "modan:maxTorque", -5.0), "torque.negative", f"{LINKS}/Spine"),
    (_set(f"{LINKS}/LeftLeg", "modan:jointAxis", Gf.Vec3f(0, 0, 0.5)), "axis.not_unit", f"{LINKS}/LeftLeg"),
    (_set(ROOT, "modan:relaxation", 1.5), "environment.relaxation_out_of_range", ROOT),
    (_set(ROOT, "modan:dynamicFriction", 0.9), "environment.dynamic_above_static", ROOT),
    (_set(ROOT, "modan:dynamicFriction", -0.1), "environment.friction_negative", ROOT),
    (_set(ROOT, "modan:epsilon", 0.0), "environment.epsilon_non_positive", ROOT),
    (_set(ROOT, "modan:gravity", -9.8), "environment.gravity_negative", ROOT),
])
def test_schema_and_value_defects(stage: Usd.Stage, inject: Callable[[Usd.Stage], None], code: str | None,
                                  path: str | None) -> None:
    inject(stage)
    report = check_stage(stage)
    if code is None:
        assert report.issues == (), [i.format() for i in report.issues]
    else:
        assert_only(report, code, path=path)


def test_root_that_is_not_free(stage: Usd.Stage) -> None:
    # a spherical root also lacks its limit instances: both are reported on the root's link prim
    stage.GetPrimAtPath(f"{LINKS}/Hips").GetAttribute("modan:jointType").Set("spherical")
    report = check_stage(stage)
    assert {i.code for i in report.errors} == {"link.root_joint_type", "limit.missing_instance"}
    assert {i.path for i in report.issues} == {f"{LINKS}/Hips"}


def test_free_joint_below_the_root(stage: Usd.Stage) -> None:
    prim = stage.GetPrimAtPath(f"{LINKS}/Spine")
    prim.GetAttribute("modan:jointType").Set("free")
    for dof in ("rotX", "rotY", "rotZ"):
        prim.RemoveAPI("ModanJointLimitAPI", dof)
    assert_only(check_stage(stage), "link.free_non_root", path=f"{LINKS}/Spine")


def test_stage_without_skel_root() -> None:
    st = new_stage()
    st.DefinePrim("/World", "Xform")
    assert_only(check_stage(st), "stage.no_skel_root", path="/")


def test_skel_root_without_skeleton() -> None:
    st = new_stage()
    UsdSkel.Root.Define(st, "/Empty")
    report = check_stage(st)
    assert {i.code for i in report.errors} == {"skeleton.missing"}


def test_prim_option_checks_one_character(stage: Usd.Stage) -> None:
    write_character(stage, modan_usd.build_humanoid(40, 1.6, 55.0, name="Other"))
    stage.GetPrimAtPath("/Other/Links/Spine").GetAttribute("modan:mass").Set(-2.0)
    assert check_stage(stage, ROOT).ok
    assert_only(check_stage(stage, "/Other"), "mass.non_positive", path="/Other/Links/Spine")
    assert_only(check_stage(stage), "mass.non_positive", path="/Other/Links/Spine")


def test_unknown_prim_is_bad_input(stage: Usd.Stage) -> None:
    with pytest.raises(InputError, match="SkelRoots are: /Humanoid"):
        check_stage(stage, "/Nope")
    assert check_stage(stage, ROOT).ok


# ---------------------------------------------------------------- UsdValidation integration


def test_modan_checks_are_usd_validators(stage: Usd.Stage) -> None:
    registry = UsdValidation.ValidationRegistry()
    names = {str(m.name) for m in registry.GetValidatorMetadataForKeyword(VALIDATOR_KEYWORD)}
    assert set(MODAN_VALIDATORS) <= names
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:mass").Set(-1.0)
    validators = registry.GetOrLoadValidatorsByName(list(MODAN_VALIDATORS[1:]))
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [(str(e.GetName()), e.GetType()) for e in errors] == [
        ("mass.non_positive", UsdValidation.ValidationErrorType.Error)]
    assert str(errors[0].GetSites()[0].GetPrim().GetPath()) == f"{LINKS}/Spine"


def test_report_json_round_trip(stage: Usd.Stage) -> None:
    stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:mass").Set(0.0)
    data = json.loads(check_stage(stage).to_json())
    assert data["ok"] is False and data["error_count"] == 1 and data["warnings"] == []
    assert data["errors"][0]["code"] == "mass.non_positive"
    assert math.isclose(float(stage.GetPrimAtPath(f"{LINKS}/Spine").GetAttribute("modan:mass").Get()), 0.0)


# ---------------------------------------------------------------- real assets


@pytest.mark.parametrize("name", ["CesiumMan.usdz", "RiggedFigure.usdz", "RiggedSimple.usdz"])
def test_unrigged_real_assets_report_missing_link_prims(name: str) -> None:
    path = shared_file(f"usdskel/{name}")
    report = check_stage_file(path)
    stage = Usd.Stage.Open(str(path))
    joints = sum(len(UsdSkel.Skeleton(p).GetJointsAttr().Get()) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    assert {i.code for i in report.errors} == {"link.missing_prim"}
    assert len(report.errors) == joints
    assert all("missing link prim" in i.message for i in report.errors)


def test_missing_and_non_usd_files_raise(tmp_path: Path) -> None:
    with pytest.raises(StageError, match="does not exist"):
        check_stage_file(tmp_path / "nope.usda")
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not USD\n")
    with pytest.raises(StageError, match="not a readable USD file"):
        check_stage_file(junk)


# ---------------------------------------------------------------- CLI


def _modan(*args: str) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("modan")
    command = [exe] if exe else [sys.executable, "-m", "modan_usd.cli.main"]
    return subprocess.run([*command, "check", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, humanoid54: modan_usd.Character) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("check")
    good, bad = new_stage(), new_stage()
    write_character(good, humanoid54)
    write_character(bad, humanoid54)
    bad.GetPrimAtPath(f"{LINKS}/LeftHand").GetAttribute("modan:mass").Set(-1.0)
    (folder / "notes.txt").write_text("not USD\n")
    (folder / "junk.usda").write_text("#usda 1.0\n(\n this is broken\n")
    return {"good": save_stage_as(good, folder / "good.usda"), "bad": save_stage_as(bad, folder / "bad.usda"),
            "missing": folder / "missing.usda", "text": folder / "notes.txt", "junk": folder / "junk.usda"}


def test_cli_good_file_exits_0(files: dict[str, Path]) -> None:
    result = _modan(str(files["good"]))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1].endswith("0 errors, 0 warnings")


def test_cli_defective_file_exits_1(files: dict[str, Path]) -> None:
    result = _modan(str(files["bad"]))
    assert result.returncode == 1, result.stderr
    assert "error  mass.non_positive  /Humanoid/Links/LeftHand: mass is -1 kg; must be > 0" in result.stdout
    assert "Traceback" not in result.stderr


def test_cli_json(files: dict[str, Path]) -> None:
    result = _modan(str(files["bad"]), "--json")
    assert result.returncode == 1
    data = json.loads(result.stdout)
    assert set(data) >= {"errors", "warnings", "ok"}
    assert "mass.non_positive" in {e["code"] for e in data["errors"]}
    assert "symmetry.mass" in {w["code"] for w in data["warnings"]}


def test_cli_tolerance_and_prim(files: dict[str, Path]) -> None:
    result = _modan(str(files["good"]), "--prim", ROOT, "--asymmetry-tolerance", "0.01", "--json")
    assert result.returncode == 0 and json.loads(result.stdout)["ok"] is True
    result = _modan(str(files["good"]), "--prim", "/Nope")
    assert result.returncode == 2 and "SkelRoots are: /Humanoid" in result.stderr
    result = _modan(str(files["good"]), "--asymmetry-tolerance", "-1")
    assert result.returncode == 2 and ">= 0" in result.stderr


@pytest.mark.parametrize("which", ["missing", "text", "junk"])
def test_cli_bad_input_exits_2(files: dict[str, Path], which: str) -> None:
    result = _modan(str(files[which]))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_docs_list_every_check_code() -> None:
    import re

    repo = Path(__file__).resolve().parents[1]
    docs = (repo / "docs" / "checker.md").read_text()
    sources = [repo / "modan_usd" / "character" / "consistency.py", repo / "modan_usd" / "usd" / "consistency.py"]
    codes = {c for src in sources for c in re.findall(r'"([a-z]+\.[a-z_]+)"', src.read_text())}
    codes |= {f"{q}.{s}" for q in ("stiffness", "importance", "torque") for s in ("negative", "not_finite")}
    codes |= {f"stage.{k}_{u}" for k in ("missing", "invalid") for u in ("meters_per_unit", "kilograms_per_unit")}
    assert len(codes) > 40
    assert sorted(c for c in codes if f"`{c}`" not in docs) == []
