"""The index of docs/derivations.md maps each formula of the paper to one function: every function it names
imports and is callable, and the index covers the formulas issue #13 lists."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "derivations.md"


def _index_rows() -> list[tuple[str, list[str]]]:
    text = DOC.read_text()
    start = text.index("### Index: each formula and the one function that computes it")
    end = text.index("\n---", start)
    rows = []
    for line in text[start:end].splitlines():
        if line.startswith("| ") and "`certgen." in line:
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.append((cells[0], re.findall(r"`(certgen\.[A-Za-z0-9_.]+)`", cells[-1])))
    return rows


def test_every_indexed_function_imports() -> None:
    rows = _index_rows()
    assert len(rows) >= 15
    for formula, names in rows:
        assert names, formula
        for dotted in names:
            module, _, attr = dotted.rpartition(".")
            fn = getattr(importlib.import_module(module), attr)
            assert callable(fn), dotted


def test_the_index_covers_the_papers_formulas() -> None:
    formulas = " ".join(f for f, _ in _index_rows())
    for needle in ("Prop. 2", "(defchibar)", "Theorem 1", "Corollary 1", "D1-D3", "Theorem 2", "regional level"):
        assert needle in formulas, needle
