"""Regional certificates (issue 5): a declared box, an invariant sublevel set inside it, and every output
saying that the certificate is regional.

Independent evidence, never certgen's own evaluation:

* containment: points on the boundary of {z'M_p z = c*} (numpy, from the certificate's matrices) lie in
  the box, and the level is tight (the extreme point along the limiting coordinate touches the box
  within 1e-6 relative);
* invariance: the true nonlinear cascade, written out by hand in numpy, integrated by scipy with
  switching at the certified dwell, a disturbance at its declared bound and initial states on the
  boundary of the certified initial set, stays in {V_sigma <= c*} and in the box (tolerance 1e-9
  relative, the integrator's rtol is 1e-10);
* the enclosures over the region contain central finite differences of the true Jacobian at random
  points of the box (1e-6 absolute, as in tests/test_nonlinear.py);
* the exact containment proof rejects a level 1% too large.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.cli.app import app
from certgen.pipeline import Options, analyze
from tests.helpers import SPECS, vp_matrix

OPTS = Options(points=2000, rules=False)  # the fixed-rate rule search is tested in test_petc.py
CASCADE = SPECS / "cascade_regional.yaml"
SAMPLED = SPECS / "sampled_regional.yaml"


def _load(path: Path) -> Any:
    return YAML(typ="safe").load(path.read_text())


def _write(tmp_path: Path, data: Any, name: str = "spec.yaml") -> Path:
    out = tmp_path / name
    y = YAML()
    with out.open("w") as fh:
        y.dump(data, fh)
    return out


@pytest.fixture(scope="module")
def cascade_cert() -> Certificate:
    return analyze(CASCADE, OPTS)


@pytest.fixture(scope="module")
def sampled_cert() -> Certificate:
    return analyze(SAMPLED, Options(points=2000, compare=False))


def _M(cert: Certificate, i: int) -> np.ndarray:
    return vp_matrix(cert, i)


def _radius(box: dict[str, list[float]], name: str) -> float:
    lo, hi = box.get(name, [-math.inf, math.inf])
    return min(-lo, hi)


# --- the cascade kind -----------------------------------------------------------------------------


def test_cascade_regional_is_certified_and_labelled(cascade_cert: Certificate) -> None:
    c = cascade_cert
    assert c.verdict == "certified", c.reasons
    assert c.regional is True and c.region is not None
    assert c.region.statement.startswith("REGIONAL certificate")
    assert c.region.initial_level < c.region.level
    # the level the claim uses is c* / max(chi, 1)^N0 for the initial states
    assert c.region.initial_level == pytest.approx(c.region.level / max(c.chi_bar or 1.0, 1.0) ** c.N0, rel=1e-12)
    exact = [ch for ch in c.checks if ch.name.startswith("region:")]
    assert exact and all(ch.status == "proved" for ch in exact)
    # the bound of the regional claim is never below the global formula ln(chi)/a
    assert c.tau_a_bound is not None and c.a is not None and c.chi_bar is not None
    assert c.tau_a_bound >= math.log(max(c.chi_bar, 1.0)) / c.a * (1 - 1e-12)


def test_sublevel_set_lies_in_the_box_and_the_level_is_tight(cascade_cert: Certificate) -> None:
    c = cascade_cert
    assert c.region is not None
    names = ["x1", "x2", "e1"]
    rng = np.random.default_rng(5)
    tight = []
    for i in range(len(c.modes)):
        M = _M(c, i)
        Lc = np.linalg.cholesky(np.linalg.inv(M))
        u = rng.standard_normal((20_000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        pts = math.sqrt(c.region.level) * u @ Lc.T  # on {z'Mz = c*}
        for j, name in enumerate(names):
            assert np.abs(pts[:, j]).max() <= _radius(c.region.box, name) * (1 + 1e-9)
        # the extreme point along each coordinate: sqrt(c* (M^-1)_jj); c* is the largest level with all inside
        ext = [math.sqrt(c.region.level * np.linalg.inv(M)[j, j]) / _radius(c.region.box, name)
               for j, name in enumerate(names)]
        tight.append(max(ext))
    assert max(tight) == pytest.approx(1.0, rel=1e-6)


def _cascade_fields() -> dict[str, Any]:
    """The spec's vector fields, written out by hand (not through certgen's parser)."""

    def softening(z: np.ndarray, d: float) -> np.ndarray:
        x1, x2, e1 = z
        return np.array([x2, -x1 + 0.3 * x1**3 - x2 + e1, -2 * e1 + 0.5 * e1**3 + d])

    def hardening(z: np.ndarray, d: float) -> np.ndarray:
        x1, x2, e1 = z
        return np.array([-x1 - x1**3 + x2, -2 * x2 + e1, -e1 + 0.5 * abs(d)])

    return {"softening": softening, "hardening": hardening}


def test_solutions_from_the_initial_set_stay_in_the_region(cascade_cert: Certificate) -> None:
    from scipy.integrate import solve_ivp

    c = cascade_cert
    assert c.region is not None and c.tau_a_bound is not None
    fields = _cascade_fields()
    names = [m.name for m in c.modes]
    Ms = {m.name: _M(c, i) for i, m in enumerate(c.modes)}
    dwell = max(2 * c.tau_a_bound, 0.05)  # periodic switching with period >= tau_a has ADT tau_a (N0 = 1)
    dmax = c.region.disturbance
    rng = np.random.default_rng(11)
    worst_ratio, worst_box = 0.0, 0.0
    for trial in range(6):
        first = names[trial % 2]
        M0 = Ms[first]
        u = rng.standard_normal(3)
        z = u / math.sqrt(u @ M0 @ u) * math.sqrt(c.region.initial_level * (1 - 1e-9))
        t, k = 0.0, trial % 2
        omega = 1.0 + trial
        while t < 4.0:
            mode = names[k % 2]

            def rhs(s: float, v: np.ndarray, mode: str = mode, omega: float = omega) -> np.ndarray:
                return fields[mode](v, dmax * math.sin(omega * s))

            sol = solve_ivp(rhs, (t, t + dwell), z, rtol=1e-10, atol=1e-13, dense_output=True)
            assert sol.success
            ts = np.linspace(t, t + dwell, 50)
            path = sol.sol(ts).T
            V = np.einsum("ij,jk,ik->i", path, Ms[mode], path)
            worst_ratio = max(worst_ratio, float(V.max()) / c.region.level)
            for j, name in enumerate(["x1", "x2", "e1"]):
                worst_box = max(worst_box, float(np.abs(path[:, j]).max()) / _radius(c.region.box, name))
            z, t, k = sol.y[:, -1], t + dwell, k + 1
    assert worst_ratio <= 1 + 1e-9
    assert worst_box <= 1 + 1e-9


def test_enclosures_over_the_region_contain_the_true_jacobian() -> None:
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    model = build_model(load_spec(CASCADE).spec)
    fields = _cascade_fields()
    rng = np.random.default_rng(2)
    h = 1e-6
    for mode in model.modes:
        A = np.stack(mode.vertices("A"))
        lo, hi = A.min(axis=0), A.max(axis=0)
        for _ in range(2000):
            x = rng.uniform([-1, -1], [1, 1])
            J = np.empty((2, 2))
            for j in range(2):
                dx = np.zeros(3)
                dx[j] = h
                z = np.array([x[0], x[1], 0.0])
                J[:, j] = (fields[mode.name](z + dx, 0.0)[:2] - fields[mode.name](z - dx, 0.0)[:2]) / (2 * h)
            assert np.all(J >= lo - 1e-6) and np.all(J <= hi + 1e-6), (mode.name, x, J, lo, hi)


def test_exact_containment_rejects_a_level_one_percent_too_large(cascade_cert: Certificate) -> None:
    from certgen.bounds.regional import containment_checks
    from certgen.model.region import Region

    c = cascade_cert
    assert c.region is not None
    region = Region({k: (v[0], v[1]) for k, v in c.region.box.items()})
    i = [m.name for m in c.modes].index(c.region.limiting_mode)
    ok = containment_checks("m", _M(c, i), ["x1", "x2", "e1"], region, c.region.level)
    bad = containment_checks("m", _M(c, i), ["x1", "x2", "e1"], region, c.region.level * 1.01)
    assert all(ch.status == "proved" for ch in ok)  # type: ignore[attr-defined]
    assert any(ch.status == "failed" for ch in bad)  # type: ignore[attr-defined]


def test_grid_points_of_a_regional_spec_stay_in_the_region() -> None:
    from certgen.check.cascade import cascade_points
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    model = build_model(load_spec(CASCADE).spec)
    pts = cascade_points(model, ["x1", "x2", "e1", "d1"], 5000, 0)
    assert np.abs(pts[:, :2]).max() <= 1.0 and np.abs(pts[:, 2]).max() <= 0.5
    assert np.abs(pts[:, 3]).max() <= 0.0002
    # the box boundary is reached (large spheres are pulled onto it), not just the interior
    assert np.isclose(np.abs(pts[:, 0]).max(), 1.0)


def test_a_disturbance_beyond_the_limit_exits_1_with_the_numbers(tmp_path: Path,
                                                                  cascade_cert: Certificate) -> None:
    assert cascade_cert.region is not None
    data = _load(CASCADE)
    data["region"]["disturbance"] = 1.0
    res = CliRunner().invoke(app, ["analyze", str(_write(tmp_path, data)), "--points", "1000", "-o",
                                   str(tmp_path / "out")])
    assert res.exit_code == 1, res.output
    assert "too large for the region" in res.output and "tolerates" in res.output


def test_without_the_region_the_cubic_terms_are_rejected(tmp_path: Path) -> None:
    data = _load(CASCADE)
    del data["region"]
    res = CliRunner().invoke(app, ["analyze", str(_write(tmp_path, data)), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "modes[0].f_c[1]" in res.output and "region" in res.output
    assert "Traceback" not in res.output


def test_an_unbounded_variable_in_the_region_is_named(tmp_path: Path) -> None:
    data = _load(CASCADE)
    del data["region"]["box"]["x1"]
    res = CliRunner().invoke(app, ["analyze", str(_write(tmp_path, data)), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "x1" in res.output and "region.box" in res.output


@pytest.mark.parametrize("box, path", [({"x9": [-1, 1]}, "region.box.x9"), ({"x1": [0, 1]}, "region.box.x1"),
                                       ({"x1": [-1, -0.5]}, "region.box.x1")])
def test_bad_regions_exit_2_with_their_path(tmp_path: Path, box: dict[str, list[float]], path: str) -> None:
    data = _load(CASCADE)
    data["region"]["box"].update(box)
    res = CliRunner().invoke(app, ["analyze", str(_write(tmp_path, data)), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert path in res.output and "Traceback" not in res.output


def test_every_output_says_regional(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["analyze", str(CASCADE), "--points", "1000", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "REGIONAL" in res.output
    cert = json.loads((out / "cascade_regional.json").read_text())
    assert cert["regional"] is True and cert["region"]["level"] > 0
    for ext in ("md", "tex"):
        text = (out / f"cascade_regional.{ext}").read_text()
        assert "Regional certificate" in text and "REGIONAL certificate" in text
    val = CliRunner().invoke(app, ["validate", str(CASCADE), "--points", "1000"])
    assert val.exit_code == 0 and "REGIONAL" in val.output


def test_a_global_baseline_that_became_regional_is_a_regression(tmp_path: Path,
                                                                cascade_cert: Certificate) -> None:
    from certgen.cli.validate import compare_baseline

    base = tmp_path / "base"
    base.mkdir()
    stored = json.loads(cascade_cert.to_json())
    stored["regional"] = False
    (base / "cascade_regional.json").write_text(json.dumps(stored))
    verdict = compare_baseline(cascade_cert, base, 0.0)
    assert verdict.code == 1 and "regional" in verdict.message


# --- the sampled kind -----------------------------------------------------------------------------


def test_sampled_regional_covers_filters_and_sampling_errors(sampled_cert: Certificate) -> None:
    c = sampled_cert
    assert c.verdict == "certified", c.reasons
    assert c.regional and c.region is not None and c.sampling is not None
    box = c.region.box
    for i, sm in enumerate(c.sampling.modes):
        # on {V + eta_o + eta_c <= c*} and the flow set: |d_y| <= mu_o sqrt(c*), |d_z| <= mu_c sqrt(c*)
        assert sm.mu_o * math.sqrt(c.region.level) <= _radius(box, "dy1")
        for name in ("dz1", "dz2"):
            assert sm.mu_c * math.sqrt(c.region.level) <= _radius(box, name)
        Minv = np.linalg.inv(_M(c, i))
        for j, name in enumerate(["x1", "x2", "e1", "e2"]):
            assert math.sqrt(c.region.level * Minv[j, j]) <= _radius(box, name) * (1 + 1e-12)
    names = {ch.name for ch in c.checks if ch.name.startswith("region:")}
    assert any("dy1" in n for n in names) and any("dz2" in n for n in names)
    assert "eta_o(0)" in c.region.statement


def test_sampled_flow_points_stay_in_the_region_and_in_the_flow_set() -> None:
    from certgen.check.sampled import flow_points
    from certgen.model.core import build_model
    from certgen.model.region import Region, box_points
    from certgen.pipeline.sampled import FilterGains
    from certgen.spec.load import load_spec

    model = build_model(load_spec(SAMPLED).spec)
    assert isinstance(model.region, Region)
    sm = model.sampled[0]
    f = FilterGains(sm.name, 1.0, 0.1, 1.0, 0.3, 1.0, 0.1, 1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0, "test")
    coords = model.coords + ["sqrt_eta_o", "sqrt_eta_c"]
    pts = box_points(flow_points(sm, f, 4000, 0), coords, model.region)
    for j, name in enumerate(coords[:-2]):
        lo, hi = model.region.box[name]
        assert pts[:, j].min() >= lo and pts[:, j].max() <= hi
    dy, dz = pts[:, 4:5], pts[:, 5:7]
    so, sc = pts[:, 7], pts[:, 8]
    assert np.all(np.linalg.norm(dy, axis=1) <= 0.3 * so * (1 + 1e-12))
    assert np.all(np.linalg.norm(dz, axis=1) <= 0.2 * sc * (1 + 1e-12))


def test_falsification_stays_in_the_region_and_finds_a_false_claim() -> None:
    """A decay rate ten times too large for the softening mode's error: the claim fails inside the box, and
    IPOPT's witness is inside the box and really violates the claim (numpy on the hand-written field)."""
    from certgen.check.cascade import cascade_points, falsify_in_region
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    model = build_model(load_spec(CASCADE).spec)

    def margin(v: Any) -> Any:
        e, d = v[0], v[1]
        edot = -2 * e + 0.5 * e**3 + d
        return -20.0 * e**2 + 1.0 * d**2 - 2 * e * edot  # V_o = e^2, a_o = 20 (true rate is < 4)

    coords = ["e1", "d1"]
    pts = cascade_points(model, coords, 2000, 0, kinks=True)
    chk = falsify_in_region(model, "false claim", "softening", margin, coords, pts)
    assert chk.status == "failed" and chk.witness is not None
    e, d = chk.witness["e1"], chk.witness["d1"]
    assert abs(e) <= 0.5 and abs(d) <= 0.0002 * (1 + 1e-12)
    edot = -2 * e + 0.5 * e**3 + d
    assert -20.0 * e**2 + d**2 - 2 * e * edot < 0


def test_default_simulation_of_a_regional_spec_starts_inside_and_stays_in_the_box(
        cascade_cert: Certificate) -> None:
    """Without --x0 the default start is scaled into the initial set (V = level/2), so the default run is
    covered; along it V_sigma <= c* and the box hold (1e-9 relative), checked from the trajectory columns."""
    from certgen.simulate.engine import SimOptions, simulate
    from certgen.spec.load import load_spec

    c = cascade_cert
    assert c.region is not None
    res = simulate(load_spec(CASCADE), c, SimOptions(t_final=5.0))
    assert res.covered, res.coverage
    cols = list(res.columns)
    V = res.data[:, cols.index("V")]
    assert V[0] == pytest.approx(c.region.initial_level / 2, rel=1e-9)
    assert V.max() <= c.region.level * (1 + 1e-9)
    for name in ("x1", "x2", "e1"):
        assert np.abs(res.data[:, cols.index(name)]).max() <= _radius(c.region.box, name) * (1 + 1e-9)
