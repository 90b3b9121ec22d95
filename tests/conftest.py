"""Shared pytest fixtures (plain helpers and paths live in tests/helpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

# re-exported only for tests/test_simulate.py, which still imports SPECS from here; drop once it imports
# from tests.helpers
from tests.helpers import SPECS  # noqa: F401


@pytest.fixture()
def write_spec(tmp_path: Path):
    """Write a YAML text to a temporary spec file and return its path."""

    def _write(text: str, name: str = "spec.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p

    return _write
