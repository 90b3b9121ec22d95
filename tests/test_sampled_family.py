"""A sampled-data loop over a parameter box (issue #18 item 2; docs/derivations.md §11, "Sampled-data loops over a
box"): specs/zhang_tanwani_2019_family.yaml, the paper's two linear modes with an uncertain input gain b.

What is checked, independently of the vertex argument certgen relies on:

* at each corner of the box, at the worst point of a local search over b and at 50 random points, the flow-set
  claim S' <= -lambda c0_p S of the robust certificate (its P matrices, filters and rate, from the JSON) holds for
  the true loop at that b: the quadratic form N(b) of derivations §5 is rebuilt here in numpy from the spec's
  formulas written out below (B = [0; b]), and lambda_min(N) >= -1e-12 ||N|| (rounding only);
* at the same points, certgen verify's checker on the loop at that value alone (no box) re-proves the robust
  certificate's claims in rational arithmetic (the spec's `given:` route re-derives D1-D3, which an LMI-designed
  rule need not satisfy, so it is not the instrument here);
* a family whose box holds an unstable member is not certified (exit 1), and names a parameter point;
* certgen verify proves the certificate at the vertices and fails a certificate whose rate was raised;
* what the box does not cover (C, L, K ranged, a region with ranges, --front) is refused with its YAML path;
* the fixed-rate rule covers the box: certified at the members' flow matrices, re-checked by certgen verify over the
  box and on the loop at single values of b;
* the robust bound against the per-value certificates of a sweep: robust / worst <= 1.5 and >= 1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.check.verify import verify_certificate
from certgen.cli.app import app
from certgen.errors import SpecError
from certgen.model.core import build_model
from certgen.pipeline.api import run_analysis
from certgen.pipeline.options import Options
from certgen.spec.load import load_spec, load_spec_at
from tests.helpers import SPECS

FAMILY = SPECS / "zhang_tanwani_2019_family.yaml"
BOX = (0.8, 1.2)
OPTS = Options(points=500, compare=False)

# the spec's two modes written out (test data, not read through certgen): B = [0; b] in both
A = {"paper_mode1": np.array([[0.5, -1.0], [0.0, 0.5]]), "mode2_linearised": np.array([[0.25, 1.0], [1.0, 0.0]])}
C = np.array([[1.0, 0.0]])
L = {"paper_mode1": np.array([[3.5], [-3.0]]), "mode2_linearised": np.array([[2.25], [3.0]])}
K = {"paper_mode1": np.array([[-1.5, 2.5]]), "mode2_linearised": np.array([[3.0, 2.0]])}


def _B(b: float) -> np.ndarray:
    return np.array([[0.0], [b]])


@pytest.fixture(scope="module")
def robust() -> dict[str, Any]:
    cert = run_analysis(load_spec(FAMILY), OPTS).certificate
    return dict(json.loads(cert.to_json()))


def _flow_form(d: dict[str, Any], name: str, b: float) -> np.ndarray:
    """N of derivations §5 for mode ``name`` at gain b, from the certificate's numbers: v = (x, e, d_y, d_z),
    eta at its flow-set minimum |d|^2 / mu^2; the claim holds iff N >= 0 (beta >= r is asserted)."""
    mc = next(m for m in d["modes"] if m["name"] == name)
    f = next(m for m in d["sampling"]["modes"] if m["name"] == name)
    r = d["sampling"]["lambda"] * f["c0_p"]
    assert f["beta_o"] >= r and f["beta_c"] >= r
    Pc, Po, w = np.array(mc["P_c"]), np.array(mc["P_o"]), mc["weight"]
    a, bk, lc = A[name], _B(b) @ K[name], L[name] @ C
    eye = np.eye(7)
    X, E, Dy, Dz = eye[:2], eye[2:4], eye[4:5], eye[5:]
    xdot = (a - bk) @ X - bk @ (E + Dz)
    edot = (a - lc) @ E + L[name] @ Dy
    vp = X.T @ Pc @ X + w * E.T @ Po @ E
    vdot = X.T @ Pc @ xdot + xdot.T @ Pc @ X + w * (E.T @ Po @ edot + edot.T @ Po @ E)
    eta_o, eta_c = Dy.T @ Dy / f["mu_o"] ** 2, Dz.T @ Dz / f["mu_c"] ** 2
    Y, Z = C @ X, X + E
    eo = -f["beta_o"] * eta_o + f["rho_o"] * Y.T @ Y + f["gamma_o"] * Dy.T @ Dy
    ec = -f["beta_c"] * eta_c + f["rho_c"] * Z.T @ Z / 4 + f["gamma_c"] * Dz.T @ Dz
    N = -r * (vp + eta_o + eta_c) - (vdot + eo + ec)
    return np.asarray(0.5 * (N + N.T))


def _margin(d: dict[str, Any], b: float) -> float:
    """The smallest relative eigenvalue of N over the modes at b (>= 0: the claim holds at b)."""
    return min(float(np.linalg.eigvalsh(N).min()) / float(np.linalg.norm(N, 2))
               for N in (_flow_form(d, name, b) for name in A))


def _worst_b(d: dict[str, Any]) -> float:
    """A local search (bounded scalar minimisation, and a grid to start from) for the b of smallest margin."""
    from scipy.optimize import minimize_scalar

    grid = np.linspace(*BOX, 41)
    b0 = float(grid[int(np.argmin([_margin(d, float(b)) for b in grid]))])
    lo, hi = max(BOX[0], b0 - 0.01), min(BOX[1], b0 + 0.01)
    res = minimize_scalar(lambda b: _margin(d, float(b)), bounds=(lo, hi), method="bounded")
    return float(res.x) if res.fun < _margin(d, b0) else b0


def test_robust_event_rule_holds_at_the_vertices_the_worst_point_and_random_points(robust) -> None:
    assert robust["verdict"] == "certified", robust["reasons"]
    assert robust["parameter_box"] == {"b": list(BOX)} and "ROBUST" in robust["theorem"]
    assert robust["guarantee"].startswith("for every parameter value in the box b in [0.8, 1.2]")
    assert "observer running the plant's model at the same parameter value" in robust["guarantee"]
    assert robust["skipped"][-1].startswith("the event rule's front (not over a parameter box")  # --front: refused
    worst = _worst_b(robust)
    rng = np.random.default_rng(7)
    points = [*BOX, worst, *(float(v) for v in rng.uniform(*BOX, 50))]
    margins = [_margin(robust, b) for b in points]
    assert min(margins) >= -1e-12, (points[int(np.argmin(margins))], min(margins))
    # the worst point of the local search is where the claim is tightest, not a point of slack (it is at a
    # vertex or inside; either way no random point is below it by more than rounding)
    assert _margin(robust, worst) <= min(margins[3:]) + 1e-12
    # the fixed-parameter check of each value with the robust certificate: certgen verify's checker on the loop at
    # that b alone (the spec at fixed values, no box), which re-proves the flow-set claim, (L1)/(L5), the unsampled
    # decrease, the switches and the bound in rational arithmetic. Only the stored Q_c (a record of one vertex's
    # -(A'P + PA), the matrix the design verified last) cannot match every b, and is left out
    cert = Certificate.model_validate(robust)
    for b in points:
        at = load_spec_at(FAMILY, {"b": b})
        res = verify_certificate(cert, at, build_model(at.spec))
        bad = [c.line() for c in res.failed if not c.name.startswith("stored Q_")]
        assert not bad, (b, bad)
        assert sum(c.status == "proved" and c.name.startswith("flow set") for c in res.claims) == 2, b


def test_the_claim_is_tight_at_a_vertex(robust) -> None:
    """The certified rate is no slack figure: raised by a relative 1e-3 the form fails at some vertex."""
    raised = json.loads(json.dumps(robust))
    for f in raised["sampling"]["modes"]:
        f["c0_p"] *= 1.001
    assert min(_margin(raised, b) for b in BOX) < 0


def test_a_wide_box_keeps_the_threshold_design(tmp_path: Path) -> None:
    """A newcomer's report: on b in [0.64, 1.44] the threshold search fell back to the finer floored design (its
    bound 3.74 s below the narrow box's 8.87 s), because V_p's informational rate along the unsampled loop was taken
    over every combination of the vertex sets, pairing one member's A - B K with another's B K, and came out
    negative. Over the members' own combinations it is positive, and the design is the threshold design."""
    text = FAMILY.read_text().replace("range: [0.8, 1.2]", "range: [0.64, 1.44]")
    spec = tmp_path / "wide.yaml"
    spec.write_text(text)
    cert = run_analysis(load_spec(spec), OPTS).certificate
    assert cert.verdict == "certified", cert.reasons
    assert "raised to the largest uniform value" in cert.theorem and "failed" not in cert.theorem, cert.theorem
    assert all(m.a_p > 0 for m in cert.modes)


