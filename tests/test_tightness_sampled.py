"""Issue 8 for sampled-data specs: the default is the tightest certified Theorem-2 bound with a usable rule.

The default objective (``min-bound``) certifies the flow-set decrease as one LMI per mode with the relative
event thresholds theta_o = mu_o^2 rho_o / beta_o and theta_c = mu_c^2 rho_c / (4 beta_c) floored at those
of the D1-D3 (max-decay) design. Everything below is recomputed from the certificates' JSON with numpy:
linear modes from the spec matrices (read with ruamel, not certgen's loader), the nonlinear mode of the
paper's example from the vertex matrices of its Jacobian enclosure (certgen.model.core; the enclosure itself
is tested in test_nonlinear.py).

Tolerances: the certified rate is a generalised eigenvalue backed off by a relative 1e-6, so the flow-set
form N_0 - r S keeps a margin of about 1e-6 r lambda_min(S); the recomputation is asked for
lambda_min >= -1e-12 ||N|| (float rounding only) and must fail when r is raised by a relative 1e-3.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from ruamel.yaml import YAML

from certgen.design.min_bound_sampled import direct_bound, rescale_gains, threshold_ratios
from certgen.model.core import build_model
from certgen.pipeline import Options, analyze
from certgen.pipeline.options import FRONT_ONLY
from certgen.spec.load import load_spec
from tests.helpers import SPECS

OPTS = Options(points=2000, rules=False)  # the fixed-rate rule search is tested in test_petc.py


def _load(path: Path) -> dict[str, Any]:
    return YAML(typ="safe").load(path.read_text(encoding="utf-8"))


# switching loops only: a one-mode spec (tabuada_observer) has no bound to minimise (tests/test_periodic_baseline.py)
SAMPLED = [p for p in sorted(SPECS.glob("*.yaml")) if _load(p).get("kind") == "sampled-output-feedback"
           and len(_load(p)["modes"]) > 1]
LINEAR = [p for p in SAMPLED if all("A" in m["plant"] for m in _load(p)["modes"])]


@pytest.fixture(scope="module")
def certs() -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """(default certificate, max-decay certificate) per shipped sampled spec, as their JSON."""
    out = {}
    for p in SAMPLED:
        default = json.loads(analyze(p, OPTS).to_json())
        d13 = json.loads(analyze(p, Options(points=2000, objective="max-decay", compare=False)).to_json())
        out[p.stem] = (default, d13)
    return out


def _theta(sm: dict[str, Any]) -> tuple[float, float]:
    # written out here rather than through certgen.design.min_bound_sampled.threshold_ratios: it is the definition
    return sm["mu_o"] ** 2 * sm["rho_o"] / sm["beta_o"], sm["mu_c"] ** 2 * sm["rho_c"] / (4 * sm["beta_c"])


def _vertex_maps(path: Path, i: int) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                                               np.ndarray]:
    """[(A_cl, B_x, F, G)] with x' = A_cl x + B_x (e + d_z), e' = F e + G d_y, and Y with |y|^2 <= x'Y x: C'C
    exactly for a linear mode, h^2 I for a nonlinear one (|h(x)| <= h |x|, the enclosure's gain)."""
    data = _load(path)
    m = data["modes"][i]
    if "A" in m["plant"]:
        ranged = {n: e["range"] for n, e in (data.get("parameters") or {}).items() if "range" in e}
        if ranged:
            # a family: the true loop at every corner of its box (the spec's expressions evaluated there by the
            # spec stage; everything after is recomputed here)
            from itertools import product

            from certgen.spec.load import load_spec_at

            out = []
            for corner in product(*ranged.values()):
                sm = load_spec_at(path, dict(zip(ranged, corner, strict=True))).spec.modes[i]
                A, B, C = (np.array(getattr(sm.plant, k), dtype=float) for k in "ABC")
                L, K = np.array(sm.observer.L, dtype=float), np.array(sm.controller.K, dtype=float)
                out.append((A - B @ K, -B @ K, A - L @ C, L))
            return out, C.T @ C
        A, B, C = (np.array(m["plant"][k], dtype=float) for k in "ABC")
        L, K = np.array(m["observer"]["L"], dtype=float), np.array(m["controller"]["K"], dtype=float)
        return [(A - B @ K, -B @ K, A - L @ C, L)], C.T @ C
    c = build_model(load_spec(path).spec).sampled[i]
    verts = [(A, B, F, G) for A in c.cascade.vertices("A") for B in c.cascade.vertices("B")
             for F in c.cascade.vertices("F") for G in c.cascade.vertices("G")]
    return verts, c.h_gain**2 * np.eye(verts[0][0].shape[0])


def _flow_forms(verts: list[tuple[np.ndarray, ...]], Y: np.ndarray, M: np.ndarray,
                sm: dict[str, Any]) -> tuple[list[np.ndarray], np.ndarray]:
    """N_0 per vertex and S in v = (x, e, d_y, d_z), eta at its flow-set minimum |d|^2 / mu^2 (docs §5, §8):
    -d/dt S = N_0 and the flow-set claim is N_0 - r S >= 0."""
    A0, _, _, G0 = verts[0]
    n, ny = A0.shape[0], G0.shape[1]
    eye = np.eye(3 * n + ny)
    X, E, Dy, Dz = eye[:n], eye[n : 2 * n], eye[2 * n : 2 * n + ny], eye[2 * n + ny :]
    XE, Z = np.vstack([X, E]), X + E
    eo, ec = Dy.T @ Dy / sm["mu_o"] ** 2, Dz.T @ Dz / sm["mu_c"] ** 2
    S = XE.T @ M @ XE + eo + ec
    out = []
    for Acl, Bx, F, G in verts:
        XEdot = np.vstack([Acl @ X + Bx @ (E + Dz), F @ E + G @ Dy])
        vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE
        eo_dot = -sm["beta_o"] * eo + sm["rho_o"] * (X.T @ Y @ X) + sm["gamma_o"] * (Dy.T @ Dy)
        ec_dot = -sm["beta_c"] * ec + sm["rho_c"] * (Z.T @ Z) / 4 + sm["gamma_c"] * (Dz.T @ Dz)
        N0 = -(vdot + eo_dot + ec_dot)
        out.append(0.5 * (N0 + N0.T))
    return out, 0.5 * (S + S.T)


def _blockdiag(mc: dict[str, Any]) -> np.ndarray:
    return sla.block_diag(np.array(mc["P_c"]), mc["weight"] * np.array(mc["P_o"]))


@pytest.mark.parametrize("spec", [p.stem for p in SAMPLED])
def test_default_bound_is_never_worse_than_max_decay(certs, spec):
    d, d13 = certs[spec]
    assert d["verdict"] == "certified", d["reasons"]
    assert d13["verdict"] == "certified", d13["reasons"]
    assert d["tau_a_bound"] <= d13["tau_a_bound"] * (1 + 1e-12)
    # and the smallest of the certificate-eligible entries (the no-floor and direct ones are comparisons)
    eligible = [b["tau_a_bound"] for b in d["bounds"] if b["tau_a_bound"] is not None
                and b["objective"] in ("lyapunov", "max-decay", "min-bound") and not b["construction"].startswith(
                    "direct")]
    assert d["tau_a_bound"] == min(eligible)
    md = [b for b in d["bounds"] if b["objective"] == "max-decay"]
    assert md and md[0]["tau_a_bound"] == d13["tau_a_bound"]


@pytest.mark.parametrize("spec", [p.stem for p in SAMPLED])
def test_the_threshold_floor_holds_on_the_final_numbers(certs, spec):
    d, d13 = certs[spec]
    assert d["objective"] == "min-bound"  # on every shipped spec the floored LMI beats D1-D3
    floors = {sm["name"]: _theta(sm) for sm in d13["sampling"]["modes"]}
    for sm in d["sampling"]["modes"]:
        th, th_star = _theta(sm), floors[sm["name"]]
        assert th[0] >= th_star[0] and th[1] >= th_star[1], (sm["name"], th, th_star)


@pytest.mark.parametrize("spec", [p.stem for p in SAMPLED])
def test_verified_rate_satisfies_the_flow_set_inequality(certs, spec):
    d, _ = certs[spec]
    path = SPECS / f"{spec}.yaml"
    s = d["sampling"]
    r = s["lambda"] * s["c0"]
    assert r > 0
    raised_fails = False
    for i, (mc, sm) in enumerate(zip(d["modes"], s["modes"], strict=True)):
        assert sm["beta_o"] >= r and sm["beta_c"] >= r  # the eta = |d|^2 / mu^2 reduction needs beta >= r
        verts, Y = _vertex_maps(path, i)
        N0s, S = _flow_forms(verts, Y, _blockdiag(mc), sm)
        assert np.linalg.eigvalsh(S)[0] > 0
        for N0 in N0s:
            N = N0 - r * S
            assert np.linalg.eigvalsh(N)[0] >= -1e-12 * np.linalg.norm(N, 2), mc["name"]
            raised_fails |= bool(np.linalg.eigvalsh(N0 - 1.001 * r * S)[0] < 0)
        # the mode's own rate is the smallest generalised eigenvalue, backed off by 1e-6
        r_p = min(float(sla.eigh(N0, S, eigvals_only=True)[0]) for N0 in N0s)
        assert s["lambda"] * sm["c0_p"] == pytest.approx(r_p * (1 - 1e-6), rel=1e-7)
    assert raised_fails  # the recomputation is tight: 0.1 % more rate breaks it somewhere


@pytest.mark.parametrize("spec", [p.stem for p in SAMPLED])
def test_bound_is_ln_chi_over_the_rate_with_the_exact_chi(certs, spec):
    d, _ = certs[spec]
    Ms = [_blockdiag(mc) for mc in d["modes"]]
    chi = max(float(sla.eigh(Mq, Mp, eigvals_only=True)[-1]) for Mp in Ms for Mq in Ms if Mp is not Mq)
    r = d["sampling"]["lambda"] * d["sampling"]["c0"]
    # chi carries a relative 1e-9 round-up (bounds.exact_chi): an absolute 1e-9 in ln(chi), which matters
    # when chi is within 1e-4 of 1 (a nearly common S); the bound is rounded up, never down
    assert d["tau_a_bound"] == pytest.approx(math.log(chi) / r, rel=1e-6, abs=2e-9 / r)
    assert d["tau_a_bound"] >= math.log(chi) / r * (1 - 1e-12)


@pytest.mark.parametrize("spec", [p.stem for p in SAMPLED])
def test_periodic_lower_bound_never_exceeds_the_certified_bound(certs, spec):
    d, d13 = certs[spec]
    lower = d["tau_a_periodic_lower"]
    if lower is not None:
        assert 0 < lower <= d["tau_a_bound"]
    if spec.startswith("zhang_tanwani"):
        assert lower is not None  # the paper's loops have an unstable periodic signal (near 1.4 s)


@pytest.mark.parametrize("spec", [p.stem for p in LINEAR])
def test_direct_bound_is_verified_independently(certs, spec):
    """The direct comparison (one full quadratic form on (x, e) per mode, listed with ``full``): its rate satisfies
    the same flow-set inequality, its chi is exact, and its bound is ln(chi) / r."""
    _, d13 = certs[spec]
    path = SPECS / f"{spec}.yaml"
    floors = tuple(_theta(sm) for sm in d13["sampling"]["modes"])
    loaded = load_spec(path)
    val, des = direct_bound(build_model(loaded.spec, loaded.family), floors)
    rates = []
    for i, (M, g) in enumerate(zip(des.M, des.gains, strict=True)):
        assert np.any(M[:2, 2:])  # a genuinely full form, not blkdiag(P_c, W)
        assert _theta(g)[0] >= floors[i][0] and _theta(g)[1] >= floors[i][1]
        verts, Y = _vertex_maps(path, i)
        N0s, S = _flow_forms(verts, Y, M, g)
        rates.append(min(float(sla.eigh(N0, S, eigvals_only=True)[0]) for N0 in N0s))
    r = min(des.rates)
    assert r <= min(rates) and r == pytest.approx(min(rates) * (1 - 1e-6), rel=1e-7)
    chi = max(float(sla.eigh(Mq, Mp, eigvals_only=True)[-1]) for Mp in des.M for Mq in des.M if Mp is not Mq)
    assert val == pytest.approx(math.log(chi) / r, rel=1e-6, abs=2e-9 / r)
    assert val >= math.log(chi) / r * (1 - 1e-12)


def test_rescale_keeps_the_flow_set_form_and_theta_follows_its_closed_form():
    """beta -> t with mu^2 = (t - r) / (beta - r) keeps K = (beta - r) / mu^2 (so N), and
    theta(t) = (rho / K)(1 - r / t) < rho / beta: the rescale lowers theta; with a floor the target is raised
    just enough (docs/derivations.md §8)."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        r = float(rng.uniform(0.1, 2))
        beta = r * float(10 ** rng.uniform(0.5, 5))
        rho = float(10 ** rng.uniform(-3, 3))
        t = float(rng.uniform(1.1 * r, beta))
        g = {"beta_o": beta, "beta_c": beta, "rho_o": rho, "rho_c": rho, "gamma_o": 1.0, "gamma_c": 1.0}
        rescale_gains(g, r, t, None)
        K = beta - r
        for ch in ("o", "c"):
            assert g[f"beta_{ch}"] == t
            assert (g[f"beta_{ch}"] - r) / g[f"mu_{ch}"] ** 2 == pytest.approx(K, rel=1e-12)
        th = threshold_ratios(g)
        assert th[0] == pytest.approx(rho / K * (1 - r / t), rel=1e-12) and th[0] < rho / beta
        assert th[1] == pytest.approx(th[0] / 4, rel=1e-12)
        # a floor at the un-rescaled theta (what the brief's rho >= theta* beta alone gives): no rescale left
        floor = (0.999 * rho / beta, 0.999 * rho / (4 * beta))
        g2 = {"beta_o": beta, "beta_c": beta, "rho_o": rho, "rho_c": rho}
        rescale_gains(g2, r, t, floor)
        th2 = threshold_ratios(g2)
        assert th2[0] >= floor[0] and th2[1] >= floor[1]
        assert t <= g2["beta_o"] <= beta
        assert (g2["beta_o"] - r) / g2["mu_o"] ** 2 == pytest.approx(K, rel=1e-12)


def test_a_failed_search_falls_back_to_max_decay_and_says_so(monkeypatch):
    import certgen.design.min_bound_sampled as ts
    from certgen.errors import NumericalError

    def fail(*_args: object, **_kw: object) -> None:
        raise NumericalError("min-bound (sampled): no feasible (rate, chi) pair found")

    monkeypatch.setattr(ts, "design_sampled_min_bound", fail)
    path = SPECS / "sampled_double_integrator.yaml"
    c = json.loads(analyze(path, Options(points=1000, compare=False)).to_json())
    d13 = json.loads(analyze(path, Options(points=1000, objective="max-decay", compare=False)).to_json())
    assert c["verdict"] == "certified" and c["objective"] == "max-decay"
    assert "min-bound failed" in c["theorem"] and "no feasible" in c["theorem"]
    assert c["tau_a_bound"] == d13["tau_a_bound"] and c["sampling"]["modes"] == d13["sampling"]["modes"]


def test_threshold_floor_none_gives_the_smallest_bound_and_keeps_the_floored_one_beside_it(tmp_path: Path) -> None:
    """design.threshold_floor: none drops the floor constraints, so its bound can only be smaller (1e-9
    relative for the search); the floored design is then listed as a comparison, and the report of the
    certificate's relative thresholds shows they are finer than D1-D3's."""
    data = _load(SPECS / "zhang_tanwani_2019_linear.yaml")
    data["design"]["threshold_floor"] = "none"
    path = tmp_path / "nofloor.yaml"
    with path.open("w") as fh:
        YAML().dump(data, fh)
    free = analyze(path, OPTS)
    floored = analyze(SPECS / "zhang_tanwani_2019_linear.yaml", OPTS)
    assert free.verdict == "certified" and floored.verdict == "certified"
    assert free.objective == "min-bound" and "NO threshold floor" in free.theorem
    assert free.tau_a_bound is not None and floored.tau_a_bound is not None
    assert free.tau_a_bound <= floored.tau_a_bound * (1 + 1e-9)
    lmi = [b for b in free.bounds if b.objective.startswith("min-bound") and not b.construction.startswith("direct")]
    assert free.tau_a_bound <= min(b.tau_a_bound for b in lmi if b.tau_a_bound is not None) * (1 + 1e-9)
    assert any(b.construction.endswith("floored at the D1-D3 rule's") for b in free.bounds[1:])
    assert free.sampling is not None and floored.sampling is not None
    th_free = min(min(threshold_ratios(m.model_dump())) for m in free.sampling.modes)
    th_floor = min(min(threshold_ratios(m.model_dump())) for m in floored.sampling.modes)
    assert th_free < th_floor


def test_full_adds_only_the_designs_that_price_the_default(certs):
    """``full``: the design with no threshold floor and the two direct constructions (one full quadratic form on
    (x, e)) are listed, and nothing else moves; without it they are left out and ``skipped`` says so. The full
    form contains the block-diagonal one, so at the certificate's target its largest theta is at least the
    certificate's (up to the search's resolution, 1.5 % in theta)."""
    d = certs["zhang_tanwani_2019_linear"][0]
    f = json.loads(analyze(SPECS / "zhang_tanwani_2019_linear.yaml",
                           Options(points=2000, rules=False, full=True)).to_json())
    assert "--full" in d["skipped"][0] and f["skipped"] == [FRONT_ONLY] == d["skipped"][1:]
    extra = [b for b in f["bounds"] if b not in d["bounds"]]
    assert [b for b in f["bounds"] if b in d["bounds"]] == d["bounds"]
    assert sorted(b["objective"] for b in extra) == ["min-bound", "min-bound, largest thresholds",
                                                     "min-bound, no threshold floor"]
    assert all(b["status"] == "passed" and b["tau_a_bound"] is not None for b in extra)
    nofloor = next(b for b in extra if b["objective"] == "min-bound, no threshold floor")
    assert "min mu" in nofloor["detail"]
    wide = next(b for b in extra if b["objective"] == "min-bound, largest thresholds")
    assert wide["construction"].startswith("direct") and "not the paper's" in wide["construction"]
    assert wide["tau_a_bound"] <= d["sampling"]["thresholds"]["target"]
    theta = float(wide["detail"].split("theta = ")[1].split(" ")[0])
    assert theta >= 0.95 * d["sampling"]["thresholds"]["theta"]
    direct = next(b for b in extra if b["objective"] == "min-bound")
    assert direct["construction"].startswith("direct") and "not the paper's" in direct["construction"]
    floors = tuple(_theta(sm) for sm in certs["zhang_tanwani_2019_linear"][1]["sampling"]["modes"])
    path = SPECS / "zhang_tanwani_2019_linear.yaml"
    assert direct["tau_a_bound"] == direct_bound(build_model(load_spec(path).spec), floors)[0]  # the memo's
    for key in set(d) - {"bounds", "skipped"}:
        assert f[key] == d[key], key
