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
    a, b = _cert(par, m=m, k=2.0, th=0.5), _cert(num)  # at fixed values (the ranges dropped: one point)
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


def test_a_stored_point_that_does_not_reverify_is_computed_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                                 ) -> None:
    """The sweep's folder is the user's (often shared): a certified point read back is used only when its claims
    re-verify without a solver. An edited bound, or an entry from another certgen build (the key's fingerprint),
    is computed again, and the table is the computed one."""
    import json

    from certgen.pipeline import result_cache

    axes = [Axis("k", (1.0, 4.0))]
    cache = tmp_path / "cache"
    first = run_sweep(FAMILY, axes, cache, points=500)
    entries = sorted(cache.glob("*.json"))
    doc = json.loads(entries[0].read_text(encoding="utf-8"))
    doc["tau_a_bound"] = doc["tau_a_bound"] / 10  # a bound the V_p do not prove
    entries[0].write_text(json.dumps(doc), encoding="utf-8")
    again = run_sweep(FAMILY, axes, cache, points=500)
    assert [r.cached for r in again.rows].count(True) == 1
    assert write_csv(first, tmp_path / "a.csv").read_bytes() == write_csv(again, tmp_path / "b.csv").read_bytes()
    # entries that are not certificates of the schema (a list, an unknown verdict) are computed again, no crash
    for junk in ("[]", json.dumps(dict(json.loads(entries[1].read_text(encoding="utf-8")), verdict="Certified"))):
        entries[1].write_text(junk, encoding="utf-8")
        again = run_sweep(FAMILY, axes, cache, points=500)
        assert [r.cached for r in again.rows].count(True) == 1  # the entries are named by key, not in grid order
        assert write_csv(first, tmp_path / "a.csv").read_bytes() == write_csv(again, tmp_path / "c.csv").read_bytes()
    # another build: every key changes, nothing stored is read
    monkeypatch.setattr(result_cache, "fingerprint", lambda: "another build")
    third = run_sweep(FAMILY, axes, cache, points=500)
    assert not any(r.cached for r in third.rows)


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


def test_a_grid_keeps_its_ends_and_writes_clean_interior_values() -> None:
    """The ends exactly as given (even with more digits than the interior's 15), the interior within 1e-15 of the
    equally spaced value and printed as the decimal it is meant to be (a newcomer saw b = 1.1749999999999998)."""
    ax = parse_axis("b=0.8:1.2:17")
    assert ax.values[0] == 0.8 and ax.values[-1] == 1.2 and ax.values[15] == 1.175 and repr(ax.values[15]) == "1.175"
    odd = parse_axis("t=0.12345678901234567:1:3")
    assert odd.values[0] == 0.12345678901234567 and odd.values[-1] == 1.0
    assert all(math.isclose(v, 0.8 + 0.4 * i / 16, rel_tol=1e-15) for i, v in enumerate(ax.values))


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


# --- a certificate over the parameter box (issue #18 item 2, cascade specs) ------------------------------------


def _fixed_with_given(tmp: Path, robust, values: dict[str, float], i: int) -> Path:  # type: ignore[no-untyped-def]
    """The family at fixed ``values`` (no ranges), numbers only, with the robust certificate's V_p given."""
    from ruamel.yaml import YAML

    y = YAML(typ="safe")
    data = y.load(FAMILY.read_text())
    m, k, c = 1.0, values["k"], values["c"]
    data.pop("parameters")
    data["name"] = f"point-{i}"
    for mode, factor in zip(data["modes"], (1.0, 4.0), strict=True):
        mode["A"] = [[0.0, 1.0], [-factor * k / m, -c / m]]
        mc = next(x for x in robust.modes if x.name == mode["name"])
        mode["given"] = {"P_c": mc.P_c, "P_o": mc.P_o, "weight": mc.weight}
    p = tmp / f"point{i}.yaml"
    with p.open("w") as fh:
        y.dump(data, fh)
    return p