def test_a_box_with_an_unstable_member_is_not_certified(tmp_path: Path) -> None:
    """The negative control for a sampled loop: the input gain b^2 - 0.01 with b in [-1, 1] is 0.99 at both
    vertices and -0.01 at b = 0, where u pushes the wrong way and A - B K is not Hurwitz. b^2 is not multi-affine:
    its enclosure [-0.01, 0.99] holds the bad value, and the family must not certify."""
    text = FAMILY.read_text().replace("b: {value: 1.0, range: [0.8, 1.2]}", "b: {value: 1.0, range: [-1.0, 1.0]}")
    text = text.replace('B: [[0.0], ["b"]]', 'B: [[0.0], ["b**2 - 0.01"]]')
    assert text.count("b**2 - 0.01") == 2
    spec = tmp_path / "neg.yaml"
    spec.write_text(text)
    cert = run_analysis(load_spec(spec), OPTS).certificate
    assert cert.verdict == "not-certified" and cert.parameter_box == {"b": [-1.0, 1.0]}
    # b = +-1, the corners, are stable (gain 0.99): the unstable point found is a sampled one near b = 0
    assert any(r.startswith("over the box: the least stable parameter point of the box's 2 corners and 16 sampled "
                            "points is b = ") and "(a sampled point; mode" in r for r in cert.reasons), cert.reasons
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare", "--points", "500"])
    assert res.exit_code == 1 and "ROBUST" in res.output, res.output


