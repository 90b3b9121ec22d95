"""Shared fixtures: paths and a fast analysis helper."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"
ASSETS = Path(__file__).resolve().parent / "assets"


@pytest.fixture()
def write_spec(tmp_path: Path):
    """Write a YAML text to a temporary spec file and return its path."""

    def _write(text: str, name: str = "spec.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p

    return _write
