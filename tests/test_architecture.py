"""The import rules of docs/architecture.md, held by a test."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_pxr_only_inside_modan_usd_usd():
    offenders = []
    for path in (ROOT / "modan_usd").rglob("*.py"):
        rel = path.relative_to(ROOT / "modan_usd")
        if rel.parts[0] == "usd":
            continue
        if any(name == "pxr" or name.startswith("pxr.") for name in _imports(path)):
            offenders.append(str(rel))
    assert not offenders, f"pxr imported outside modan_usd/usd: {offenders}"


def test_cli_reaches_pxr_only_through_modan_usd_usd():
    for path in (ROOT / "modan_usd" / "cli").rglob("*.py"):
        assert not any(n == "pxr" or n.startswith("pxr.") for n in _imports(path)), path


def _module_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_library_never_imports_the_viewer():
    """The library never needs the viewer; only the CLI's GUI commands load it, lazily, inside their run()."""
    for path in (ROOT / "modan_usd").rglob("*.py"):
        rel = path.relative_to(ROOT / "modan_usd")
        names = _module_level_imports(path) if rel.parts[0] == "cli" else _imports(path)
        assert not any(n.startswith("modan_usd_viewer") for n in names), path


def test_every_package_is_installed():
    """pyproject lists packages explicitly (package-dir maps schemas/ and viewer/): none may be missing."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "modan_usd").rglob("__init__.py")}
    found |= {"modan_usd_schemas", "modan_usd_viewer"}
    found |= {"modan_usd_viewer." + ".".join(p.parent.relative_to(ROOT / "viewer").parts)
              for p in (ROOT / "viewer").rglob("__init__.py") if p.parent != ROOT / "viewer"}
    assert found <= listed, f"add to pyproject packages: {sorted(found - listed)}"


def test_schemas_package_holds_no_pxr():
    assert not any(n.startswith("pxr") for n in _imports(ROOT / "schemas" / "__init__.py"))
