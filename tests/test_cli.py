"""CLI contract (DESIGN.md): exit codes, messages with their numbers and YAML paths, the JSON schema.

Messages are checked for content that can be recomputed: eigenvalues quoted for a non-Hurwitz mode are
parsed back and compared with numpy's, the bound quoted for a rejected tau_a is compared with
ln(chi_bar) / a from the certificate, and the line quoted for a spec error is the line of the
offending node in the file.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from typer.testing import CliRunner

from certgen.cli.app import app
from tests.helpers import ROOT, SPECS

POINTS = "1000"

TWO_MODE = """\
certgen: 1
name: cli-test
kind: cascade
{dwell}modes:
  - name: first
    A: [[-1.0, 0.0], [0.0, -3.0]]
    B: [[1.0], [0.0]]
    F: [[-2.0]]
    G: [[1.0]]
  - name: second
    A: {A2}
    B: [[1.0], [0.0]]
    F: {F2}
    G: [[1.0]]
"""


def two_mode(A2: str = "[[-1.0, 2.0], [0.0, -0.5]]", F2: str = "[[-2.0]]", dwell: str = "") -> str:
    return TWO_MODE.format(A2=A2, F2=F2, dwell=dwell)


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def analyze(path: Path, *extra: str):
    return invoke("analyze", str(path), "--points", POINTS, *extra)


def parse_eigenvalues(msg: str) -> np.ndarray:
    m = re.search(r"eigenvalues ([^)]*)\)", msg)
    assert m, msg
    return np.sort_complex(np.array([complex(t.strip()) for t in m.group(1).split(",")]))


# --- exit 1: not certified -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("A2", "F2", "matrix", "V"),
    [
        ("[[-1.0, 2.0], [0.0, 0.5]]", "[[-2.0]]", np.array([[-1.0, 2.0], [0.0, 0.5]]), "V_c"),
        ("[[0.0, 1.0], [-1.0, 0.0]]", "[[-2.0]]", np.array([[0.0, 1.0], [-1.0, 0.0]]), "V_c"),
        ("[[-1.0, 2.0], [0.0, -0.5]]", "[[0.25]]", np.array([[0.25]]), "V_o"),
    ],
    ids=["A-unstable", "A-center", "F-unstable"],
)
def test_non_hurwitz_mode_exits_1_naming_mode_and_eigenvalues(write_spec, tmp_path, A2, F2, matrix,
                                                              V) -> None:
    out = tmp_path / "out"
    res = analyze(write_spec(two_mode(A2, F2)), "-o", str(out), "--format", "json")
    assert res.exit_code == 1, res.output
    lines = [ln for ln in res.output.splitlines() if "not Hurwitz" in ln]
    assert len(lines) == 1, res.output
    assert "mode 'second'" in lines[0] and V in lines[0]
    np.testing.assert_allclose(parse_eigenvalues(lines[0]), np.sort_complex(np.linalg.eigvals(matrix)),
                               rtol=1e-3, atol=1e-4)  # printed with 4 significant digits
    cert = json.loads((out / "cli_test.json").read_text())
    assert cert["verdict"] == "not-certified"
    assert cert["tau_a_bound"] is None
    assert any("second" in r and "not Hurwitz" in r for r in cert["reasons"])
    assert "first" not in " ".join(cert["reasons"])


def _bound_of(write_spec, tmp_path) -> tuple[float, dict]:
    out = tmp_path / "ref"
    res = analyze(write_spec(two_mode(), "ref.yaml"), "-o", str(out), "--format", "json")
    assert res.exit_code == 0, res.output
    cert = json.loads((out / "cli_test.json").read_text())
    return float(cert["tau_a_bound"]), cert


def test_tau_a_below_bound_exits_1_naming_the_bound(write_spec, tmp_path) -> None:
    bound, cert = _bound_of(write_spec, tmp_path)
    assert bound > 0
    # Corollary 1, recomputed from the certificate's own numbers
    assert bound == pytest.approx(math.log(cert["chi_bar"]) / cert["a"], rel=1e-9)
    assert cert["a"] == pytest.approx(min(m["a_p"] for m in cert["modes"]), rel=1e-12)
    tau = 0.9 * bound
    res = analyze(write_spec(two_mode(dwell=f"dwell: {{tau_a: {tau!r}}}\n")))
    assert res.exit_code == 1, res.output
    m = re.search(r"proposed tau_a = (\S+) is not above the certified bound (\S+) ", res.output)
    assert m, res.output
    assert float(m.group(1)) == pytest.approx(tau, rel=1e-5)
    assert float(m.group(2)) == pytest.approx(bound, rel=1e-5)
    assert "chi_bar" in res.output


def test_tau_a_above_bound_exits_0(write_spec, tmp_path) -> None:
    bound, _ = _bound_of(write_spec, tmp_path)
    assert analyze(write_spec(two_mode(dwell=f"dwell: {{tau_a: {1.01 * bound!r}}}\n"))).exit_code == 0
    # the command-line override takes precedence over the spec's value, in both directions
    low = write_spec(two_mode(dwell=f"dwell: {{tau_a: {0.5 * bound!r}}}\n"), "low.yaml")
    assert analyze(low).exit_code == 1
    assert analyze(low, "--tau-a", repr(2 * bound)).exit_code == 0


# --- exit 2: spec errors -------------------------------------------------------------------------------

MALFORMED = [
    # (id, spec text, YAML path in the message or None for a parse error, text that marks the line)
    ("bad-yaml", two_mode(A2="[[-1.0, 2.0], [0.0, -0.5]"), None, None),
    ("unknown-key", two_mode().replace("    G: [[1.0]]\n", "    G: [[1.0]]\n    colour: red\n", 1),
     "modes[0].colour", "colour: red"),
    ("unknown-top-key", two_mode() + "solver: mosek\n", "solver", "solver: mosek"),
    ("wrong-shape-A", two_mode(A2="[[-1.0, 2.0]]"), "modes[1].A", "A: [[-1.0, 2.0]]"),
    ("wrong-shape-F", two_mode(F2="[[-1.0, 0.0], [0.0, -1.0]]"), "modes[1].F", "F: [[-1.0, 0.0]"),
    ("ragged", two_mode(A2="[[-1.0, 2.0], [0.0]]"), "modes[1].A", "A: [[-1.0, 2.0], [0.0]]"),
    ("nan", two_mode(A2="[[-1.0, .nan], [0.0, -0.5]]"), "modes[1].A[0][1]", ".nan"),
    ("inf", two_mode(F2="[[-.inf]]"), "modes[1].F[0][0]", "-.inf"),
    ("string", two_mode(A2="[[-1.0, 2.0], [abc, -0.5]]"), "modes[1].A[1][0]", "abc"),
    ("quoted-word", two_mode(A2='[[-1.0, "two"], [0.0, -0.5]]'), "modes[1].A[0][1]", '"two"'),
    ("bool", two_mode(F2="[[true]]"), "modes[1].F[0][0]", "[[true]]"),
    ("duplicate-name", two_mode().replace("name: second", "name: first"), "modes[1].name",
     "name: first\n    A: [[-1.0, 2"),
    ("negative-tau", two_mode(dwell="dwell: {tau_a: -1.0}\n"), "dwell.tau_a", "tau_a: -1.0"),
    ("missing-G", two_mode().replace("    G: [[1.0]]\n", "", 1), "modes[0].G", None),
    ("epsilon-needed", two_mode() + "jumps:\n  - J_d: [[0.5]]\n", "design.epsilon", None),
    ("jump-shape", two_mode() + "design: {epsilon: 0.1}\njumps:\n  - J_d: [[0.5, 1.0]]\n", "jumps[0].J_d",
     "J_d: [[0.5, 1.0]]"),
    ("jump-unknown-mode", two_mode() + "jumps:\n  - {from: first, to: third, J_o: [[0.5]]}\n", "jumps[0].to",
     "third"),
    ("given-asymmetric", two_mode().replace(
        "    G: [[1.0]]\n", "    G: [[1.0]]\n    given: {P_c: [[1.0, 0.5], [0.0, 1.0]]}\n", 1),
     "modes[0].given.P_c", "given:"),
]


def _line_of(text: str, marker: str) -> int:
    pos = text.index(marker)
    return text.count("\n", 0, pos) + 1


@pytest.mark.parametrize(("text", "path", "marker"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_spec_exits_2_with_yaml_path(write_spec, text, path, marker) -> None:
    spec = write_spec(text)
    res = analyze(spec)
    assert res.exit_code == 2, res.output
    msg = res.output.strip()
    assert msg.startswith("spec error: "), msg
    assert str(spec) in msg
    assert "Traceback" not in msg and "internal error" not in msg
    if path is None:
        assert "malformed YAML" in msg
        assert re.search(re.escape(str(spec)) + r":\d+: ", msg), msg
    else:
        assert f": {path}: " in msg, msg
    if marker is not None:
        m = re.search(re.escape(str(spec)) + r":(\d+): ", msg)
        assert m, msg
        assert int(m.group(1)) == _line_of(text, marker), msg


@pytest.mark.parametrize("what", ["missing", "directory"])
def test_unreadable_spec_exits_2(tmp_path, what) -> None:
    target = tmp_path / "nope.yaml" if what == "missing" else tmp_path
    res = analyze(target)
    assert res.exit_code == 2, res.output
    assert str(target) in res.output


def test_bad_options_exit_2(write_spec) -> None:
    spec = write_spec(two_mode())
    assert analyze(spec, "--format", "pdf").exit_code == 2
    assert analyze(spec, "--objective", "fastest").exit_code == 2


# --- JSON and schemas ----------------------------------------------------------------------------------


def _schema(*args: str) -> dict:
    res = invoke("schema", *args)
    assert res.exit_code == 0, res.output
    schema = json.loads(res.output)
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


@pytest.mark.parametrize(
    "spec", [SPECS / "cascade_two_mode.yaml", SPECS / "cascade_jumps.yaml", None], ids=["two", "jumps", "bad"]
)
def test_certificate_json_validates_against_its_schema(write_spec, tmp_path, spec) -> None:
    if spec is None:
        spec = write_spec(two_mode(A2="[[-1.0, 2.0], [0.0, 0.5]]"))
    res = analyze(spec, "-o", str(tmp_path), "--format", "json")
    assert res.exit_code in (0, 1), res.output
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1, files
    data = json.loads(files[0].read_text())
    schema = _schema("--certificate")
    jsonschema.validate(data, schema)
    assert (res.exit_code == 0) == (data["verdict"] == "certified")
    assert (data["verdict"] == "certified") == (data["reasons"] == [])
    for key in ("certgen_version", "spec", "kind", "verdict", "reasons", "modes", "chi_bar", "a",
                "tau_a_bound", "tau_a", "checks"):
        assert key in data
    # the schema is not vacuous: a wrong verdict word and a wrong status word are rejected
    for bad in ({**data, "verdict": "maybe"}, {**data, "checks": [{**data["checks"][0], "status": "ok"}]}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)


def test_schema_prints_the_spec_schema() -> None:
    from ruamel.yaml import YAML

    schema = _schema()
    yaml = YAML(typ="safe", pure=True)
    for path in sorted(SPECS.glob("*.yaml")):
        jsonschema.validate(yaml.load(path.read_text()), schema)
    good = yaml.load(two_mode())
    jsonschema.validate(good, schema)
    bad = yaml.load(two_mode())
    bad["modes"][0]["colour"] = "red"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


# --- entry points and import cost ----------------------------------------------------------------------


def test_python_m_certgen_help() -> None:
    res = subprocess.run([sys.executable, "-m", "certgen", "--help"], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert res.returncode == 0, res.stderr
    for cmd in ("analyze", "validate", "schema"):
        assert cmd in res.stdout


def test_version() -> None:
    import certgen

    res = invoke("--version")
    assert res.exit_code == 0
    assert certgen.__version__ in res.output


HEAVY = ("sympy", "cvxpy", "casadi")


@pytest.mark.parametrize("args", [["--help"], ["analyze", "--help"], ["schema"]], ids=" ".join)
def test_help_does_not_import_heavy_modules(args: list[str]) -> None:
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from certgen.cli.app import app\n"
        f"res = CliRunner().invoke(app, {args!r})\n"
        "assert res.exit_code == 0, res.output\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_a_closed_pipe_keeps_the_analysis_exit_code() -> None:
    """`certgen analyze X | head -1` exits with the verdict's code, not rich's 1 (the not-certified code)."""
    import subprocess
    import sys

    spec = ROOT / "specs" / "cascade_jumps.yaml"
    for extra, code in (([], 0), (["--tau-a", "0.01"], 1)):
        with subprocess.Popen([sys.executable, "-m", "certgen", "analyze", str(spec), "--no-compare", "--points",
                               "500", *extra], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL) as proc:
            assert proc.stdout is not None
            proc.stdout.readline()
            proc.stdout.close()  # the reader goes away after one line
            assert proc.wait(timeout=300) == code


@pytest.mark.parametrize("width", [60, 80, 100, 120])
def test_terminal_summary_never_cuts_a_number(width: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """At every terminal width each per-mode constant and filter gain is printed whole (no ellipsis) and equals the
    JSON to its printed digits."""
    import json

    monkeypatch.setenv("COLUMNS", str(width))
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "zhang_tanwani_2019_linear.yaml"), "--no-compare",
                                   "--points", "500", "-o", str(tmp_path), "--format", "json"])
    assert res.exit_code == 0, res.output
    assert "…" not in res.output
    cert = json.loads((tmp_path / "zhang_tanwani_2019_linear.json").read_text())
    printed = set(re.findall(r"[-+]?\d[\d.]*(?:e[-+]\d+)?", res.output))
    from certgen.numeric import fmt_down, fmt_up

    # the ISS constants in their directions (rates down, gains up), the filter gains to nearest
    for m in cert["modes"]:
        for k in ("a_o", "gamma_o", "a_c", "gamma_c", "nu_bar", "a_p", "gamma_p"):
            shown = fmt_down(m[k], 6) if k.startswith("a_") else fmt_up(m[k], 6)
            assert shown in printed, (width, m["name"], k)
    for m in cert["sampling"]["modes"]:
        for k in ("beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c"):
            assert f"{m[k]:.6g}" in printed, (width, m["name"], k)


def test_format_lists_exactly_what_is_written(tmp_path: Path) -> None:
    """Issue 17 item 9: --format json writes the JSON only; ``code`` (in the default) adds the trigger sources."""
    spec = SPECS / "tabuada_observer.yaml"
    only = tmp_path / "json"
    res = CliRunner().invoke(app, ["analyze", str(spec), "-o", str(only), "--format", "json", "--no-compare",
                                   "--points", "500"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in only.iterdir()) == ["tabuada_observer.json"]
    both = tmp_path / "default"
    res = CliRunner().invoke(app, ["analyze", str(spec), "-o", str(both), "--no-compare", "--points", "500"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in both.iterdir()) == ["tabuada_observer.json", "tabuada_observer.md",
                                                      "tabuada_observer.tex", "tabuada_observer_trigger.c",
                                                      "tabuada_observer_trigger.py"]
    assert (both / "tabuada_observer.json").read_bytes() == (only / "tabuada_observer.json").read_bytes()


@pytest.mark.parametrize("cmd", ["analyze", "validate", "simulate", "verify", "schema"])
def test_help_shows_no_value_for_flags_and_names_arguments_as_the_text_does(cmd: str) -> None:
    """Issue #17 item 10: a flag takes no value, so its help must not show one ("<bool>"); arguments are named
    in capitals as the command's text names them (SPEC), and the defaults stated are the ones the code uses."""
    res = CliRunner().invoke(app, [cmd, "--help"], terminal_width=80)
    assert res.exit_code == 0, res.output
    assert "<bool>" not in res.output and "{spec}" not in res.output
    assert max(len(line) for line in res.output.splitlines()) <= 80
    if cmd == "simulate":
        from certgen.bounds.filters import ETA0
        from certgen.simulate.engine import CONVERGED, HORIZON_GROWTH

        text = " ".join(res.output.split())
        m = re.search(r"\|state\| <= ([0-9.e+-]+) \|state\(0\)\|, at most ([0-9.]+) times", text)
        assert m is not None and float(m.group(1)) == CONVERGED and float(m.group(2)) == HORIZON_GROWTH
        assert f"{ETA0:g} in certgen's designs" in text
