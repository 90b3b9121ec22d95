"""`certgen verify` (issue #17 item 11): shipped certificates verify, hand-edited ones do not.

The certificates are made once per module by `certgen analyze SPEC --format json --no-compare` (in
parallel subprocesses, with few grid points: verify does not look at the grid evidence), then edited
in memory the way a careless or dishonest hand would: a P entry, a rate, chi, the bound, the spec.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from certgen.check.verify import run_verify
from certgen.cli.app import app
from tests.helpers import ROOT, SPECS

LINEAR = ["cascade_two_mode", "cascade_three_mode", "cascade_jumps", "zhang_tanwani_2019_linear",
          "sampled_double_integrator"]
NONLINEAR = ["cascade_nonlinear"]
CASCADE = ["cascade_two_mode", "cascade_three_mode", "cascade_jumps"]
SAMPLED = ["zhang_tanwani_2019_linear", "sampled_double_integrator"]


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("verify_certs")

    def make(stem: str) -> tuple[str, Path]:
        d = out / stem
        res = CliRunner().invoke(app, ["analyze", str(SPECS / f"{stem}.yaml"), "-o", str(d), "--format", "json",
                                       "--no-compare", "--points", "100"])
        assert res.exit_code == 0, res.output
        (path,) = d.glob("*.json")
        return stem, path

    return dict(make(stem) for stem in LINEAR + NONLINEAR)


def _edit(src: Path, dst: Path, change: Any) -> Path:
    data = json.loads(src.read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    change(data)
    dst.write_text(json.dumps(data), encoding="utf-8")
    return dst


def _run(cert: Path, stem: str) -> tuple[int, str, str]:
    return run_verify(cert, SPECS / f"{stem}.yaml")


def _failed(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith("failed")]


@pytest.mark.parametrize("stem", LINEAR)
def test_shipped_linear_certificates_verify_and_the_bound_claims_are_proved(certs: dict[str, Path], stem: str) -> None:
    code, text, err = _run(certs[stem], stem)
    assert code == 0, text + err
    assert "verdict: VERIFIED" in text.splitlines()[-1]
    assert not _failed(text)
    lines = text.splitlines()
    # every claim the bound rests on is proved exactly for linear modes
    decrease = [ln for ln in lines if "V_p' <= -a_p V_p" in ln or "flow set:" in ln]
    jumps = [ln for ln in lines if "] switch " in ln and "M_p" in ln]
    bound = [ln for ln in lines if "tau_a_bound >=" in ln]
    assert decrease and jumps and bound
    assert all(ln.startswith("proved") for ln in decrease + jumps + bound), "\n".join(decrease + jumps + bound)


def test_nonlinear_certificate_passes_numerically_and_says_so(certs: dict[str, Path]) -> None:
    code, text, _ = _run(certs["cascade_nonlinear"], "cascade_nonlinear")
    assert code == 0, text
    vp = [ln for ln in text.splitlines() if "V_p' <= -a_p V_p" in ln]
    assert vp and all(ln.startswith("passed      [float]") and "not proved" in ln for ln in vp)
    assert any(ln.startswith("not-checked") for ln in text.splitlines())


def test_cli_verify_exit_codes(certs: dict[str, Path], tmp_path: Path) -> None:
    runner = CliRunner()
    ok = runner.invoke(app, ["verify", str(certs["cascade_two_mode"]), str(SPECS / "cascade_two_mode.yaml")])
    assert ok.exit_code == 0, ok.output
    assert "VERIFIED" in ok.output
    # a certificate paired with another spec: exit 2 (the spec sha256 differs)
    wrong = runner.invoke(app, ["verify", str(certs["cascade_two_mode"]), str(SPECS / "cascade_three_mode.yaml")])
    assert wrong.exit_code == 2
    assert "another spec" in wrong.output
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    assert runner.invoke(app, ["verify", str(bad), str(SPECS / "cascade_two_mode.yaml")]).exit_code == 2
    bad.write_text(json.dumps({"certgen_version": "0"}), encoding="utf-8")
    assert runner.invoke(app, ["verify", str(bad), str(SPECS / "cascade_two_mode.yaml")]).exit_code == 2
    missing = runner.invoke(app, ["verify", str(certs["cascade_two_mode"]), str(tmp_path / "none.yaml")])
    assert missing.exit_code == 2


@pytest.mark.parametrize("stem", LINEAR)
def test_sign_flip_in_P_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def flip(d: dict[str, Any]) -> None:
        d["modes"][0]["P_c"][0][0] = -d["modes"][0]["P_c"][0][0]

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", flip), stem)
    assert code == 1
    name = json.loads(certs[stem].read_text())["modes"][0]["name"]
    assert any(f"mode {name}: P_c > 0" in ln and "lambda_min" in ln for ln in _failed(text)), text


@pytest.mark.parametrize("stem", LINEAR)
def test_P_c_halved_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def halve(d: dict[str, Any]) -> None:
        d["modes"][0]["P_c"] = [[0.5 * v for v in row] for row in d["modes"][0]["P_c"]]

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", halve), stem)
    assert code == 1, text
    assert _failed(text)


@pytest.mark.parametrize("stem", CASCADE)
def test_rate_a_p_raised_by_ten_percent_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def raise_rate(d: dict[str, Any]) -> None:
        d["modes"][0]["a_p"] *= 1.1

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", raise_rate), stem)
    assert code == 1
    name = json.loads(certs[stem].read_text())["modes"][0]["name"]
    assert any(f"mode {name}: V_p' <= -a_p V_p" in ln for ln in _failed(text)), text


@pytest.mark.parametrize("stem", SAMPLED)
def test_sampled_rate_c0_p_raised_by_ten_percent_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def raise_rate(d: dict[str, Any]) -> None:
        d["sampling"]["modes"][0]["c0_p"] *= 1.1

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", raise_rate), stem)
    assert code == 1
    name = json.loads(certs[stem].read_text())["modes"][0]["name"]
    assert any(f"mode {name}: flow set" in ln for ln in _failed(text)), text


@pytest.mark.parametrize("stem", LINEAR)
def test_chi_lowered_by_ten_percent_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def lower(d: dict[str, Any]) -> None:
        d["chi_bar"] *= 0.9
        if d.get("sampling"):
            d["sampling"]["chi"] *= 0.9

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", lower), stem)
    # chi_bar is the tight generalised eigenvalue: 0.9 chi_bar (or max(0.9 chi, 1) < chi when chi > 1) breaks a switch
    assert code == 1, text
    assert any("switch " in ln and "M_p" in ln for ln in _failed(text)), text


@pytest.mark.parametrize("stem", LINEAR)
def test_bound_lowered_fails(certs: dict[str, Path], tmp_path: Path, stem: str) -> None:
    def lower(d: dict[str, Any]) -> None:
        d["tau_a_bound"] *= 0.999

    code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", lower), stem)
    assert code == 1
    assert any("tau_a_bound >=" in ln for ln in _failed(text)), text


@pytest.mark.parametrize("stem", CASCADE)
def test_mode_dependent_adt_is_proved_per_mode_and_a_lowered_bound_fails(certs: dict[str, Path], tmp_path: Path,
                                                                         stem: str) -> None:
    """Each tau_p of ``mode_dependent_adt`` is proved against the pair gains out of p and a_p (docs/derivations.md §3);
    one lowered by 0.1 % below ln(mu_p)/a_p fails, and so does a mode left out."""
    import math

    data = json.loads(certs[stem].read_text(encoding="utf-8"))
    mda = data["mode_dependent_adt"]
    assert mda and set(mda) == {m["name"] for m in data["modes"]}
    code, text, _ = _run(certs[stem], stem)
    assert code == 0, text
    lines = [ln for ln in text.splitlines() if "mode-dependent ADT" in ln]
    assert len(lines) == len(mda) and all(ln.startswith("proved") for ln in lines), lines
    # the mode whose bound is set by a jump gain above 1 (tau_p > 0): lower it just below ln(mu_p) / a_p
    a_p = {m["name"]: m["a_p"] for m in data["modes"]}
    mu = {p: max([1.0] + [pc["chi_exact"] for pc in data["pairs"] if pc["source"] == p]) for p in mda}
    p = max(mda, key=lambda k: mda[k])
    for q in mda:
        assert mda[q] >= math.log(mu[q]) / a_p[q] * (1 - 1e-12), (q, mda[q], mu[q], a_p[q])
    if mda[p] > 0:  # cascade_jumps' unforced jump gains are all <= 1, so every tau_p is 0 there
        def lower(d: dict[str, Any]) -> None:
            d["mode_dependent_adt"][p] = 0.999 * math.log(mu[p]) / a_p[p]

        code, text, _ = _run(_edit(certs[stem], tmp_path / "c.json", lower), stem)
        assert code == 1
        assert any("mode-dependent ADT" in ln and f"mode {p}" in ln for ln in _failed(text)), text
    else:
        assert all(v <= 1 for v in mu.values())

    def drop(d: dict[str, Any]) -> None:
        del d["mode_dependent_adt"][p]

    code, text, _ = _run(_edit(certs[stem], tmp_path / "d.json", drop), stem)
    assert code == 1 and any("no bound for this mode" in ln for ln in _failed(text)), text


def test_mode_dependent_adt_out_of_its_scope_fails(certs: dict[str, Path], tmp_path: Path) -> None:
    """The claim is made for global cascade certificates only: one written into a sampled certificate, or an infinite
    bound, fails (no exit 3)."""
    def add(d: dict[str, Any]) -> None:
        d["mode_dependent_adt"] = {m["name"]: 1e9 for m in d["modes"]}

    code, text, _ = _run(_edit(certs["sampled_double_integrator"], tmp_path / "s.json", add),
                         "sampled_double_integrator")
    assert code == 1 and any("mode-dependent ADT" in ln and "global cascade" in ln for ln in _failed(text)), text

    def inf(d: dict[str, Any]) -> None:
        first = next(iter(d["mode_dependent_adt"]))
        d["mode_dependent_adt"][first] = 1e400  # json reads it as inf

    data = json.loads(certs["cascade_two_mode"].read_text(encoding="utf-8"))
    inf(data)
    (tmp_path / "i.json").write_text(json.dumps(data).replace("Infinity", "1e400"), encoding="utf-8")
    code, text, _ = _run(tmp_path / "i.json", "cascade_two_mode")
    assert code in (1, 2), text  # refused as input (the schema) or as a claim, never an internal error


def test_a_raised_above_min_a_p_fails(certs: dict[str, Path], tmp_path: Path) -> None:
    def raise_a(d: dict[str, Any]) -> None:
        d["a"] *= 1.1

    code, text, _ = _run(_edit(certs["cascade_two_mode"], tmp_path / "c.json", raise_a), "cascade_two_mode")
    assert code == 1
    assert any("a <= min_p a_p" in ln for ln in _failed(text)), text


def test_verify_imports_no_solver(certs: dict[str, Path]) -> None:
    code = ("import sys; from pathlib import Path; from certgen.check.verify import run_verify; "
            f"c, t, e = run_verify(Path({str(certs['zhang_tanwani_2019_linear'])!r}), "
            f"Path({str(SPECS / 'zhang_tanwani_2019_linear.yaml')!r})); "
            "assert c == 0, t + e; bad = [m for m in ('cvxpy', 'clarabel', 'casadi') if m in sys.modules]; "
            "assert not bad, bad")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_rule_bracket_witness_edits_fail(tmp_path: Path) -> None:
    """A requested periodic rule carries the lower end of its bracket; verify recomputes each witness's spectral
    radius and admissibility, so a witness moved off the tick grid or a bound raised above its signal fails."""
    d = tmp_path / "rule"
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "zhang_tanwani_2019_linear.yaml"), "-o", str(d),
                                   "--format", "json", "--no-compare", "--points", "100", "--rule", "periodic",
                                   "--period", "0.18"])
    assert res.exit_code == 0, res.output
    (path,) = d.glob("*.json")
    code, out, _ = _run(path, "zhang_tanwani_2019_linear")
    assert code == 0, out
    assert "is a destabilising signal" in out

    def shift(data: dict[str, Any]) -> None:
        data["sampling"]["rules"][0]["lower"][0]["dwells"][0] += 0.05

    def raise_bound(data: dict[str, Any]) -> None:
        data["sampling"]["rules"][0]["lower"][-1]["bound"] *= 1.2

    for name, change in (("shift", shift), ("raise", raise_bound)):
        code, out, _ = _run(_edit(path, tmp_path / f"{name}.json", change), "zhang_tanwani_2019_linear")
        assert code == 1 and any("is a destabilising signal" in ln for ln in _failed(out)), (name, out)
