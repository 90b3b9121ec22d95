"""Named parameters (issue #18 items 1 and 3): matrices written in parameters certify exactly as the same matrices
written in numbers, bad parameter input is a located spec error, and ``certgen sweep`` gives at every point the
certificate of that point, resumes from its cache and gives the same table for any number of jobs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.errors import SpecError
from certgen.pipeline.api import run_analysis
from certgen.pipeline.options import Options
from certgen.pipeline.sweep import Axis, parse_axis, run_sweep, write_csv
from certgen.spec.load import load_spec, load_spec_at
from tests.helpers import SPECS

FAMILY = SPECS / "msd_family.yaml"

PARAMETRIC = """certgen: 1
name: {name}
kind: cascade
parameters:
  m: {{value: {m}, range: [0.5, 2.0]}}
  k: {{value: 2.0, range: [1.0, 4.0]}}
  th: {{value: {th}, range: [-1.0, 1.0]}}
modes:
  - name: soft
    A: [[0.0, 1.0], ["-k/m", "{damping}"]]
  - name: stiff
    A: [[0.0, 1.0], ["-9*k/m", "{damping}"]]
"""

NUMERIC = """certgen: 1
name: {name}
kind: cascade
modes:
  - name: soft
    A: [[0.0, 1.0], [{a21}, {a22}]]
  - name: stiff
    A: [[0.0, 1.0], [{b21}, {a22}]]