def test_verify_proves_the_box_and_fails_a_raised_rate(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["analyze", str(FAMILY), "-o", str(out), "--format", "json", "--no-compare",
                                   "--points", "500"])
    assert res.exit_code == 0, res.output
    path = out / "zhang_tanwani_2019_family.json"
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 0 and "VERIFIED" in res.output, res.output
    vertex = [ln for ln in res.output.splitlines() if "vertex" in ln and "flow set" in ln]
    assert len(vertex) == 4 and all(ln.startswith("proved") for ln in vertex), vertex
    data = json.loads(path.read_text())
    for f in data["sampling"]["modes"]:
        f["c0_p"] *= 1.01
    bad = tmp_path / "raised.json"
    bad.write_text(json.dumps(data))
    res = CliRunner().invoke(app, ["verify", str(bad), str(FAMILY)])
    assert res.exit_code == 1 and "failed" in res.output, res.output


@pytest.mark.parametrize(("old", "new", "path"), [
    ('C: [[1.0, 0.0]]}', 'C: [["b", 0.0]]}', "modes[0].plant.C"),
    ("L: [[3.5], [-3.0]]", 'L: [["3.5*b"], [-3.0]]', "modes[0].observer.L"),
    ("K: [[-1.5, 2.5]]", 'K: [["-1.5*b", 2.5]]', "modes[0].controller.K"),
])
def test_what_the_box_does_not_cover_is_refused_with_its_path(tmp_path: Path, old: str, new: str,
                                                              path: str) -> None:
    text = FAMILY.read_text()
    assert old in text
    spec = tmp_path / "bad.yaml"
    spec.write_text(text.replace(old, new, 1))
    with pytest.raises(SpecError) as exc:
        load_spec(spec)
    assert exc.value.path == path and "only the plant's A and B" in exc.value.message
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare"])
    assert res.exit_code == 2 and path in res.output, res.output
    # the refusal says "or sweep": the sweep analyses each value at fixed numbers, so it runs
    res = CliRunner().invoke(app, ["sweep", str(spec), "--param", "b=0.9,1.1", "-o", str(tmp_path / "sw"),
                                   "--points", "500"])
    assert res.exit_code == 0 and "2 certified" in res.output, res.output