def _worst_point(robust) -> tuple[dict[str, float], float]:  # type: ignore[no-untyped-def]
    """A local search over the box for the value where the robust V_p decrease least: the largest generalised
    eigenvalue of (A_p(k, c)' P_c + P_c A_p(k, c), P_c) over the modes (the plant part of V_p; its observer part
    does not depend on k, c), maximised by L-BFGS-B from the centre and the four corners."""
    import numpy as np
    import scipy.linalg as sla
    from scipy.optimize import minimize

    P = {m.name: np.array(m.P_c) for m in robust.modes}

    def rate(th: np.ndarray) -> float:
        k, c = float(th[0]), float(th[1])
        worst = -math.inf
        for name, factor in (("soft", 1.0), ("stiff", 4.0)):
            A = np.array([[0.0, 1.0], [-factor * k, -c]])
            worst = max(worst, float(np.max(sla.eigh(A.T @ P[name] + P[name] @ A, P[name], eigvals_only=True))))
        return worst

    best = (math.inf, np.zeros(2))
    for x0 in ([2.25, 2.0], [1.5, 1.5], [1.5, 2.5], [3.0, 1.5], [3.0, 2.5]):
        res = minimize(lambda th: -rate(th), np.array(x0), method="L-BFGS-B", bounds=[(1.5, 3.0), (1.5, 2.5)])
        if res.fun < best[0]:
            best = (float(res.fun), res.x)
    return {"k": float(best[1][0]), "c": float(best[1][1])}, -best[0]


def test_robust_certificate_holds_at_every_vertex_and_at_random_points_of_the_box(tmp_path: Path) -> None:
    """Independent of the vertex argument: at each corner of the box, at the worst point of a local search over the
    parameters and at 50 random points, the fixed-parameter analysis with the robust certificate's V_p given
    (designing nothing) certifies, and the robust bound is no smaller than the one certgen finds at the nominal
    values alone (a family claim costs at least as much)."""
    import numpy as np

    robust = _cert(FAMILY)
    assert robust.verdict == "certified" and robust.parameter_box == {"k": [1.5, 3.0], "c": [1.5, 2.5]}
    assert robust.guarantee.startswith("for every parameter value in the box")
    worst, lam = _worst_point(robust)
    # the certificate's rate must hold at the worst point too: lambda_max <= -a (the decrease the bound uses)
    assert lam <= -robust.a * (1 - 1e-9), (worst, lam, robust.a)
    rng = np.random.default_rng(3)
    pts = [{"k": k, "c": c} for k in (1.5, 3.0) for c in (1.5, 2.5)] + [worst]
    pts += [{"k": float(rng.uniform(1.5, 3.0)), "c": float(rng.uniform(1.5, 2.5))} for _ in range(50)]
    for i, pt in enumerate(pts):
        cert = _cert(_fixed_with_given(tmp_path, robust, pt, i))
        assert cert.verdict == "certified", (pt, cert.reasons)
    nominal = _cert(FAMILY, k=2.0, c=2.0)
    assert nominal.parameter_box is None and robust.tau_a_bound >= nominal.tau_a_bound  # type: ignore[operator]


def test_robust_negative_control_is_not_certified_and_names_the_unstable_point(tmp_path: Path) -> None:
    """The issue's control: damping th^2 - 0.01, th in [-1, 1]: stable at the vertices th = +-1, unstable at
    th = 0. th^2 is not multi-affine, so it is enclosed by intervals ([-0.01, 0.99] contains the unstable value),
    and the analysis must not certify; it reports a sampled point."""
    spec = _write(tmp_path, "neg", PARAMETRIC.format(name="neg", m=1.0, th=1.0, damping="-(th**2 - 0.01)/m"))
    cert = run_analysis(load_spec(spec), Options(points=500, compare=False)).certificate
    assert cert.verdict == "not-certified" and cert.parameter_box is not None
    # at th = +-1, the box's corners, the damping is 0.99 (stable): the unstable point found is a sampled one
    why = [r for r in cert.reasons if r.startswith("over the box: the least stable parameter point of the box's 8 "
                                                    "corners and 16 sampled points is m = ")]
    assert len(why) == 1 and "(a sampled point; mode" in why[0] and "contains an unstable system" in why[0], why
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare", "--points", "500"])
    assert res.exit_code == 1 and "ROBUST" in res.output


