"""Shared pytest fixtures (plain helpers and paths live in tests/helpers.py)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# every test exercises the analysis itself (and the CLI tests' child processes inherit this): the result cache is off
# except in tests/test_result_cache.py, which turns it on with a private cache directory
os.environ["CERTGEN_CACHE"] = "0"

#: test modules that analyze the shipped specs with the same points run in one pytest-xdist worker, so that the
#: library's in-process design memos (certgen.design, certgen.pipeline.rules) serve the second module's
#: analyses; every other module is its own group, which is --dist loadfile's unit of scheduling
SHARED_GROUPS = {name: "shipped-analyses"
                 for name in ("test_report.py", "test_tightness.py", "test_tightness_sampled.py")}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group each test by module (``make test`` runs ``--dist loadgroup``), or by SHARED_GROUPS."""
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(SHARED_GROUPS.get(name, name)))


@pytest.fixture()
def write_spec(tmp_path: Path):
    """Write a YAML text to a temporary spec file and return its path."""

    def _write(text: str, name: str = "spec.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p

    return _write
