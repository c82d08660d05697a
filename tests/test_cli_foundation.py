"""End-to-end runs of ``modan new``, ``info``, ``demo`` and their bad input."""

from __future__ import annotations

import json

import pytest
from cli_helpers import assert_one_line_error, digest, modan, modan_json


def test_new_then_info(tmp_path):
    out = tmp_path / "h48.usda"
    made = modan_json("new", "--dof", "48", "--height", "1.8", "--mass", "80", "-o", out)
    assert made["dof"] == 48 and made["output"] == str(out)
    info = modan_json("info", out)
    assert info["dof"] == 48 and info["preset"] == "humanoid48"
    assert info["total_mass_kg"] == pytest.approx(80.0, rel=1e-5)
    assert info["height_m"] == pytest.approx(1.8, rel=1e-3)
    assert info["layers"] == [str(out)]
    text = modan("info", out)
    assert text.returncode == 0 and "48 DOF" in text.stdout


def test_json_stdout_is_one_object(tmp_path):
    result = modan("demo", "-o", tmp_path / "d", "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert set(payload["characters"]) == {"humanoid40", "humanoid48", "humanoid54"}


def test_demo_writes_folder(tmp_path):
    result = modan("demo", "-o", tmp_path / "demo")
    assert result.returncode == 0, result.stderr
    for dof in (40, 48, 54):
        assert (tmp_path / "demo" / f"humanoid{dof}.usda").exists()
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["characters"]["humanoid54"]["dof"] == 54


@pytest.mark.parametrize(("args", "fragments"), [
    (["new", "--dof", "41", "-o", "{tmp}/x.usda"], ["--dof 41", "40, 48, 54"]),
    (["new", "--height", "nan", "-o", "{tmp}/x.usda"], ["finite"]),
    (["new", "--mass", "-3", "-o", "{tmp}/x.usda"], ["mass", "valid"]),
    (["new", "-o", "{tmp}/x.txt"], ["not a USD file name"]),
    (["new", "-o", "{tmp}/missing/x.usda"], ["does not exist"]),
    (["info", "{tmp}/nothing.usda"], ["does not exist"]),
    (["info", "{tmp}/notusd.usda"], ["not a readable USD file"]),
    (["info", "{tmp}/empty.usda"], ["no SkelRoot"]),
    (["info", "{tmp}"], ["folder"]),
    (["frobnicate"], ["invalid choice"]),
])
def test_bad_input_one_line_exit_2(tmp_path, args, fragments):
    (tmp_path / "notusd.usda").write_text("this is not usd\n")
    (tmp_path / "empty.usda").write_text("#usda 1.0\n")
    before = {p.name: digest(p) for p in tmp_path.iterdir() if p.is_file()}
    result = modan(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert_one_line_error(result, *fragments)
    after = {p.name: digest(p) for p in tmp_path.iterdir() if p.is_file()}
    assert before == after  # nothing written, nothing changed


def test_new_refuses_to_overwrite_its_input_like_every_o(tmp_path):
    out = tmp_path / "h.usda"
    assert modan("new", "-o", out).returncode == 0
    from modan_usd.errors import InputError
    from modan_usd.usd.stage_io import refuse_input_overwrite

    with pytest.raises(InputError, match="is the input"):
        refuse_input_overwrite(out, out)


SYNTAX_ERROR_USDA = '#usda 1.0\ndef Xform "A" {\n  float x = \n}\n'


@pytest.mark.parametrize(("name", "text", "reason"), [
    ("syntax.usda", SYNTAX_ERROR_USDA, "syntax.usda:3:3: Expected }"),  # USD's parser: file, line, column
    ("words.usda", "this is not usd\n", "is not a valid usda layer"),
    ("short.usdc", "\x00\x01", "File too small to contain bootstrap structure"),
])
def test_an_unreadable_stage_says_why_in_usds_words(tmp_path, name, text, reason):
    bad = tmp_path / name
    bad.write_text(text)
    before = digest(bad)
    result = modan("info", bad)
    assert_one_line_error(result, "not a readable USD file", reason)
    assert not any(noise in result.stderr for noise in ("Error in", ".cpp", "Failed to open layer"))
    assert digest(bad) == before


@pytest.mark.parametrize("command", [
    ["pose", "{stage}", "--drag", "LeftHand=0.5,1.2,0.1", "--layer", "{layer}"],
    ["preset", "apply", "{preset}", "{stage}", "--layer", "{layer}"],
])
def test_a_damaged_existing_layer_is_one_line_and_left_as_it_is(tmp_path, command):
    stage, preset, layer = tmp_path / "c.usda", tmp_path / "p.usda", tmp_path / "edits.usda"
    assert modan("new", "--dof", "40", "-o", stage).returncode == 0
    assert modan("preset", "export", stage, "-o", preset).returncode == 0
    layer.write_text(SYNTAX_ERROR_USDA)
    before = {p.name: digest(p) for p in tmp_path.iterdir() if p.is_file()}
    fill = {"{stage}": str(stage), "{preset}": str(preset), "{layer}": str(layer)}
    result = modan(*[fill.get(a, a) for a in command])
    assert_one_line_error(result, "--layer", "not a readable USD layer", "edits.usda:3:3: Expected }")
    assert {p.name: digest(p) for p in tmp_path.iterdir() if p.is_file()} == before