def test_a_refused_box_names_its_unstable_corner_with_the_closed_form_eigenvalue(tmp_path: Path) -> None:
    """A = [[-1, 1], [0, -th]], th in [-0.5, 1], is multi-affine: its vertex matrices are the corners', and the
    eigenvalues are -1 and -th, so the least stable point is the corner th = -0.5 with real part exactly 0.5 (the
    enclosure's vertices do not say which value they come from; the refusal does)."""
    spec = tmp_path / "corner.yaml"
    spec.write_text("""certgen: 1
name: unstable-corner
kind: cascade
parameters:
  th: {value: 0.5, range: [-0.5, 1.0]}
modes:
  - {name: a, A: [[-1.0, 1.0], [0.0, "-th"]], B: [[1.0], [0.0]], F: [[-2.0]], G: [[1.0]]}
  - {name: b, A: [[-2.0, 0.0], [1.0, -1.0]], B: [[0.0], [1.0]], F: [[-3.0]], G: [[1.0]]}
""")
    cert = run_analysis(load_spec(spec), Options(points=500, compare=False)).certificate
    assert cert.verdict == "not-certified"
    why = [r for r in cert.reasons if r.startswith("over the box:")]
    assert why == ["over the box: the least stable parameter point of the box's 2 corners and 16 sampled points is "
                   "th = -0.5 (a corner of the box; mode 'a', largest eigenvalue real part 0.5; the family contains "
                   "an unstable system)"], why


def test_a_box_of_more_than_64_corners_says_how_many_it_evaluated(tmp_path: Path) -> None:
    """Seven ranged parameters (128 corners): 64 corners, a seeded subset spread over the box, are evaluated and the
    refusal says so; th's lower end, the unstable one (eigenvalue -th = 0.5), is among them."""
    extra = "".join(f"  p{j}: {{value: 0.0, range: [-1.0, 1.0]}}\n" for j in range(6))
    spec = tmp_path / "wide.yaml"
    spec.write_text(f"""certgen: 1
name: wide-box
kind: cascade
parameters:
  th: {{value: 0.5, range: [-0.5, 1.0]}}
{extra}modes:
  - {{name: a, A: [[-1.0, 1.0], [0.0, "-th"]], B: [[1.0], [0.0]], F: [[-2.0]], G: [[1.0]]}}
  - {{name: b, A: [[-2.0, 0.0], [1.0, -1.0]], B: [[0.0], [1.0]], F: [[-3.0]], G: [[1.0]]}}
""")
    cert = run_analysis(load_spec(spec), Options(points=500, compare=False)).certificate
    why = [r for r in cert.reasons if r.startswith("over the box:")]
    assert len(why) == 1 and why[0].startswith("over the box: the least stable parameter point of 64 of the box's 128 "
                                               "corners and 16 sampled points is th = -0.5, "), why
    assert "(a corner of the box; mode 'a', largest eigenvalue real part 0.5;" in why[0]


def test_the_declared_units_travel_with_the_box_and_the_values(tmp_path: Path) -> None:
    """parameters.NAME.unit (msd_family: m in kg, k in N/m, c in N s/m) is in the certificate and in every place the
    box or the values are written: theorem, guarantee, summary, Markdown and the emitted trigger's box statement;
    a parameter without a unit gets none, and a spec without units has parameter_units null."""
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["analyze", str(FAMILY), "-o", str(out), "--format", "json,md", "--no-compare",
                                   "--points", "500"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "msd_family.json").read_text())
    assert doc["parameter_units"] == {"m": "kg", "k": "N/m", "c": "N s/m"}
    box = "k in [1.5, 3] N/m, c in [1.5, 2.5] N s/m"
    assert box in doc["theorem"] and box in doc["guarantee"]
    assert "k in [1.5, 3] N/m" in " ".join(res.output.split()) and "m = 1 kg, k = 2 N/m, c = 2 N s/m" in res.output
    md = (out / "msd_family.md").read_text()  # Markdown escapes the brackets
    assert "k in \\[1.5, 3\\] N/m" in md and "nominal m = 1 kg, k = 2 N/m, c = 2 N s/m" in md
    plain = _write(tmp_path, "plain", PARAMETRIC.format(name="plain", m=1.0, th=0.5, damping="-(th**2 + 0.35)/m"))
    cert = run_analysis(load_spec(plain), Options(points=500, compare=False)).certificate
    assert cert.parameter_units is None and "th in [-1, 1] (the LMIs" in cert.theorem  # no unit after the range