def test_a_ranged_mode_with_an_expression_in_place_of_a_matrix_is_refused(tmp_path: Path) -> None:
    """A review's reproducer: with the controller written as an expression (u = -K z as ``controller.k``) the mode
    was built from its expressions at the nominal b, and a box reaching b = 0 (no input: the open loop of mode 1 is
    unstable) came out ROBUST and verified. Such a mode must be refused, in analyze and in verify."""
    text = FAMILY.read_text().replace("range: [0.8, 1.2]", "range: [-0.3, 1.2]")
    text = text.replace("controller: {K: [[-1.5, 2.5]]}", 'controller: {k: ["1.5*z1 - 2.5*z2"]}')
    assert 'k: ["1.5*z1 - 2.5*z2"]' in text
    spec = tmp_path / "mixed.yaml"
    spec.write_text(text)
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare", "-o", str(tmp_path / "out"),
                                   "--format", "json"])
    assert res.exit_code == 2 and "modes[0]" in res.output and "written in matrices" in res.output, res.output
    # the same mode at fixed values is an ordinary nonlinear-path mode, and certifies at b = 1
    fixed = tmp_path / "fixed.yaml"
    fixed.write_text(text.replace("b: {value: 1.0, range: [-0.3, 1.2]}", "b: {value: 1.0}"))
    assert run_analysis(load_spec(fixed), OPTS).certificate.verdict == "certified"


def test_a_region_and_the_front_over_the_box_are_refused(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["analyze", str(FAMILY), "--no-compare", "--front"])
    assert res.exit_code == 2 and "--front" in res.output and "parameter box" in res.output, res.output
    spec = tmp_path / "region.yaml"
    spec.write_text(FAMILY.read_text() + "region: {box: {x1: [-1, 1]}}\n")
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare"])
    assert res.exit_code == 2 and "region" in res.output and "parameter box" in res.output, res.output