"""


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(text)
    return p


def _cert(path: Path, **values: float):  # type: ignore[no-untyped-def]
    loaded = load_spec_at(path, values) if values else load_spec(path)
    return run_analysis(loaded, Options(points=500, compare=False)).certificate


def test_expressions_of_parameters_certify_as_the_same_numbers(tmp_path: Path) -> None:
    m = 1.25
    par = _write(tmp_path, "par", PARAMETRIC.format(name="fam", m=m, th=0.5, damping="-(th**2 + 0.35)/m"))
    num = _write(tmp_path, "num", NUMERIC.format(name="fam", a21=repr(-2.0 / m), b21=repr(-18.0 / m),
                                                 a22=repr(-(0.25 + 0.35) / m)))
    a, b = _cert(par), _cert(num)
    assert a.parameters == {"m": m, "k": 2.0, "th": 0.5} and b.parameters is None
    da, db = json.loads(a.to_json()), json.loads(b.to_json())
    for d in (da, db):
        d.pop("parameters")
        d.pop("spec")
    # the same numbers reach every stage (the entries agree to the last bit here), so the certificates agree
    assert da == db


@pytest.mark.parametrize(("edit", "path", "words"), [
    (("\"-k/m\"", "\"-k/mass\""), "modes[0].A[1][0]", "unknown name 'mass'"),
    (("\"-k/m\"", "\"__import__(k)\""), "modes[0].A[1][0]", "not allowed"),
    (("  m: {value: 1.0", "  x1: {value: 1.0"), "parameters.x1", "reserved"),
    (("  k: {value: 2.0, range: [1.0, 4.0]}", "  k: {value: 9.0, range: [1.0, 4.0]}"), "parameters.k.value",
     "outside its range"),
    (("  m: {value: 1.0", "  m: {value: 0.0"), "modes[0].A[1][0]", "not a finite real number"),
])
def test_bad_parameter_input_names_the_yaml_path(tmp_path: Path, edit: tuple[str, str], path: str,
                                                 words: str) -> None:
    text = PARAMETRIC.format(name="fam", m=1.0, th=0.5, damping="-0.6/m")
    text = text.replace("m: {value: 1.0, range: [0.5, 2.0]}", "m: {value: 1.0, range: [0.0, 2.0]}")
    bad = _write(tmp_path, "bad", text.replace(*edit))
    with pytest.raises(SpecError) as exc:
        load_spec(bad)
    assert exc.value.path == path and words in str(exc.value), str(exc.value)
    res = CliRunner().invoke(app, ["analyze", str(bad), "--no-compare"])
    assert res.exit_code == 2 and path in res.output, res.output


def test_sweep_rows_are_the_certificates_of_their_points_and_resume_from_the_cache(tmp_path: Path) -> None:
    axes = [Axis("k", (1.0, 2.5, 4.0))]
    cache = tmp_path / "cache"
    first = run_sweep(FAMILY, axes, cache, points=500)
    assert [r.values for r in first.rows] == [(1.0,), (2.5,), (4.0,)] and not any(r.cached for r in first.rows)
    for r in first.rows:
        single = _cert(FAMILY, k=r.values[0])
        assert r.outcome == single.verdict == "certified" and r.tau_a_bound == single.tau_a_bound
        assert r.rate == single.a and r.chi_bar == single.chi_bar
    # the bound depends on k (a sweep that ignored the value would give one number three times)
    assert len({r.tau_a_bound for r in first.rows}) == 3
    # a killed sweep: one point's certificate lost; the re-run computes only that one, same table bytes
    entries = sorted(cache.glob("*.json"))
    assert len(entries) == 3
    entries[1].unlink()
    again = run_sweep(FAMILY, axes, cache, points=500)
    assert [r.cached for r in again.rows].count(True) == 2
    a, b = write_csv(first, tmp_path / "a.csv"), write_csv(again, tmp_path / "b.csv")
    assert a.read_bytes() == b.read_bytes()


def test_sweep_table_is_the_same_for_one_and_two_jobs(tmp_path: Path) -> None:
    axes = [Axis("k", (1.0, 4.0)), Axis("c", (0.3, 1.0))]
    one = run_sweep(FAMILY, axes, tmp_path / "c1", points=500, jobs=1)
    two = run_sweep(FAMILY, axes, tmp_path / "c2", points=500, jobs=2)  # separate caches: both compute
    assert not any(r.cached for r in two.rows)
    assert write_csv(one, tmp_path / "1.csv").read_bytes() == write_csv(two, tmp_path / "2.csv").read_bytes()


def test_a_point_where_the_family_breaks_is_marked_and_sets_the_exit_code(tmp_path: Path) -> None:
    """Negative control from the issue: damping th^2 - 0.01, stable at th = +-1 and unstable at th = 0; the sweep
    must say that th = 0 is not certified (exit 1) and certify the other points."""
    spec = _write(tmp_path, "neg", PARAMETRIC.format(name="neg", m=1.0, th=1.0, damping="-(th**2 - 0.01)/m"))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(spec), "--param", "th=-1:1:5", "-o", str(out), "--points", "500",
                                   "--jobs", "1"])
    assert res.exit_code == 1, res.output
    assert "the first at th = 0: not-certified" in res.output
    rows = (out / "neg_sweep.csv").read_text().splitlines()
    assert rows[0].startswith("th,outcome,tau_a_bound")
    outcome = {float(r.split(",")[0]): r.split(",")[1] for r in rows[1:]}
    assert outcome == {-1.0: "certified", -0.5: "certified", 0.0: "not-certified", 0.5: "certified",
                       1.0: "certified"}
    assert (out / "neg_sweep.png").stat().st_size > 0 and (out / "neg_sweep.svg").stat().st_size > 0


def test_a_sweep_points_certificate_verifies_at_the_values_it_records(tmp_path: Path) -> None:
    cert = _cert(FAMILY, k=4.0)
    path = tmp_path / "point.json"
    path.write_text(cert.to_json())
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 0, res.output
    # the same certificate claimed for other values: the stored V_p no longer match the model at k = 1
    data = json.loads(cert.to_json())
    data["parameters"]["k"] = 1.0
    path.write_text(json.dumps(data))
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 1, res.output


@pytest.mark.parametrize(("text", "values"), [("m=0.5:2:4", (0.5, 1.0, 1.5, 2.0)), ("k=1,2.5", (1.0, 2.5)),
                                              ("c=0.3:0.3:1", (0.3,))])
def test_parse_axis(text: str, values: tuple[float, ...]) -> None:
    ax = parse_axis(text)
    assert all(math.isclose(a, b, rel_tol=1e-15) for a, b in zip(ax.values, values, strict=True))
    assert len(ax.values) == len(values)


@pytest.mark.parametrize("text", ["m", "m=2:1:3", "m=1:2:0", "m=a,b", "1m=1:2:3", "m=1:inf:3"])
def test_parse_axis_rejects(text: str) -> None:
    with pytest.raises(SpecError):
        parse_axis(text)