def test_robust_certificate_verifies_and_a_sampled_loop_with_an_unused_range_is_certified(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["analyze", str(FAMILY), "-o", str(out), "--format", "json", "--no-compare",
                                   "--points", "500"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["verify", str(out / "msd_family.json"), str(FAMILY)])
    assert res.exit_code == 0 and "VERIFIED" in res.output, res.output
    # a sampled loop with a ranged parameter its matrices do not use: a box of one loop, certified as that loop
    # (sampled families proper: tests/test_sampled_family.py)
    sampled = (SPECS / "tabuada_observer.yaml").read_text().replace(
        "kind: sampled-output-feedback",
        "kind: sampled-output-feedback\nparameters:\n  g: {value: 1.0, range: [0.5, 2]}")
    spec = _write(tmp_path, "sampled", sampled)
    cert = run_analysis(load_spec(spec), Options(points=500, compare=False)).certificate
    plain = run_analysis(load_spec(SPECS / "tabuada_observer.yaml"), Options(points=500, compare=False)).certificate
    assert cert.verdict == "certified" and cert.parameter_box == {"g": [0.5, 2.0]}
    assert cert.tau_a_bound == plain.tau_a_bound and "ROBUST" in cert.theorem
    # the same loop swept: each point is analysed at fixed values (g unused by the matrices: one bound)
    sweep = run_sweep(spec, [Axis("g", (0.5, 2.0))], None, points=500)
    assert [r.outcome for r in sweep.rows] == ["certified", "certified"]


# --- the executor layer: Dask gives the table of the process pool, and survives a dying worker -------------------

@pytest.mark.filterwarnings("ignore")  # distributed's own shutdown and port warnings are not certgen's
def test_sweep_on_a_dask_local_cluster_gives_the_process_pools_table(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    # the 7 x 7 grid of the two-parameter family, both executors with 2 workers, separate caches. The
    # family's max-decay design (one SDP per block) instead of its min-bound search (~60 SDPs per point): what
    # is compared here is the executors, and 98 min-bound searches cost this suite over a minute and a half
    spec = tmp_path / "msd_family.yaml"
    spec.write_text(FAMILY.read_text(encoding="utf-8").replace("dwell: {N0: 1}",
                                                               "dwell: {N0: 1}\ndesign: {objective: max-decay}"),
                    encoding="utf-8")
    axes = [Axis("k", tuple(1.5 + 0.25 * i for i in range(7))), Axis("c", tuple(1.5 + 0.5 * i / 3 for i in range(7)))]
    pool = run_sweep(spec, axes, tmp_path / "pool", points=200, jobs=2)
    dask = run_sweep(spec, axes, tmp_path / "dask", points=200, jobs=2, scheduler="local")
    assert len(dask.rows) == 49
    assert not any(r.cached for r in dask.rows)  # separate caches: a shared one would make this unfailable
    assert write_csv(pool, tmp_path / "p.csv").read_bytes() == write_csv(dask, tmp_path / "d.csv").read_bytes()


@pytest.mark.filterwarnings("ignore")
def test_a_task_whose_dask_worker_dies_is_recorded_as_crashed_and_the_others_finish() -> None:
    pytest.importorskip("distributed")
    import dask

    from certgen.pipeline.executor import CRASHED, map_ordered

    def work(x: int) -> tuple[str, int]:
        import os

        if x < 0:
            os._exit(1)  # the worker process dies, as on an out-of-memory kill
        return ("ok", x * x)

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        out = list(map_ordered(work, [1, -1, 3], jobs=2, scheduler="local",
                               crashed=lambda t, msg: (CRASHED, t)))
    assert out == [("ok", 1), (CRASHED, -1), ("ok", 9)]


def test_an_unknown_scheduler_is_bad_input(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    res = CliRunner().invoke(app, ["sweep", str(FAMILY), "--param", "k=1.5,3", "-o", str(tmp_path),
                                   "--scheduler", "udp://nowhere"])
    assert res.exit_code == 2 and "tcp://HOST:PORT" in res.output, res.output


def test_verify_refuses_a_certificate_whose_box_was_widened(tmp_path: Path) -> None:
    """The box is the claim's scope: widening it by hand (c down to an anti-damped -5) must not verify."""
    cert = _cert(FAMILY)
    data = json.loads(cert.to_json())
    data["parameter_box"] = {"k": [0.0, 100.0], "c": [-5.0, 2.5]}
    path = tmp_path / "wide.json"
    path.write_text(json.dumps(data))
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 2 and "claims the parameter box" in res.output, res.output
    # and a point's certificate (no box) is not the family's claim either, nor the family's a point's
    point = _cert(FAMILY, k=2.0, c=2.0)
    data = json.loads(point.to_json())
    data["parameters"] = {"m": 1.0, "k": 2.0, "c": 2.0}
    data.pop("parameter_box")
    path.write_text(json.dumps(data))
    assert CliRunner().invoke(app, ["verify", str(path), str(FAMILY)]).exit_code == 0


@pytest.mark.parametrize(("entry", "words"), [("-sqrt(th + 1)", "non-integer power"),
                                              ("-1/th", "unbounded over the parameter box")])
def test_entries_that_cannot_be_enclosed_over_the_box_are_refused_with_their_path(tmp_path: Path, entry: str,
                                                                                   words: str) -> None:
    spec = _write(tmp_path, "enc", PARAMETRIC.format(name="enc", m=1.0, th=0.5, damping=entry))
    with pytest.raises(SpecError) as exc:
        load_spec(spec)
    assert exc.value.path == "modes[0].A[1][1]" and words in str(exc.value), str(exc.value)
    # the same family is still swept point by point
    sweep = run_sweep(spec, [Axis("th", (0.5, 1.0))], None, points=500)
    assert [r.outcome for r in sweep.rows] == ["certified", "certified"]


def test_a_ranged_parameter_in_a_jump_map_is_refused_over_the_box_but_swept(tmp_path: Path) -> None:
    text = PARAMETRIC.format(name="jmp", m=1.0, th=0.5, damping="-0.6/m") + (
        "jumps:\n  - {J: [[1.0, 0.0], [0.0, \"th\"]]}\n")
    spec = _write(tmp_path, "jmp", text)
    with pytest.raises(SpecError) as exc:
        load_spec(spec)
    assert exc.value.path == "jumps[0].J" and "not supported over a range" in str(exc.value)
    sweep = run_sweep(spec, [Axis("th", (0.5, 0.9))], None, points=500)
    assert [r.outcome for r in sweep.rows] == ["certified", "certified"]
    assert sweep.rows[0].tau_a_bound != sweep.rows[1].tau_a_bound  # the jump's th is used at each point


def test_a_box_with_multi_affine_entries_is_proved_exactly_and_a_false_rate_is_not(tmp_path: Path) -> None:
    """msd_family's entries are affine in k and c (m fixed): the exact vertices are the spec's formulas at the
    corners in rational arithmetic (here all exactly representable, so equal to the float vertices), and verify
    proves the robust decrease at every vertex combination by exact LDL^T. A rate 1.5 x the stored one is refused
    (the exact test fails and the floating-point one with it). With m ranged, -k/m is not multi-affine: that path
    has no exact vertices and the claim stays floating point."""
    from fractions import Fraction

    fam = load_spec(FAMILY).family
    assert fam is not None and set(fam.exact_vertices) == set(fam.vertices) == {"modes[0].A", "modes[1].A"}
    # the corners in the order of the sorted parameter names (c, then k), as the float vertices
    corners = [(k, c) for c in (Fraction(3, 2), Fraction(5, 2)) for k in (Fraction(3, 2), Fraction(3))]
    for path, stiff in (("modes[0].A", 1), ("modes[1].A", 4)):
        want = [[[0, 1], [-stiff * k, -c]] for k, c in corners]
        assert [[list(r) for r in m] for m in fam.exact_vertices[path]] == want
        assert [[[float(v) for v in r] for r in m] for m in fam.exact_vertices[path]] == list(fam.vertices[path])
    cert = _cert(FAMILY)
    path = tmp_path / "c.json"
    path.write_text(cert.to_json())
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 0, res.output
    assert res.output.count("proved      [exact] mode") >= 2 * 2 and "every vertex of the box, exact" in res.output
    data = json.loads(cert.to_json())
    data["modes"][0]["a_p"] *= 1.5
    path.write_text(json.dumps(data))
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 1 and "failed" in res.output, res.output
    ranged_m = FAMILY.read_text().replace("m: {value: 1.0, unit: kg}", "m: {value: 1.0, range: [0.9, 1.1], unit: kg}")
    fam_m = load_spec(_write(tmp_path, "ranged_m", ranged_m)).family
    assert fam_m is not None and not fam_m.exact_vertices and fam_m.vertices
