"""The default sampled design, ``design.threshold_floor: max`` (docs/derivations.md §8, "Communication against the
bound"): the largest uniform relative threshold whose certified bound stays within ``bound_factor`` x the smallest
bound (the same LMI with the D1-D3 floor), or below a proposed ``dwell.tau_a``.

Everything is read from the certificates' JSON and recomputed here: theta from the filter gains (written out), the
target from the smallest bound listed beside the default, the bound against both. The event rule's communication
is compared over the standard scenario (docs/petc.md §5) with the floored design's: the point of the default.
Tolerances: the target is compared with a relative 1e-12 (it is a product of two stored floats); the bisection
on theta has a resolution of about 1.5 %, so optimality is tested with a 30 % larger theta.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from ruamel.yaml import YAML

from certgen.design.min_bound_sampled import search_sampled_min_bound
from certgen.errors import NumericalError
from certgen.model.core import build_model
from certgen.pipeline import Options
from certgen.pipeline.api import run_analysis
from certgen.simulate.engine import event_scenario
from certgen.spec.load import load_data, load_spec
from certgen.spec.schema import BOUND_FACTOR
from tests.helpers import SPECS

LINEAR = SPECS / "zhang_tanwani_2019_linear.yaml"
OPTS = Options(points=2000, rules=False)  # the fixed-rate rules are tested in test_petc.py


def _doc(path: Path, **design: Any) -> dict[str, Any]:
    doc: dict[str, Any] = YAML(typ="safe").load(path.read_text(encoding="utf-8"))
    doc.setdefault("design", {}).update(design)
    return doc


def _json(doc: dict[str, Any], options: Options = OPTS) -> dict[str, Any]:
    return json.loads(run_analysis(load_data(doc), options).certificate.to_json())


def _theta(sm: dict[str, Any]) -> tuple[float, float]:
    # the definition (docs/derivations.md §8), not certgen's threshold_ratios
    return sm["mu_o"] ** 2 * sm["rho_o"] / sm["beta_o"], sm["mu_c"] ** 2 * sm["rho_c"] / (4 * sm["beta_c"])


@pytest.fixture(scope="module")
def pair() -> tuple[dict[str, Any], dict[str, Any]]:
    """(default certificate, the same spec with threshold_floor: d1-d3), both with the comparisons."""
    return _json(_doc(LINEAR)), _json(_doc(LINEAR, threshold_floor="d1-d3"))


def test_default_trades_at_most_the_stated_factor_of_the_smallest_bound(pair):
    d, floored = pair
    assert d["verdict"] == "certified", d["reasons"]
    th = d["sampling"]["thresholds"]
    assert th["floor"] == "max" and th["target_from"] == "bound_factor" and th["factor"] == BOUND_FACTOR
    smallest = th["smallest_bound"]
    # the smallest bound is the floored design's, and it is listed beside the default
    assert smallest == floored["tau_a_bound"]
    listed = [b["tau_a_bound"] for b in d["bounds"] if b["objective"] == "min-bound, D1-D3 floor"]
    assert listed == [smallest]
    assert th["target"] == pytest.approx(BOUND_FACTOR * smallest, rel=1e-12)
    assert smallest < d["tau_a_bound"] <= th["target"]
    # the bound is used: the search stops within a few per cent of the target, not at the smallest bound
    assert d["tau_a_bound"] >= 0.8 * th["target"]


def test_default_thresholds_are_uniform_and_far_above_the_floored_design(pair):
    d, floored = pair
    thetas = [v for sm in d["sampling"]["modes"] for v in _theta(sm)]
    base = [v for sm in floored["sampling"]["modes"] for v in _theta(sm)]
    assert min(thetas) == pytest.approx(d["sampling"]["thresholds"]["theta"], rel=1e-12)
    # one uniform floor max(theta, theta*): every channel of every mode sits at it (the LMI leaves no slack there)
    assert max(thetas) <= 1.01 * min(thetas)
    # never finer than the floored design on any channel, and the finest channel is 100x coarser
    assert all(t >= b for t, b in zip(thetas, base, strict=True))
    assert min(thetas) >= 100 * min(base)


def test_a_thirty_percent_larger_threshold_misses_the_target(pair):
    """Optimality of the bisection, checked through the other search: the smallest bound with every floor at
    1.3 theta is above the target (or no rate is feasible at all)."""
    d, _ = pair
    th = d["sampling"]["thresholds"]
    model = build_model(load_data(_doc(LINEAR)).spec)
    bigger = 1.3 * th["theta"]
    try:
        design = search_sampled_min_bound(model, tuple((bigger, bigger) for _ in model.sampled))
    except NumericalError:
        return
    from certgen.numeric import exact_chi

    chi = max(exact_chi(Mq, Mp) for Mp in design.M for Mq in design.M if Mp is not Mq)
    assert math.log(chi) / min(design.rates) > th["target"]


def test_the_event_rule_sends_far_less_than_the_floored_design(pair):
    """The standard scenario: both channels at least 5x less often (measured: about 36x output, 10x input on this
    spec; the paper's nonlinear example, 38x and 11x), and every run converges."""
    d, floored = pair
    c, f = d["sampling"]["communication"], floored["sampling"]["communication"]
    assert c["converged"] and f["converged"] and c["runs"] == f["runs"] == 8
    assert c["output_mean"] >= 5 * f["output_mean"] and c["input_mean"] >= 5 * f["input_mean"]
    assert c["output_events"] < f["output_events"] / 5


def test_the_scenario_figures_are_recomputed_from_a_fresh_run(pair):
    d, _ = pair
    loaded = load_data(_doc(LINEAR))
    analysis = run_analysis(loaded, Options(points=500, compare=False))
    sc = event_scenario(loaded, analysis.certificate, analysis.model)
    c = d["sampling"]["communication"]
    assert sc.output_events == c["output_events"] and sc.input_events == c["input_events"]
    assert sc.output_mean == pytest.approx(c["output_mean"], rel=1e-12)


def test_a_proposed_tau_a_is_the_target():
    d = _json(_doc(LINEAR) | {"dwell": {"N0": 1, "tau_a": 5.0}}, Options(points=1000, compare=False))
    assert d["verdict"] == "certified", d["reasons"]
    th = d["sampling"]["thresholds"]
    assert th["target_from"] == "dwell.tau_a" and th["factor"] is None
    assert th["smallest_bound"] < d["tau_a_bound"] <= th["target"] < 5.0


def test_a_proposed_tau_a_below_the_smallest_bound_is_refused_with_the_smallest_bound():
    d = _json(_doc(LINEAR) | {"dwell": {"N0": 1, "tau_a": 2.0}}, Options(points=1000, compare=False))
    assert d["verdict"] == "not-certified"
    assert d["sampling"]["thresholds"]["target"] is None
    assert d["tau_a_bound"] == d["sampling"]["thresholds"]["smallest_bound"]
    assert any("not above the certified bound" in r for r in d["reasons"])


def test_the_factor_is_a_knob():
    d = _json(_doc(LINEAR, bound_factor=1.5), Options(points=1000, compare=False))
    th = d["sampling"]["thresholds"]
    assert th["factor"] == 1.5 and d["tau_a_bound"] <= 1.5 * th["smallest_bound"] * (1 + 1e-12)
    one = _json(_doc(LINEAR, bound_factor=1.0), Options(points=1000, compare=False))
    # nothing to trade: the floored design is the certificate
    assert one["sampling"]["thresholds"]["target"] is None
    assert one["tau_a_bound"] == one["sampling"]["thresholds"]["smallest_bound"]


def test_a_bad_factor_is_a_spec_error_with_its_path(tmp_path):
    from typer.testing import CliRunner

    from certgen.cli.app import app

    doc = _doc(LINEAR, bound_factor=0.5)
    p = tmp_path / "bad.yaml"
    YAML().dump(doc, p)
    res = CliRunner().invoke(app, ["analyze", str(p), "--no-compare", "-o", str(tmp_path)])
    assert res.exit_code == 2
    assert "design.bound_factor" in res.output and "Traceback" not in res.output


def test_one_mode_trades_the_decay_rate_and_stops_being_zeno():
    """tabuada_observer: no switch, bound 0; the design keeps 1/F of the floored design's rate and raises theta.
    The D1-D3 rule of this loop made more than 1e4 events in a unit window of the standard scenario."""
    d = _json(_doc(SPECS / "tabuada_observer.yaml"))
    floored = _json(_doc(SPECS / "tabuada_observer.yaml", threshold_floor="d1-d3"), Options(points=1000,
                                                                                            compare=False))
    th = d["sampling"]["thresholds"]
    assert d["verdict"] == "certified" and d["tau_a_bound"] == 0
    assert th["target_from"] == "rate (one mode)" and th["rate_target"] == pytest.approx(th["fastest_rate"] / 3)
    rate = d["sampling"]["lambda"] * d["sampling"]["c0"]
    assert rate >= th["rate_target"] * (1 - 1e-9)
    assert min(v for sm in d["sampling"]["modes"] for v in _theta(sm)) >= 100 * min(
        v for sm in floored["sampling"]["modes"] for v in _theta(sm))
    c = d["sampling"]["communication"]
    h_star = d["sampling"]["periodic"]["h_star"]
    assert c is not None and c["converged"], d["sampling"]["communication_note"]
    assert min(c["output_mean"], c["input_mean"]) >= 0.2 * h_star


def _rhs(s: Any, mode: tuple[Any, ...], yd: Any, zd: Any) -> Any:
    """(x, z, eta_o, eta_c)' of one mode with y_d, z_d held (the loop of the module docstring, written out)."""
    import numpy as np

    A, B, C, L, K, f = mode
    n = A.shape[0]
    xx, zz, eo, ec = s[:n], s[n:2 * n], s[2 * n], s[2 * n + 1]
    u = -K @ zd
    y = C @ xx
    return np.concatenate([A @ xx + B @ u, A @ zz + B @ u + L @ (yd - C @ zz),
                           [-f["beta_o"] * eo + f["rho_o"] * y @ y + f["gamma_o"] * (y - yd) @ (y - yd),
                            -f["beta_c"] * ec + f["rho_c"] * zz @ zz / 4 + f["gamma_c"] * (zz - zd) @ (zz - zd)]])


def _loop_modes(spec: Path, cert: dict[str, Any]) -> list[tuple[Any, ...]]:
    """(A, B, C, L, K, filters) per mode, from the spec's YAML and the certificate's filter gains."""
    import numpy as np

    doc = YAML(typ="safe").load(spec.read_text(encoding="utf-8"))
    return [(*(np.array(m["plant"][k], dtype=float) for k in "ABC"), np.array(m["observer"]["L"], dtype=float),
             np.array(m["controller"]["K"], dtype=float), f)
            for m, f in zip(doc["modes"], cert["sampling"]["modes"], strict=True)]


def _rk4_dwell(s: Any, mode: tuple[Any, ...], yd: Any, zd: Any, steps: int, dt: float) -> Any:
    """``steps`` classical RK4 steps of one mode on (x, z, eta_o, eta_c), the held values updated when the event
    rule fires (tested after every step)."""
    import numpy as np

    C, f = mode[2], mode[5]
    n = mode[0].shape[0]
    for _ in range(steps):
        k1 = _rhs(s, mode, yd, zd)
        k2 = _rhs(s + dt / 2 * k1, mode, yd, zd)
        k3 = _rhs(s + dt / 2 * k2, mode, yd, zd)
        k4 = _rhs(s + dt * k3, mode, yd, zd)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if np.linalg.norm(C @ s[:n] - yd) >= f["mu_o"] * math.sqrt(max(s[2 * n], 0.0)):
            yd = C @ s[:n]
        if np.linalg.norm(s[n:2 * n] - zd) >= f["mu_c"] * math.sqrt(max(s[2 * n + 1], 0.0)):
            zd = s[n:2 * n].copy()
    return s


def _independent_growth(spec: Path, cert: dict[str, Any], tau: float, ang: float, cycles: int = 8,
                        dt: float = 1e-3) -> float:
    """|(x, z)| at the end over its value at the middle of 2 x cycles cycles of switching with every dwell tau,
    written here from the spec's matrices and the certificate's filter gains: classical RK4 on (x, z, eta_o,
    eta_c) with y_d, z_d held, events tested at every step (1 ms against a mean inter-event time of 0.1 s)."""
    import numpy as np

    mats = _loop_modes(spec, cert)
    n = mats[0][0].shape[0]
    x = np.array([math.cos(ang), math.sin(ang)])
    z = np.zeros(n)
    eta = np.array([1.0, 1.0])
    yd, zd = mats[0][2] @ x, z.copy()
    steps = int(round(tau / dt))
    norms = []
    for k in range(2 * cycles * len(mats)):
        yd, zd = mats[k % len(mats)][2] @ x, z.copy()  # a switch resamples both channels

        s = _rk4_dwell(np.concatenate([x, z, eta]), mats[k % len(mats)], yd, zd, steps, dt)
        x, z, eta = s[:n], s[n:2 * n], s[2 * n:]
        norms.append(float(np.linalg.norm(np.concatenate([x, z]))))
    return norms[-1] / norms[len(norms) // 2 - 1]


def test_the_event_rules_own_destabilising_dwell_is_below_its_bound_and_recomputed(pair):
    """sampling.event_lower: a dwell at which the default rule's own loop grows (simulated). It must lie below the
    certified bound (above it, it would refute the certificate), and an independent simulator (RK4, events tested
    every 1 ms, 8 cycles where certgen runs 16) must see growth there and decay at the bound."""
    d, _ = pair
    s = d["sampling"]
    tau = s["event_lower"]
    assert tau is not None and "evidence" in s["event_lower_note"]
    assert tau < d["tau_a_bound"]
    assert max(_independent_growth(LINEAR, d, tau, a) for a in (0.3, 1.9)) > 1.0
    assert _independent_growth(LINEAR, d, 1.01 * d["tau_a_bound"], 0.3, cycles=1) < 1.0


def _s_at_switches(spec: Path, cert: dict[str, Any], dwell: float, ang: float, switches: int,
                   dt: float = 1e-3) -> list[float]:
    """S = (x, e)'X_p(tau)(x, e) + eta_o + eta_c (e = z - x, tau the time since the last switch) just after each
    switch and at the end, for switching through the modes with every dwell ``dwell``: the same written-out RK4
    loop as :func:`_independent_growth`, with the certificate's node matrices interpolated here."""
    import numpy as np

    mdt = cert["sampling"]["mdt"]
    nodes = [[np.array(M) for M in Xp] for Xp in mdt["X"]]
    K, T = len(nodes[0]) - 1, mdt["T"]
    mats = _loop_modes(spec, cert)
    n = mats[0][0].shape[0]

    def S(p: int, tau: float, s: Any) -> float:
        u = min(tau / T, 1.0) * K
        k = min(int(u), K - 1)
        X = nodes[p][k] + (u - k) * (nodes[p][k + 1] - nodes[p][k])
        v = np.concatenate([s[:n], s[n:2 * n] - s[:n]])
        return float(v @ X @ v + s[2 * n] + s[2 * n + 1])

    s = np.concatenate([[math.cos(ang), math.sin(ang)], np.zeros(n), [1.0, 1.0]])
    steps = int(round(dwell / dt))
    out = []
    for k in range(switches):
        p = k % len(mats)
        mode = mats[p]
        yd, zd = mode[2] @ s[:n], s[n:2 * n].copy()  # a switch resamples both channels
        out.append(S(p, 0.0, s))
        s = _rk4_dwell(s, mode, yd, zd, steps, dt)
        out.append(S(p, dwell, s))
    return out


def test_the_event_rules_minimum_dwell_time_holds_along_an_independent_simulation(pair):
    """sampling.mdt (certgen.bounds.sampled_mdt): below both rules' N0-uniform ADT bounds, above the default
    rule's own destabilising dwell (sampling.event_lower: a certified MDT above it would be refuted), and along
    the written-out RK4 loop with every dwell 1.02 T the clock-dependent S never grows from one switch to the next
    (events tested every 1 ms, so a step may overshoot the flow set: 1e-6 relative allowed)."""
    d, floored = pair
    for cert in (d, floored):
        mdt = cert["sampling"]["mdt"]
        assert mdt is not None and 0 < mdt["T"] < cert["tau_a_bound"] and mdt["rate"] > 0
    assert d["sampling"]["event_lower"] < d["sampling"]["mdt"]["T"]
    # the bracket of the min-bound objective's rule against the unsampled loop's destabilising dwell (evidence):
    # within the 1.5 (docs/derivations.md §5)
    assert floored["sampling"]["mdt"]["T"] <= 1.5 * floored["tau_a_periodic_lower"]
    for cert in (d, floored):
        T = cert["sampling"]["mdt"]["T"]
        for ang in (0.3, 1.9):
            seq = _s_at_switches(LINEAR, cert, 1.02 * T, ang, 6)
            assert all(b <= a * (1 + 1e-6) for a, b in zip(seq, seq[1:], strict=False)), seq
            assert seq[-1] < seq[0]


def test_a_short_run_is_no_evidence_of_a_destabilising_dwell() -> None:
    """event_lower runs at least EVENT_LOWER_TIMESCALES of the loop's slowest time constants: on the double
    integrator (dwells of 4e-4 s against time constants of 1.3 s) 16 cycles grew |(x, z)| by 0.3 % at every dwell
    up to the bound, which was reported as evidence; over 3.2 s the same switching halves it, and the scan now
    says it did not search those dwells instead of reporting one."""
    from certgen.simulate import engine

    an = run_analysis(load_spec(SPECS / "sampled_double_integrator.yaml"), Options(points=500, compare=False))
    cert, bound = an.certificate, an.certificate.tau_a_bound
    assert bound is not None
    short = max(engine._cycle_growth(an.loaded, cert, an.model, 4e-4, a, 8) for a in engine.EVENT_LOWER_STARTS)
    long = max(engine._cycle_growth(an.loaded, cert, an.model, 4e-4, a, 2000) for a in engine.EVENT_LOWER_STARTS)
    assert short > 1.0 > long
    # the scan over the dwells of that case (a bound of 4e-4 s, as the double integrator's default had then)
    found, how = engine.event_lower_bound(an.loaded, cert, an.model, 2e-4, 4e-4)
    assert found is None and "not searched" in how


def test_the_minimum_dwell_times_verification_refuses_broken_matrices(pair):
    """verify_sampled_mdt recomputes the stored claim (as certgen verify does) and refuses node matrices that break
    the switch condition X_p(T) >= X_q(0), or a dwell shorter than the one the matrices were found for."""
    import numpy as np

    from certgen.bounds.sampled_mdt import verify_sampled_mdt
    from certgen.certificate import SamplingMode

    d, _ = pair
    model = build_model(load_spec(LINEAR).spec)
    filt = [SamplingMode(**m) for m in d["sampling"]["modes"]]
    mdt = d["sampling"]["mdt"]
    X = [[np.array(M) for M in Xp] for Xp in mdt["X"]]
    ok = verify_sampled_mdt(model, filt, mdt["T"], X)
    assert ok is not None and ok.rate == pytest.approx(mdt["rate"], rel=1e-12)
    broken = [list(Xp) for Xp in X]
    broken[1][0] = 2 * X[0][-1]  # X_1(0) above X_0(T): a switch 0 -> 1 would raise S
    assert verify_sampled_mdt(model, filt, mdt["T"], broken) is None
    # on a shorter dwell the same nodes change faster: the growth they allowed is then too fast somewhere
    assert verify_sampled_mdt(model, filt, 0.2 * mdt["T"], X) is None


def test_the_max_design_states_its_own_bound_not_the_target(monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/derivations.md §8, "The rule's own bound, not the target": at the chosen (r, theta) the switch gain is
    bisected below exp(r T). Against the same pipeline without that step (CHI_STEPS = 0 keeps chi = exp(r T)), on
    a loop whose threshold stops growing before the target binds (the DC motor of tests/assets/loops; its two modes
    share the plant): the same thresholds (1e-5 relative), a bound never larger, and here more than 10x smaller
    (measured 41x), each certified by the pipeline's own checks."""
    import certgen.design.min_bound_sampled as mbs
    from tests.helpers import ROOT

    doc = YAML(typ="safe").load((ROOT / "tests" / "assets" / "loops" / "dc_motor_sampled.yaml").read_text())
    opts = Options(points=2000, compare=False)
    out = {}
    for steps in (0, mbs.CHI_STEPS):
        monkeypatch.setattr(mbs, "CHI_STEPS", steps)
        monkeypatch.setattr(mbs, "MAX_MEMO", {})
        out[steps] = _json(doc, opts)
    old, new = out[0], out[mbs.CHI_STEPS]
    assert old["verdict"] == new["verdict"] == "certified", (old["reasons"], new["reasons"])
    t_old, t_new = old["sampling"]["thresholds"], new["sampling"]["thresholds"]
    # theta moves only through the final re-solve (docs/derivations.md §8: 6 to 7 digits)
    assert t_new["theta"] == pytest.approx(t_old["theta"], rel=1e-5) and t_new["target"] == t_old["target"]
    assert new["tau_a_bound"] <= old["tau_a_bound"] and new["tau_a_bound"] < old["tau_a_bound"] / 10
