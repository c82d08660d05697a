"""Shared fixtures. Importing modan_usd first registers the schemas before any test touches USD."""

from __future__ import annotations

from pathlib import Path

import pytest

import modan_usd  # noqa: F401  (registers the MODAN schemas)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def shared_file(relative: str) -> Path:
    """A file of ../shared/data, or skip the test cleanly when it is absent."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"real data '{relative}' not found under {SHARED_DATA}")
    return path


@pytest.fixture(scope="session")
def humanoids():
    """The three presets at 1.75 m, 70 kg."""
    return {dof: modan_usd.build_humanoid(dof, 1.75, 70.0) for dof in modan_usd.PRESET_DOFS}
