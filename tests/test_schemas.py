"""The codeless schema plugin: generated files, registration, application, fallbacks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modan_usd.usd.schema_registration import (
    SCHEMA_NAMES,
    plugin_dir,
    register_schemas,
)

# Registration must come before anything in this process builds the USD
# schema registry, so it runs at collection time, before pxr is used.
register_schemas()

from pxr import Gf, Plug, Sdf, Usd, UsdSkel  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SCHEMA_SRC = REPO / "schemas"
GENERATE = SCHEMA_SRC / "generate.py"
ALLOWED_INSTANCES = ("rotX", "rotY", "rotZ", "angle")

UNIFORM, VARYING = Sdf.VariabilityUniform, Sdf.VariabilityVarying

# (attribute, USD type, variability, fallback) for every attribute.
LINK_ATTRS = [
    ("modan:mass", "float", VARYING, 1.0),
    ("modan:centerOfMass", "point3f", VARYING, Gf.Vec3f(0, 0, 0)),
    ("modan:diagonalInertia", "float3", VARYING, Gf.Vec3f(0, 0, 0)),
    ("modan:principalAxes", "quatf", VARYING, Gf.Quatf(1, 0, 0, 0)),
    ("modan:jointType", "token", UNIFORM, "spherical"),
    ("modan:jointAxis", "float3", UNIFORM, Gf.Vec3f(1, 0, 0)),
    ("modan:joint", "token", UNIFORM, ""),
    ("modan:role", "token", UNIFORM, ""),
    ("modan:stiffnessWeight", "float", VARYING, 1.0),
    ("modan:importance", "float", VARYING, 1.0),
    ("modan:maxTorque", "float", VARYING, 100.0),
]
LIMIT_ATTRS = [
    ("low", "float", VARYING, -180.0),
    ("high", "float", VARYING, 180.0),
]
CHARACTER_ATTRS = [
    ("modan:gravity", "float", VARYING, 9.80665),
    ("modan:staticFriction", "float", VARYING, 0.8),
    ("modan:dynamicFriction", "float", VARYING, 0.6),
    ("modan:relaxation", "float", VARYING, 0.5),
    ("modan:epsilon", "float", VARYING, 1e-6),
    ("modan:groundHeight", "float", VARYING, 0.0),
    ("modan:preset", "token", UNIFORM, ""),
    ("modan:dofCount", "int", UNIFORM, 0),
]


def _env(**extra: str) -> dict[str, str]:
    """Environment for a child Python: repo importable, no inherited plugin path."""
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    env.update(extra)
    return env


def _run_python(code: str, **extra_env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)],
                          env=_env(**extra_env), capture_output=True, text=True,
                          timeout=120, check=False)


def _assert_fallback(attr: Usd.Attribute, type_name: str, variability: object,
                     fallback: object) -> None:
    assert attr, "attribute missing"
    assert str(attr.GetTypeName()) == type_name
    assert attr.GetVariability() == variability
    assert not attr.HasAuthoredValue()
    value = attr.Get()
    if isinstance(fallback, float):
        assert value == pytest.approx(fallback, rel=1e-6)
    else:
        assert value == fallback
    # Usd.Attribute.GetDocumentation() is empty for schema attributes in
    # usd-core 26.11; the brief doc comes through the prim definition.
    spec = attr.GetPrim().GetPrimDefinition().GetAttributeDefinition(attr.GetName())
    assert spec.GetFallbackValue() == value
    assert spec.GetDocumentation(), "attribute has no doc"


@pytest.fixture
def stage() -> Usd.Stage:
    return Usd.Stage.CreateInMemory()


# (1) generated files ------------------------------------------------------

def test_generated_files_are_up_to_date() -> None:
    pytest.importorskip("jinja2")
    proc = subprocess.run([sys.executable, str(GENERATE), "--check"], env=_env(),
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_check_fails_when_stale(tmp_path: Path) -> None:
    pytest.importorskip("jinja2")
    for name in ("schema.usda", "generatedSchema.usda", "plugInfo.json"):
        shutil.copy2(SCHEMA_SRC / name, tmp_path / name)
    src = tmp_path / "schema.usda"
    text = src.read_text()
    assert "float modan:mass = 1.0" in text
    src.write_text(text.replace("float modan:mass = 1.0", "float modan:mass = 2.0"))
    proc = subprocess.run(
        [sys.executable, str(GENERATE), "--check", "--schema-dir", str(tmp_path)],
        env=_env(), capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "modan:mass = 2" in proc.stderr


def test_plug_info_is_a_resource_plugin() -> None:
    text = (plugin_dir() / "plugInfo.json").read_text()
    assert "@PLUG_INFO" not in text
    body = "".join(ln for ln in text.splitlines(True) if not ln.lstrip().startswith("#"))
    (plugin,) = json.loads(body)["Plugins"]
    assert plugin["Type"] == "resource"
    assert not plugin.get("LibraryPath")
    registered = Plug.Registry().GetPluginWithName("modanUsd")
    assert registered is not None and registered.isResource
    assert Path(registered.resourcePath) == plugin_dir()


# (2) registration ----------------------------------------------------------

def test_plugin_dir_is_absolute_and_holds_the_plugin() -> None:
    directory = plugin_dir()
    assert directory.is_absolute()
    assert (directory / "plugInfo.json").is_file()
    assert (directory / "generatedSchema.usda").is_file()


def test_schemas_package_does_not_import_pxr() -> None:
    proc = _run_python(f"""
        import importlib.util, sys
        try:
            import modan_usd_schemas as m
        except ImportError:
            spec = importlib.util.spec_from_file_location(
                "modan_usd_schemas", {str(SCHEMA_SRC / "__init__.py")!r})
            m = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(m)
        assert "pxr" not in sys.modules, "modan_usd_schemas imported pxr"
        assert m.PLUGIN_DIR.is_absolute()
        assert (m.PLUGIN_DIR / "plugInfo.json").is_file()
        print("OK")
    """)
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stdout + proc.stderr


def test_register_is_idempotent() -> None:
    register_schemas()
    register_schemas()
    assert Plug.Registry().RegisterPlugins(str(plugin_dir())) == []


@pytest.mark.parametrize(("name", "kind"), [
    ("ModanLinkAPI", Usd.SchemaKind.SingleApplyAPI),
    ("ModanJointLimitAPI", Usd.SchemaKind.MultipleApplyAPI),
    ("ModanCharacterAPI", Usd.SchemaKind.SingleApplyAPI),
])
def test_schemas_are_registered(name: str, kind: Usd.SchemaKind) -> None:
    assert name in SCHEMA_NAMES
    assert Usd.SchemaRegistry.GetSchemaKind(name) == kind
    assert Usd.SchemaRegistry.IsAppliedAPISchema(name)
    assert Usd.SchemaRegistry.IsMultipleApplyAPISchema(name) == (
        kind == Usd.SchemaKind.MultipleApplyAPI)
    assert Usd.SchemaRegistry.GetTypeFromSchemaTypeName(name).typeName == name
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(name)
    assert definition is not None and definition.GetPropertyNames()


# (3) ApplyAPI / CanApplyAPI -----------------------------------------------

def test_link_api_applies_to_scope_only(stage: Usd.Stage) -> None:
    link = stage.DefinePrim("/Char/Links/pelvis", "Scope")
    xform = stage.DefinePrim("/Char/Links/notALink", "Xform")
    assert link.CanApplyAPI("ModanLinkAPI")
    result = xform.CanApplyAPI("ModanLinkAPI")
    assert not result and "Scope" in result.whyNot
    assert link.ApplyAPI("ModanLinkAPI")
    assert link.HasAPI("ModanLinkAPI")
    assert link.GetAppliedSchemas() == ["ModanLinkAPI"]


def test_limit_api_applies_to_scope_per_instance(stage: Usd.Stage) -> None:
    link = stage.DefinePrim("/Char/Links/upper_arm_l", "Scope")
    skel_root = UsdSkel.Root.Define(stage, "/Char").GetPrim()
    for instance in ALLOWED_INSTANCES:
        assert link.CanApplyAPI("ModanJointLimitAPI", instance)
        assert not skel_root.CanApplyAPI("ModanJointLimitAPI", instance)
    assert link.ApplyAPI("ModanJointLimitAPI", "rotX")
    assert link.ApplyAPI("ModanJointLimitAPI", "rotZ")
    assert link.HasAPI("ModanJointLimitAPI", "rotX")
    assert not link.HasAPI("ModanJointLimitAPI", "rotY")
    assert link.GetAppliedSchemas() == ["ModanJointLimitAPI:rotX", "ModanJointLimitAPI:rotZ"]
    assert link.GetAttribute("modan:limit:rotZ:high")
    assert not link.GetAttribute("modan:limit:rotY:high")


def test_character_api_applies_to_skel_root_only(stage: Usd.Stage) -> None:
    skel_root = UsdSkel.Root.Define(stage, "/Char").GetPrim()
    scope = stage.DefinePrim("/Char/Links", "Scope")
    assert skel_root.CanApplyAPI("ModanCharacterAPI")
    result = scope.CanApplyAPI("ModanCharacterAPI")
    assert not result and "SkelRoot" in result.whyNot
    assert skel_root.ApplyAPI("ModanCharacterAPI")
    assert skel_root.HasAPI("ModanCharacterAPI")


def test_can_only_apply_to_is_registered() -> None:
    assert list(Usd.SchemaRegistry.GetAPISchemaCanOnlyApplyToTypeNames(
        "ModanLinkAPI")) == ["Scope"]
    assert list(Usd.SchemaRegistry.GetAPISchemaCanOnlyApplyToTypeNames(
        "ModanJointLimitAPI", "rotX")) == ["Scope"]
    assert list(Usd.SchemaRegistry.GetAPISchemaCanOnlyApplyToTypeNames(
        "ModanCharacterAPI")) == ["SkelRoot"]


# (4) fallbacks -------------------------------------------------------------

@pytest.mark.parametrize(("name", "type_name", "variability", "fallback"), LINK_ATTRS)
def test_link_fallbacks(stage: Usd.Stage, name: str, type_name: str,
                        variability: object, fallback: object) -> None:
    prim = stage.DefinePrim("/Char/Links/pelvis", "Scope")
    prim.ApplyAPI("ModanLinkAPI")
    _assert_fallback(prim.GetAttribute(name), type_name, variability, fallback)


@pytest.mark.parametrize("instance", ALLOWED_INSTANCES)
@pytest.mark.parametrize(("name", "type_name", "variability", "fallback"), LIMIT_ATTRS)
def test_limit_fallbacks(stage: Usd.Stage, instance: str, name: str, type_name: str,
                         variability: object, fallback: object) -> None:
    prim = stage.DefinePrim("/Char/Links/pelvis", "Scope")
    prim.ApplyAPI("ModanJointLimitAPI", instance)
    attr = prim.GetAttribute(f"modan:limit:{instance}:{name}")
    _assert_fallback(attr, type_name, variability, fallback)


@pytest.mark.parametrize(("name", "type_name", "variability", "fallback"), CHARACTER_ATTRS)
def test_character_fallbacks(stage: Usd.Stage, name: str, type_name: str,
                             variability: object, fallback: object) -> None:
    prim = UsdSkel.Root.Define(stage, "/Char").GetPrim()
    prim.ApplyAPI("ModanCharacterAPI")
    _assert_fallback(prim.GetAttribute(name), type_name, variability, fallback)


@pytest.mark.parametrize(("schema", "expected"), [
    ("ModanLinkAPI", LINK_ATTRS),
    ("ModanJointLimitAPI", LIMIT_ATTRS),
    ("ModanCharacterAPI", CHARACTER_ATTRS),
])
def test_every_attribute_is_covered(schema: str, expected: list[tuple]) -> None:
    names = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema).GetPropertyNames()
    if schema == "ModanJointLimitAPI":
        names = [n.rsplit(":", 1)[1] for n in names]
        assert all(n.startswith("modan:limit:__INSTANCE_NAME__:") for n in
                   Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema)
                   .GetPropertyNames())
    assert sorted(names) == sorted(e[0] for e in expected)


def test_joint_type_allowed_tokens(stage: Usd.Stage) -> None:
    prim = stage.DefinePrim("/L", "Scope")
    prim.ApplyAPI("ModanLinkAPI")
    tokens = prim.GetAttribute("modan:jointType").GetMetadata("allowedTokens")
    assert list(tokens) == ["free", "spherical", "revolute", "fixed"]


def test_authored_value_overrides_fallback(stage: Usd.Stage) -> None:
    prim = stage.DefinePrim("/L", "Scope")
    prim.ApplyAPI("ModanLinkAPI")
    prim.ApplyAPI("ModanJointLimitAPI", "rotX")
    prim.GetAttribute("modan:mass").Set(3.5)
    prim.GetAttribute("modan:limit:rotX:low").Set(-45.0)
    assert prim.GetAttribute("modan:mass").Get() == pytest.approx(3.5)
    assert prim.GetAttribute("modan:limit:rotX:low").Get() == pytest.approx(-45.0)
    assert prim.GetAttribute("modan:limit:rotX:high").Get() == pytest.approx(180.0)


# (5) multiple-apply instance names ----------------------------------------

def test_allowed_instance_names() -> None:
    for instance in ALLOWED_INSTANCES:
        assert Usd.SchemaRegistry.IsAllowedAPISchemaInstanceName(
            "ModanJointLimitAPI", instance)
    for instance in ("transX", "RotX", "rot_x", "distance", "low"):
        assert not Usd.SchemaRegistry.IsAllowedAPISchemaInstanceName(
            "ModanJointLimitAPI", instance)


def test_disallowed_instance_name_is_refused(stage: Usd.Stage) -> None:
    prim = stage.DefinePrim("/L", "Scope")
    result = prim.CanApplyAPI("ModanJointLimitAPI", "transX")
    assert not result
    assert "not an allowed instance name" in result.whyNot


@settings(max_examples=60, database=None, deadline=None)
@given(st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)
       .filter(lambda s: s not in ALLOWED_INSTANCES))
def test_only_the_four_instance_names_are_allowed(instance: str) -> None:
    stage = Usd.Stage.CreateInMemory()  # keep the stage alive while its prim is used
    prim = stage.DefinePrim("/L", "Scope")
    assert not prim.CanApplyAPI("ModanJointLimitAPI", instance)
    assert not Usd.SchemaRegistry.IsAllowedAPISchemaInstanceName(
        "ModanJointLimitAPI", instance)


# (6), (7) registration order, in fresh processes ---------------------------

def test_registering_after_registry_built_raises() -> None:
    proc = _run_python("""
        import sys
        from pxr import Usd
        Usd.SchemaRegistry()
        try:
            from modan_usd.usd.schema_registration import register_schemas
            register_schemas()
        except Exception as exc:
            print(type(exc).__name__)
            print(exc)
            sys.exit(3)
        print("no error")
    """)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    name, message = proc.stdout.split("\n", 1)
    assert name == "SchemaRegistrationError"
    assert "ModanLinkAPI" in message
    assert "Import modan_usd before anything touches Usd.SchemaRegistry" in message
    assert f"PXR_PLUGINPATH_NAME={plugin_dir()} before importing pxr" in message


def test_plugin_path_env_without_modan_usd() -> None:
    proc = _run_python("""
        import sys
        from pxr import Usd
        reg = Usd.SchemaRegistry()
        for name in ("ModanLinkAPI", "ModanJointLimitAPI", "ModanCharacterAPI"):
            assert reg.FindAppliedAPIPrimDefinition(name) is not None, name
        stage = Usd.Stage.CreateInMemory()
        prim = stage.DefinePrim("/L", "Scope")
        prim.ApplyAPI("ModanLinkAPI")
        prim.ApplyAPI("ModanJointLimitAPI", "angle")
        assert prim.GetAttribute("modan:maxTorque").Get() == 100.0
        assert prim.GetAttribute("modan:limit:angle:low").Get() == -180.0
        assert not any(m.startswith("modan_usd") for m in sys.modules)
        print("OK")
    """, PXR_PLUGINPATH_NAME=str(plugin_dir()))
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stdout + proc.stderr


def test_register_with_plugin_path_env_already_set() -> None:
    proc = _run_python("""
        from pxr import Plug, Usd
        assert Plug.Registry().GetPluginWithName("modanUsd") is not None
        Usd.SchemaRegistry()  # built already: fine, the env var registered us
        from modan_usd.usd.schema_registration import register_schemas
        register_schemas()
        register_schemas()
        print("OK")
    """, PXR_PLUGINPATH_NAME=str(plugin_dir()))
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stdout + proc.stderr


def test_broken_plugin_is_reported(tmp_path: Path) -> None:
    # A plugInfo.json whose resource path holds no generatedSchema.usda: USD
    # knows the schema names but has no definitions (so no fallbacks).
    shutil.copy2(plugin_dir() / "plugInfo.json", tmp_path / "plugInfo.json")
    proc = _run_python("""
        import sys
        try:
            from modan_usd.usd.schema_registration import register_schemas
            register_schemas()
        except Exception as exc:
            print(type(exc).__name__)
            print(exc)
            sys.exit(3)
        print("no error")
    """, PXR_PLUGINPATH_NAME=str(tmp_path))
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert proc.stdout.startswith("SchemaRegistrationError\n")
    assert "generatedSchema.usda" in proc.stdout
