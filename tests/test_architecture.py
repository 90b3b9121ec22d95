"""The package layout holds: no import cycles among certgen's modules (every import counted, in-function and
TYPE_CHECKING ones too), the import-linter contracts in pyproject.toml are kept, and both checks catch an
injected back-import (so that neither can pass vacuously)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def import_graph(pkg: Path) -> dict[str, set[str]]:
    """Module -> the certgen modules it imports (a submodule importing its own package face is not counted)."""
    def name(f: Path) -> str:
        parts = list(f.relative_to(pkg.parent).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    files = {name(f): f for f in pkg.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for m, f in files.items():
        base = m if f.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(f.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level:
                    parts = base.split(".")
                    mod = ".".join(parts[: len(parts) - node.level + 1] + ([mod] if mod else []))
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in files else mod for a in node.names]
            for t in targets:
                while t and t not in files:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and t != m and not m.startswith(t + "."):
                    graph[m].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycles() -> None:
    assert cycles(import_graph(ROOT / "certgen")) == []


def _copy_with_back_import(tmp_path: Path) -> Path:
    dest = tmp_path / "tree"
    shutil.copytree(ROOT / "certgen", dest / "certgen", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")
    ground = dest / "certgen" / "numeric" / "__init__.py"
    # a lazy import from the ground floor back up to the CLI: the kind of cycle lazy imports used to hide
    ground.write_text(ground.read_text() + "\n\ndef _back() -> object:\n    from certgen.cli.app import app\n\n"
                      "    return app\n")
    return dest


def test_an_injected_back_import_is_a_cycle(tmp_path: Path) -> None:
    found = cycles(import_graph(_copy_with_back_import(tmp_path) / "certgen"))
    assert found and any("certgen.numeric" in c and "certgen.cli.app" in c for c in found)


def _lint_imports() -> Path:
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("import-linter is not installed (pip install -e '.[dev]')")
    return exe


def test_import_contracts_are_kept() -> None:
    res = subprocess.run([str(_lint_imports()), "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


def test_import_contracts_catch_an_injected_back_import(tmp_path: Path) -> None:
    tree = _copy_with_back_import(tmp_path)
    res = subprocess.run([str(_lint_imports()), "--no-cache"], cwd=tree, capture_output=True, text=True,
                         timeout=120, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tree)})
    assert res.returncode != 0
    assert "BROKEN" in res.stdout and "certgen.numeric" in res.stdout
