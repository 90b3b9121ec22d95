"""certgen simulate: the hybrid closed loop, its events, ADT switching signals and W along the solution.

Tolerances: the integrator runs at rtol 1e-8, atol 1e-12 and locates events to 4 eps in time, so event
conditions are asserted to a relative 1e-7 and W's flow decrease to a relative 1e-6 (SimOptions.w_rtol).
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.model.core import build_model, sampled_functions
from certgen.pipeline import Options, analyze_loaded
from certgen.simulate.engine import SimOptions, SimResult, SimulationError, max_stable_period, simulate
from certgen.simulate.output import summary_text
from certgen.simulate.switching import (
    SwitchLog,
    adt_timer,
    check_adt,
    periodic_signal,
    random_signal,
    timer_before_switches,
)
from certgen.spec.load import load_spec
from tests.helpers import SPECS

EVENT_RTOL = 1e-7
W_RTOL = 1e-6


def _setup(name: str, objective: str | None = None):  # type: ignore[no-untyped-def]
    loaded = load_spec(SPECS / name)
    return loaded, analyze_loaded(loaded, Options(points=1000, objective=objective, compare=False))


@pytest.fixture(scope="module")
def zt():  # type: ignore[no-untyped-def]
    return _setup("zhang_tanwani_2019_linear.yaml")


@pytest.fixture(scope="module")
def di():  # type: ignore[no-untyped-def]
    # the D1-D3 design: the default LMI design's bound (1e-4 s) makes the default horizon 3.5 tau_a too short
    # for the convergence, event and baseline claims below
    return _setup("sampled_double_integrator.yaml", "max-decay")


@pytest.fixture(scope="module")
def cj():  # type: ignore[no-untyped-def]
    return _setup("cascade_jumps.yaml")


@pytest.fixture(scope="module")
def zt_run(zt) -> SimResult:  # type: ignore[no-untyped-def]
    """Paper's linear example above the bound: three switches in a burst (allowed by N0 = 3; Theorem 2's
    bound does not depend on N0), eta0 = 100 so that the early transient needs fewer events."""
    loaded, cert = zt
    log = SwitchLog((5.0, 6.0, 7.0), ("mode2_linearised", "paper_mode1", "mode2_linearised"), None, "<test>")
    return simulate(loaded, cert, SimOptions(tau_a=1.01 * cert.tau_a_bound, n0=3, t_final=45.0, switching="list",
                                             switch_log=log, eta0=(100.0, 100.0), origin_tol=1e-2))


@pytest.fixture(scope="module")
def di_run(di) -> SimResult:  # type: ignore[no-untyped-def]
    """Double integrator at the defaults: tau_a = 1.01 x bound, periodic switching, 3.5 tau_a horizon."""
    loaded, cert = di
    return simulate(loaded, cert, SimOptions(origin_tol=1e-2))


def _state_norm(res: SimResult) -> np.ndarray:
    cols = [i for i, c in enumerate(res.columns) if c[0] in "xz" and c[1:].isdigit()]
    return np.linalg.norm(res.data[:, cols], axis=1)


@pytest.mark.parametrize("run", ["zt_run", "di_run"])
def test_state_converges_above_the_bound(run, request):
    res: SimResult = request.getfixturevalue(run)
    assert res.tau_a > res.tau_a_bound and res.covered, res.coverage
    assert res.coverage.endswith("ADT signal, event rule")
    switches = [e for e in res.events if e.kind == "switch"]
    assert len(switches) >= 3
    assert res.stats["switching"]["adt_ok"]
    norm = _state_norm(res)
    t = res.col("t")
    assert norm[-1] <= 1e-2 * norm[0], (norm[0], norm[-1])
    assert norm[t >= 0.8 * t[-1]].max() <= 1e-2 * norm[t <= 0.2 * t[-1]].max()
    assert res.stats["reached_origin"]  # origin_tol = 1e-2 in these runs
    # W is a Lyapunov function of the hybrid loop: it ends far below where it started
    W = res.col("W")
    assert W[-1] <= 1e-6 * W[0]


@pytest.mark.parametrize("run", ["zt_run", "di_run"])
def test_events_satisfy_their_conditions(run, request, zt, di):
    """Every recorded sampling event sits on its threshold (recomputed from the trajectory with the model's
    maps and the certificate's mu), and every flow sample lies in the flow set."""
    res: SimResult = request.getfixturevalue(run)
    loaded, cert = zt if run == "zt_run" else di
    model = build_model(loaded.spec)
    fns = [sampled_functions(sm) for sm in model.sampled]
    mus = {m.name: (m.mu_o, m.mu_c) for m in cert.sampling.modes}
    n = model.n_c
    j = res.col("j")
    last = {int(v): i for i, v in enumerate(j)}
    xs = [res.columns.index(f"x{i + 1}") for i in range(n)]
    zs = [res.columns.index(f"z{i + 1}") for i in range(n)]
    xds = [res.columns.index(f"xd{i + 1}") for i in range(n)]
    zds = [res.columns.index(f"zd{i + 1}") for i in range(n)]
    eo, ec = res.columns.index("eta_o"), res.columns.index("eta_c")
    sampling = [e for e in res.events if e.kind in ("sample_o", "sample_c")]
    assert len(sampling) > 10
    for ev in sampling:
        assert abs(ev.lhs - ev.rhs) <= EVENT_RTOL * ev.rhs, ev
        row = res.data[last[ev.j]]
        assert row[0] == ev.t
        p = model.mode_names.index(ev.mode)
        mu_o, mu_c = mus[ev.mode]
        if ev.kind == "sample_o":
            lhs = np.linalg.norm(fns[p].h(row[xs]) - fns[p].h(row[xds]))
            rhs = mu_o * math.sqrt(row[eo])
        else:
            lhs = np.linalg.norm(row[zs] - row[zds])
            rhs = mu_c * math.sqrt(row[ec])
        assert lhs == pytest.approx(rhs, rel=EVENT_RTOL), ev
    for err, thr in (("err_o", "thr_o"), ("err_c", "thr_c")):
        assert np.all(res.col(err) <= res.col(thr) * (1 + EVENT_RTOL)), err


@pytest.mark.parametrize("run", ["zt_run", "di_run"])
def test_inter_event_times_positive_and_bursts_bounded(run, request):
    res: SimResult = request.getfixturevalue(run)
    for kind in ("sample_o", "sample_c"):
        ts = np.array([e.t for e in res.events if e.kind == kind])
        assert ts.size > 2 and np.all(np.diff(ts) > 0), kind
    all_t = np.sort([e.t for e in res.events if e.kind.startswith("sample")])
    # independent sliding-window count: events in (t - 1, t] for each event time t
    burst = int(np.max(np.arange(all_t.size) - np.searchsorted(all_t, all_t - 1.0, side="right") + 1))
    assert burst == res.stats["max_events_per_unit_time"]
    assert burst <= res.options.max_rate


def test_zeno_guard_stops_with_a_clear_error(di):
    loaded, cert = di
    with pytest.raises(SimulationError, match="events in the unit window"):
        simulate(loaded, cert, SimOptions(t_final=5.0, max_rate=5))
    with pytest.raises(SimulationError, match="more than 20 sampling events"):
        simulate(loaded, cert, SimOptions(t_final=5.0, max_events=20))


def _independent_w(res: SimResult, cert, model) -> np.ndarray:  # type: ignore[no-untyped-def]
    """W = exp(2 c0 zeta tau) (V_p + eta_o + eta_c)^2 from the certificate, with tau from the ADT timer."""
    n = model.n_c
    x = res.data[:, [res.columns.index(f"x{i + 1}") for i in range(n)]]
    z = res.data[:, [res.columns.index(f"z{i + 1}") for i in range(n)]]
    e = z - x
    p = res.col("mode").astype(int)
    V = np.empty(len(p))
    for k, mc in enumerate(cert.modes):
        sel = p == k
        Po, Pc = np.array(mc.P_o), np.array(mc.P_c)
        V[sel] = (mc.weight * np.einsum("ni,ij,nj->n", e[sel], Po, e[sel])
                  + np.einsum("ni,ij,nj->n", x[sel], Pc, x[sel]))
    t, j = res.col("t"), res.col("j")
    tau = adt_timer(res.signal.times, res.tau_a, res.signal.n0, t)
    # rows just before a switch (same t, lower j) carry the timer before its jump
    for ev in res.events:
        if ev.kind == "switch":
            tau[(t == ev.t) & (j <= ev.j)] += 1.0
    zeta = 0.5 * (cert.sampling.zeta_star + cert.sampling.lambda_ * res.tau_a)
    S = V + res.col("eta_o") + res.col("eta_c")
    return np.exp(2 * cert.sampling.c0 * zeta * tau) * S**2


def test_w_non_increasing_along_flows(di_run, di):
    loaded, cert = di
    res = di_run
    W = _independent_w(res, cert, build_model(loaded.spec))
    np.testing.assert_allclose(res.col("W"), W, rtol=1e-10)
    j = res.col("j")
    same = j[1:] == j[:-1]
    rel = (W[1:] - W[:-1])[same] / W[:-1][same]
    assert rel.max() <= W_RTOL
    assert res.w_check.ok and res.w_check.flow_worst <= W_RTOL
    # switching jumps: W+ <= exp(-2 c0 (zeta - zeta*)) W, with the factor recomputed here
    zeta = 0.5 * (cert.sampling.zeta_star + cert.sampling.lambda_ * res.tau_a)
    factor = math.exp(-2 * cert.sampling.c0 * (zeta - cert.sampling.zeta_star))
    for ev in (e for e in res.events if e.kind == "switch"):
        before, after = W[np.nonzero(j == ev.j)[0][-1]], W[np.nonzero(j == ev.j + 1)[0][0]]
        assert after <= factor * before * (1 + W_RTOL)


def test_below_the_bound_runs_and_says_it_is_not_covered(zt):
    loaded, cert = zt
    res = simulate(loaded, cert, SimOptions(tau_a=2.0, t_final=7.0, eta0=(100.0, 100.0)))
    assert len([e for e in res.events if e.kind == "switch"]) == 3
    assert not res.covered and "NOT COVERED" in res.coverage
    assert "NOT COVERED by the certificate" in summary_text(res)


def test_cascade_jumps_apply_J_and_W_decreases(cj):
    loaded, cert = cj
    model = build_model(loaded.spec)
    res = simulate(loaded, cert, SimOptions())
    assert res.covered and res.w_check.ok, res.w_check
    assert "event rule" not in res.coverage  # a cascade is not sampled: its coverage names no rule
    j, t = res.col("j"), res.col("t")
    nc = model.n_c
    cols = [i for i, c in enumerate(res.columns) if c[0] in "xe" and c[1:].isdigit()]
    switches = [e for e in res.events if e.kind == "switch"]
    assert len(switches) >= 3
    for ev in switches:
        before = res.data[np.nonzero(j == ev.j)[0][-1], cols]
        after = res.data[np.nonzero(j == ev.j + 1)[0][0], cols]
        J = model.jumps[(ev.mode, ev.to)].J
        np.testing.assert_allclose(after, J @ before, rtol=1e-12, atol=1e-15)
    assert nc == 2 and t[-1] == pytest.approx(res.stats["t_final"])
    norm = np.linalg.norm(res.data[:, cols], axis=1)
    assert norm[-1] < norm[0]


def test_the_w_line_of_a_cascade_states_its_own_constants(cj):
    """A cascade's W uses the certified rate a and bound tau_a* (zeta = (tau_a* + tau_a) / 2), not the sampled
    loop's c0, zeta* and lambda, and has no sampling jumps: the summary says so, with the numbers recomputed here."""
    loaded, cert = cj
    res = simulate(loaded, cert, SimOptions())
    line = next(ln for ln in summary_text(res).splitlines() if ln.startswith("W along the solution"))
    assert "sampling jumps" not in line and "zeta*" not in line and "exp(-2a(zeta - tau_a*))" in line, line
    zeta = 0.5 * (cert.tau_a_bound + res.tau_a)
    assert f"tau_a* = {cert.tau_a_bound:.6g} the certified bound" in line and f"= {zeta:.6g})" in line, line
    assert res.w_check.factor == pytest.approx(math.exp(-2 * cert.a * (zeta - cert.tau_a_bound)), rel=1e-12)


def _brute_force_ok(times: list[float], tau_a: float, n0: float) -> bool:
    return all(k - i + 1 <= n0 + (times[k] - times[i]) / tau_a + 1e-9 * (k - i + 2)
               for i, k in itertools.combinations_with_replacement(range(len(times)), 2))


@pytest.mark.parametrize(("n0", "seed"), [(1.0, 0), (1.0, 7), (2.5, 1), (4.0, 2), (4.0, 3)])
def test_random_signals_satisfy_the_adt_definition(n0, seed):
    sig = random_signal(3, 2.0, n0, 200.0, seed=seed, mean_gap=0.5)
    assert len(sig.times) > 40
    ok, worst = check_adt(sig.times, 2.0, n0)
    assert ok, worst.describe()
    assert _brute_force_ok(list(sig.times), 2.0, n0)
    assert min(timer_before_switches(sig)) >= 1 - 1e-12
    assert all(a != b for a, b in zip((sig.initial, *sig.modes), sig.modes, strict=False))
    if n0 >= 2:  # short candidate gaps and a large N0 produce genuine bursts
        assert worst.count >= 2


def test_check_adt_finds_the_worst_window():
    ok, worst = check_adt([1.0, 1.5, 1.6, 5.0], tau_a=1.0, n0=1.0)
    assert not ok and (worst.start, worst.end, worst.count) == (1.0, 1.6, 3)
    assert worst.excess == pytest.approx(3 - (1 + 0.6))
    assert not _brute_force_ok([1.0, 1.5, 1.6, 5.0], 1.0, 1.0)
    assert check_adt(periodic_signal(2, 3.0, 1.0, 100.0).times, 3.0, 1.0)[0]
    assert not check_adt([3.0, 5.9], 3.0, 1.0)[0]


def test_check_switching_cli(tmp_path):
    runner = CliRunner()
    good = tmp_path / "good.csv"
    good.write_text("time,mode\n0,a\n2,b\n4.5,a\n7,b\n", encoding="utf-8")
    res = runner.invoke(app, ["check-switching", str(good), "--tau-a", "2", "--n0", "1"])
    assert res.exit_code == 0, res.output
    assert "satisfies" in res.output and "worst window" in res.output
    bad = tmp_path / "bad.csv"
    bad.write_text("time,mode\n1,b\n1.5,a\n1.7,b\n", encoding="utf-8")
    res = runner.invoke(app, ["check-switching", str(bad), "--tau-a", "2", "--n0", "1"])
    assert res.exit_code == 1 and "VIOLATES" in res.output and "N(t, s) = 3" in res.output
    for text, match in (("t,m\n1,a\n", "header"), ("time,mode\nx,a\n", "number"),
                        ("time,mode\n2,a\n1,b\n", "non-decreasing"), ("time,mode\n1,a\n2,a\n", "already active")):
        f = tmp_path / "malformed.csv"
        f.write_text(text, encoding="utf-8")
        res = runner.invoke(app, ["check-switching", str(f), "--tau-a", "2"])
        assert res.exit_code == 2 and match in res.output, (text, res.output)


def test_cli_simulate_writes_outputs_and_maps_exit_codes(tmp_path):
    runner = CliRunner()
    # `simulate` analyzes with the spec's objective; pin D1-D3, whose bound (7.8 s) gives the default
    # horizon 3.5 tau_a the switches and events asserted below (the default LMI design's is 1e-4 s)
    text = (SPECS / "sampled_double_integrator.yaml").read_text(encoding="utf-8")
    assert "design: {lambda: 0.5}" in text
    pinned = tmp_path / "di_max_decay.yaml"
    pinned.write_text(text.replace("design: {lambda: 0.5}", "design: {lambda: 0.5, objective: max-decay}"),
                      encoding="utf-8")
    spec = str(pinned)
    res = runner.invoke(app, ["simulate", spec, "--t-final", "6", "--switching", "random", "--seed", "3",
                              "--points", "1000", "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["switching"]["kind"] == "random" and stats["sampling"]["output"]["events"] > 0
    for png in ("sampling_errors.png", "states.png", "lyapunov_W.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == stats["columns"]
    assert "output channel" in res.output
    assert runner.invoke(app, ["simulate", spec, "--switching", "bogus", "--points", "1000"]).exit_code == 2
    assert runner.invoke(app, ["simulate", spec, "--switching", "list", "--points", "1000"]).exit_code == 2
    assert runner.invoke(app, ["simulate", spec, "--tau-a", "-1", "--points", "1000"]).exit_code == 2
    assert runner.invoke(app, ["simulate", str(tmp_path / "missing.yaml")]).exit_code == 2
    res = runner.invoke(app, ["simulate", spec, "--max-events", "10", "--points", "1000"])
    assert res.exit_code == 3 and "numerical failure" in res.output


def test_cascade_with_disturbance_runs_but_the_w_claims_do_not_apply(cj):
    loaded, cert = cj
    res = simulate(loaded, cert, SimOptions(disturbance=0.1, t_final=3.0))
    assert not res.w_check.applicable and "d != 0" in res.w_check.note
    e = res.data[:, res.columns.index("e1")]
    assert np.all(np.isfinite(e)) and np.abs(e).max() > 0


def test_periodic_baseline_bisection(di):
    """Time-triggered sampling of both channels: the bisection returns a period whose run converges, an
    unstable upper end is required, and the transmissions are t_final / h (one per period)."""
    loaded, cert = di
    opts = SimOptions(t_final=30.0, origin_tol=1e-2)
    with pytest.raises(SimulationError, match="unstable upper period"):
        max_stable_period(loaded, cert, opts, hi=0.1, iters=1)
    h, res = max_stable_period(loaded, cert, opts, hi=20.0, iters=6)
    assert 0 < h < 20.0 and res is not None
    assert res.stats["state_norm_final"] <= 1e-2
    assert res.stats["sampling"]["periodic"]["events"] == math.ceil(30.0 / h) - 1
    assert not res.covered and "periodic sampling is a baseline" in res.coverage


def test_a_rounding_sized_interval_is_not_an_integration_failure():
    """Switch times are sums of floats: an interval [t, t + 1 ulp] must end at once, not abort with 'step
    size below machine precision' (this failed on cascade_three_mode's default dwell 0.0963342052)."""
    from certgen.simulate.engine import flow

    t0 = 0.0963342052
    t1 = np.nextafter(t0, 1.0)
    s0 = np.array([1.0, -2.0])
    out = flow(lambda t, y: -y, t0, t1, s0, SimOptions(), [], 1.0, None)
    assert out.t[-1] == t1 and np.array_equal(out.y[:, -1], s0)


def test_default_run_is_covered_and_long_enough_to_decay():
    """The default dwell and horizon: tau_a = max(1.01 bound, 0.1 / a), horizon >= 5 / a (S decays by e^-5)."""
    loaded = load_spec(SPECS / "cascade_three_mode.yaml")
    cert = analyze_loaded(loaded, Options(points=1000, compare=False))
    res = simulate(loaded, cert, SimOptions())
    assert cert.a is not None and cert.tau_a_bound is not None
    assert res.tau_a == pytest.approx(max(1.01 * cert.tau_a_bound, 0.1 / cert.a), rel=1e-12)
    assert res.covered
    assert res.data[-1, 0] >= 5.0 / cert.a * (1 - 1e-12)


def _default_run_shows_what_it_should(res: SimResult) -> None:
    """Issue 17: a default run shows >= 3 switches and |state| <= 1e-2 |state(0)| at its end, or says why not."""
    hz = res.stats["horizon"]
    assert isinstance(hz, dict) and hz["default"]
    ratio = res.stats["state_norm_final"] / res.stats["state_norm_initial"]
    switches = sum(e.kind == "switch" for e in res.events)
    if hz["note"] == "":
        assert switches >= 3 and ratio <= 1e-2, (switches, ratio)
        assert hz["converged"]
    assert f"default horizon {res.stats['t_final']:.6g}" in summary_text(res)


@pytest.mark.parametrize("name", ["cascade_two_mode.yaml", "sampled_double_integrator.yaml", "dwell_pair_2.yaml"])
def test_default_horizon_grows_until_the_state_has_converged(name: str) -> None:
    loaded = load_spec(SPECS / name)
    cert = analyze_loaded(loaded, Options(points=1000, compare=False))
    res = simulate(loaded, cert, SimOptions())
    _default_run_shows_what_it_should(res)
    assert res.stats["horizon"]["note"] == ""  # these shipped specs converge within the default growth
    hz = res.stats["horizon"]
    # doubling: the horizon is first * 2^k, and the run before the last one had not converged yet
    k = math.log2(hz["t_final"] / hz["first"])
    assert abs(k - round(k)) < 1e-9 and 0 <= k <= 4


def test_a_default_run_that_cannot_converge_says_why() -> None:
    """Periodic switching of pair 2 at dwell 0.7 (below its certified ADT, above its MDT lower bound 0.607)
    decays too slowly for 16 x the first horizon: the run stops there and says so."""
    loaded = load_spec(SPECS / "dwell_pair_2.yaml")
    cert = analyze_loaded(loaded, Options(points=1000, compare=False))
    res = simulate(loaded, cert, SimOptions(tau_a=0.7))
    _default_run_shows_what_it_should(res)
    hz = res.stats["horizon"]
    assert not hz["converged"] and "give --t-final" in hz["note"]
    assert hz["t_final"] == pytest.approx(16 * hz["first"], rel=1e-12)


# --- the exact (fast) integrator against the RK45 reference ----------------------------------------

#: the two integrators agree on these: event counts within 1 %, the same switches, and the final state to a
#: relative 1e-5 (both locate events to 4 eps; RK45's rtol 1e-8 per step accumulates over the thousands of
#: flow intervals, and an event time moved by 1e-12 moves the rest of the solution by about as much)
CROSS_RTOL = 1e-5


@pytest.fixture(scope="module")
def paper():  # type: ignore[no-untyped-def]
    return _setup("zhang_tanwani_2019.yaml", "max-decay")


def _final_state(res: SimResult) -> np.ndarray:
    cols = [i for i, c in enumerate(res.columns) if (c[0] in "xz" and c[1:].isdigit()) or c.startswith("eta")]
    return res.data[-1, cols]


def _cross_check(loaded, cert, opts: SimOptions) -> tuple[SimResult, SimResult]:  # type: ignore[no-untyped-def]
    import dataclasses

    fast = simulate(loaded, cert, dataclasses.replace(opts, integrator="exact"))
    ref = simulate(loaded, cert, dataclasses.replace(opts, integrator="rk45"))
    for kind in ("sample_o", "sample_c"):
        nf = sum(e.kind == kind for e in fast.events)
        nr = sum(e.kind == kind for e in ref.events)
        assert nr > 10 and abs(nf - nr) <= 0.01 * nr, (kind, nf, nr)
    sw_f = [(e.t, e.mode, e.to) for e in fast.events if e.kind == "switch"]
    sw_r = [(e.t, e.mode, e.to) for e in ref.events if e.kind == "switch"]
    assert sw_f == sw_r and sw_f
    xf, xr = _final_state(fast), _final_state(ref)
    np.testing.assert_allclose(xf, xr, rtol=CROSS_RTOL, atol=CROSS_RTOL * np.abs(xr).max())
    assert fast.data[-1, 0] == ref.data[-1, 0]
    assert fast.w_check.ok == ref.w_check.ok
    return fast, ref


def test_exact_integrator_matches_rk45_on_the_paper_example(paper):
    """The nonlinear paper example over 1.5 s with a switch into its nonlinear mode at 0.75 s: the linear
    mode1 flows by the exact maps, mode2 (sat, abs) by Dormand-Prince with its stages compiled in casadi; the
    reference (rk45) steps the Python right-hand side."""
    loaded, cert = paper
    log = SwitchLog((0.75,), ("mode2",), None, "<test>")
    fast, _ = _cross_check(loaded, cert, SimOptions(tau_a=1.01 * cert.tau_a_bound, t_final=1.5, switching="list",
                                                    switch_log=log, x0=(1.0, 1.0)))
    for ev in fast.events:  # the exact path's events sit on their thresholds too
        if ev.kind.startswith("sample"):
            assert abs(ev.lhs - ev.rhs) <= EVENT_RTOL * ev.rhs, ev


def test_exact_integrator_matches_rk45_on_a_linear_spec(zt):
    loaded, cert = zt
    log = SwitchLog((1.0, 2.0, 3.0), ("mode2_linearised", "paper_mode1", "mode2_linearised"), None, "<test>")
    _cross_check(loaded, cert, SimOptions(tau_a=1.01 * cert.tau_a_bound, n0=3, t_final=4.0, switching="list",
                                          switch_log=log, eta0=(100.0, 100.0)))


def test_exact_root_search_sees_a_crossing_that_returns_inside_one_step():
    """A trigger that crosses zero upwards and back down inside one step (negative at both ends): the sign
    test at the step's ends would miss it; the Bernstein/Descartes count (two sign changes) sends it to the
    companion-matrix search, which finds the first root."""
    from certgen.simulate.exact import _first_root

    # P(t) = -(t - 0.3)(t - 0.6) - 1e-3 = -0.181 + 0.9 t - t^2: roots near 0.3035 and 0.5965, P(0), P(1) < 0
    c = [-0.181, 0.9, -1.0]
    r = _first_root(c, np.array(c), 1.0, 1e-15)
    assert r is not None
    assert r == pytest.approx((0.9 - math.sqrt(0.81 - 0.724)) / 2, rel=1e-12)
    assert _first_root([-1.0, 0.5, -0.5], np.array([-1.0, 0.5, -0.5]), 1.0, 1e-15) is None  # never crosses


def test_unknown_integrator_is_a_spec_error(di):
    from certgen.errors import SpecError

    loaded, cert = di
    with pytest.raises(SpecError, match="exact or rk45"):
        simulate(loaded, cert, SimOptions(t_final=1.0, integrator="euler"))


def test_compiled_dormand_prince_stages_equal_the_python_stages_to_rounding():
    """One Dormand-Prince step of the paper's nonlinear mode (sat, abs) as the compiled casadi Function and as
    flow()'s own numpy stages over _sampled_rhs, at random states, held values and steps: equal to 1e-12 relative
    (the two differ only in the order of floating-point operations)."""
    from scipy.integrate import RK45

    from certgen.certificate import SamplingMode
    from certgen.simulate.engine import _sampled_rhs, compiled_stages

    model = build_model(load_spec(SPECS / "zhang_tanwani_2019.yaml").spec)
    sm = next(m for m in model.sampled if m.symbolic is not None)
    n, fn = model.n_c, sampled_functions(sm)
    rng = np.random.default_rng(3)
    for _ in range(20):
        g = SamplingMode(name=sm.name, beta_o=rng.uniform(0.5, 3), rho_o=rng.uniform(0.1, 2),
                         gamma_o=rng.uniform(0, 1), mu_o=0.5, beta_c=rng.uniform(0.5, 3), rho_c=rng.uniform(0.1, 2),
                         gamma_c=rng.uniform(0, 1), mu_c=0.5, c0_p=0.1, eta0_o=1.0, eta0_c=1.0)
        y0 = rng.normal(size=2 * n + 2) * 3
        yd, zd = rng.normal(size=sm.C.shape[0]), rng.normal(size=n)
        u = fn.k(zd)
        rhs = _sampled_rhs(fn, g, n, u, yd, zd)
        h = float(rng.uniform(1e-4, 0.2))
        k = np.empty((7, y0.size))
        k[0] = rhs(0.0, y0)
        for i in range(1, 6):
            k[i] = rhs(0.0, y0 + h * (k[:i].T @ RK45.A[i, :i]))
        y1 = y0 + h * (k[:6].T @ RK45.B)
        k[6] = rhs(0.0, y1)
        params = np.concatenate([u, yd, zd, [g.beta_o, g.rho_o, g.gamma_o, g.beta_c, g.rho_c, g.gamma_c]])
        K, y1c = compiled_stages(sm.symbolic, n)(params)(y0, k[0], h)
        scale = 1.0 + np.abs(k).max()
        assert np.abs(K - k[1:]).max() <= 1e-12 * scale
        assert np.abs(y1c - y1).max() <= 1e-12 * (1.0 + np.abs(y1).max())
