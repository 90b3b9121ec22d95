"""Start-up stays light: ``certgen --help`` and ``python -m certgen --help`` never import the heavy stages.

Each entry point runs in a fresh interpreter, which then reports the heavy modules found in
``sys.modules``; the help text is checked too, so a crash before any import cannot pass.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("sympy", "cvxpy", "casadi")

# runs the entry point in this interpreter, then prints the heavy top-level packages it loaded
PROBE = """
import json, runpy, sys
heavy = {heavy!r}
sys.argv = {argv!r}
code = 0
try:
    {run}
except SystemExit as exc:
    code = exc.code or 0
loaded = sorted({{m.split(".")[0] for m in sys.modules}} & set(heavy))
print("\\nPROBE " + json.dumps({{"code": code, "loaded": loaded}}))
"""

SCRIPT = Path(sys.executable).parent / "certgen"


def probe(argv: list[str], run: str) -> tuple[dict[str, object], str]:
    src = PROBE.format(heavy=HEAVY, argv=argv, run=run)
    out = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PROBE ")][-1]
    return json.loads(line[len("PROBE "):]), out.stdout


ENTRY_POINTS = {
    # the installed console script, exactly as the shell runs it
    "certgen --help": ([str(SCRIPT), "--help"], f"runpy.run_path({str(SCRIPT)!r}, run_name='__main__')"),
    "python -m certgen --help": (["certgen", "--help"], "runpy.run_module('certgen', run_name='__main__')"),
    "certgen analyze --help": ([str(SCRIPT), "analyze", "--help"],
                               f"runpy.run_path({str(SCRIPT)!r}, run_name='__main__')"),
}


@pytest.mark.parametrize("name", list(ENTRY_POINTS))
def test_help_does_not_import_heavy_modules(name):
    if not SCRIPT.exists() and "python -m" not in name:
        pytest.skip(f"console script not installed at {SCRIPT}")
    argv, run = ENTRY_POINTS[name]
    result, stdout = probe(argv, run)
    assert result["code"] == 0
    assert "analyze" in stdout  # the help text was printed
    assert result["loaded"] == [], f"{name} imported {result['loaded']}"


def test_probe_detects_a_heavy_import():
    """The probe itself works: an entry point that does import casadi is reported."""
    result, _ = probe(["x"], "import casadi")
    assert result["loaded"] == ["casadi"]