def test_the_fixed_rate_rule_covers_the_box(tmp_path: Path) -> None:
    """With the comparisons a family gets a fixed-rate rule: its clock-dependent V makes every condition affine in
    the flow matrix (docs/petc.md §2), so it is certified at the members' flow matrices (one per vertex pair, not
    the product of the sets). Checked: the rule's modes are the members', certgen verify re-checks the rule at them,
    and the verifier on the loop at each corner and at random b alone (no box) re-checks the same rule there; the
    rule to implement is that periodic rule, with its guaranteed minimum inter-event time h."""
    from certgen.bounds.petc import petc_modes

    loaded = load_spec(FAMILY)
    model = build_model(loaded.spec, loaded.family)
    modes = petc_modes(model)
    assert not isinstance(modes, str) and [len(m.flow_vertices()) for m in modes] == [2, 2]
    cert = run_analysis(loaded, Options(points=500)).certificate
    assert cert.verdict == "certified" and cert.sampling is not None and cert.sampling.rules
    rule = cert.sampling.rules[0]
    assert rule.kind == "periodic" and rule.min_inter_event == rule.h and rule.tau_a_bound > 0
    dr = cert.sampling.default_rule
    assert dr is not None and dr.kind == "periodic" and dr.period == rule.h
    assert cert.sampling.mdt is not None and cert.sampling.mdt.T > 0
    path = tmp_path / "cert.json"
    path.write_text(cert.to_json())
    res = CliRunner().invoke(app, ["verify", str(path), str(FAMILY)])
    assert res.exit_code == 0 and "VERIFIED" in res.output, res.output
    assert sum(f"rule h = {rule.h:g}" in ln and ln.startswith("passed") for ln in res.output.splitlines()) >= 3
    rng = np.random.default_rng(11)
    for b in (*BOX, *(float(v) for v in rng.uniform(*BOX, 4))):
        at = load_spec_at(FAMILY, {"b": b})
        v = verify_certificate(cert, at, build_model(at.spec))
        bad = [c.line() for c in v.failed if not c.name.startswith("stored Q_")]
        assert not bad, (b, bad)
        assert any(c.name.startswith("fixed-rate rule: ADT bound") and c.status == "passed" for c in v.claims), b
    # a rule of the user's choice over the box, checked the same way
    res = CliRunner().invoke(app, ["analyze", str(FAMILY), "--no-compare", "--rule", "periodic", "--period", "0.1",
                                   "--points", "500"])
    assert res.exit_code == 0 and "h = 0.1 s" in res.output, res.output


def test_simulate_runs_the_nominal_member_or_the_one_named() -> None:
    from certgen.pipeline.api import Result

    res = Result.of(run_analysis(load_spec(FAMILY), OPTS)).simulate(t_final=5.0)
    assert res.stats["parameters"] == {"b": 1.0}
    from certgen.simulate.output import summary_text

    assert "one member of the family: b = 1 (" in summary_text(res)
    member = Result.of(run_analysis(load_spec(FAMILY), OPTS)).simulate(at={"b": 0.8}, t_final=5.0)
    assert member.stats["parameters"] == {"b": 0.8} and member.events != res.events
    # another member, with the same certificate; outside the box the certificate says nothing
    out = CliRunner().invoke(app, ["simulate", str(FAMILY), "--at", "b=1.2", "--t-final", "5", "--points", "500"])
    assert out.exit_code == 0 and "one member of the family: b = 1.2 (" in out.output, out.output
    out = CliRunner().invoke(app, ["simulate", str(FAMILY), "--at", "b=1.3", "--t-final", "5", "--points", "500"])
    assert out.exit_code == 2 and "outside its range [0.8, 1.2]" in out.output, out.output
    out = CliRunner().invoke(app, ["simulate", str(SPECS / "zhang_tanwani_2019_linear.yaml"), "--at", "b=1",
                                   "--t-final", "5", "--points", "500"])
    assert out.exit_code == 2 and "declares no parameter box" in out.output, out.output


def test_robust_bound_against_the_sweep(robust) -> None:
    """The issue's price: the robust bound against the per-value certificates of a sweep over the box (each at
    fixed b, the same design procedure): robust / worst <= 1.5, and the robust bound is no smaller than the worst
    (a claim for every b cannot beat the hardest one by the same procedure)."""
    from certgen.pipeline.sweep import Axis, run_sweep

    sweep = run_sweep(FAMILY, [Axis("b", tuple(np.linspace(*BOX, 5)))], None, points=500)
    bounds = [r.tau_a_bound for r in sweep.rows]
    assert all(r.outcome == "certified" for r in sweep.rows) and all(v is not None for v in bounds)
    worst = max(v for v in bounds if v is not None)
    ratio = robust["tau_a_bound"] / worst
    assert 1.0 <= ratio <= 1.5, (robust["tau_a_bound"], bounds)
