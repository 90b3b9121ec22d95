"""Time-regularised rules (docs/time_regularised.md): the certificate's inequalities along an independent exact
simulation, the guaranteed minimum inter-event time, the rule's limits, verify's re-check, the command line and
the emitted Python and C.

Tolerances: V is compared along trajectories with a relative slack of 1e-7 (exact matrix exponentials; the
matrices are verified with 1e-9 margins); event times are located to 1e-12 s by bisection."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from typer.testing import CliRunner

from certgen.bounds import periodic_sampling as ps
from certgen.bounds.petc import petc_modes
from certgen.bounds.time_regularised import TrRule, certify_time_regularised
from certgen.certificate import Certificate
from certgen.check.verify import verify_certificate
from certgen.cli.app import app
from certgen.model.core import build_model, sampled_functions
from certgen.pipeline.api import analyze
from certgen.pipeline.options import Options, RuleRequest
from certgen.report.emit_petc import petc_python, tr_c, tr_python
from certgen.simulate.fixed_rate import simulate_time_regularised
from certgen.spec.load import load_spec

SPEC = Path(__file__).parent / "assets" / "rules" / "scalar_two_mode.yaml"
SLACK = 1e-7
WAIT, SIGMA = 0.2, 0.1


@pytest.fixture(scope="module")
def loop():  # type: ignore[no-untyped-def]
    model = build_model(load_spec(SPEC).spec)
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    cert = certify_time_regularised(modes, TrRule(WAIT, (SIGMA, SIGMA), (SIGMA, SIGMA)), nodes=3)
    assert cert.ok, cert.reason
    return model, cert


@pytest.fixture(scope="module")
def analysed() -> Certificate:
    return analyze(SPEC, Options(compare=False, rule=RuleRequest("time_regularised", WAIT, SIGMA)))


# ----------------------------------------------------------------------- independent model (written here)

def _flow(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray) -> np.ndarray:
    """v' = F v on v = (x, e, d_y, d_z), e = z - x, d_y = y_d - Cx, d_z = z_d - z, from x' = Ax - BK z_d and
    z' = Az - BK z_d + L(y_d - Cz) with the held values constant."""
    n, ny = A.shape[0], C.shape[0]
    # the state (x, z, y_d, z_d) and its linear flow
    G = np.zeros((3 * n + ny, 3 * n + ny))
    G[:n, 2 * n + ny:] = -B @ K
    G[n:2 * n, n:2 * n] = A - L @ C
    G[:n, :n] = A
    G[n:2 * n, 2 * n:2 * n + ny] = L
    G[n:2 * n, 2 * n + ny:] = -B @ K
    # v = S w with w = (x, z, y_d, z_d)
    S = np.zeros_like(G)
    S[:n, :n] = np.eye(n)
    S[n:2 * n, :n], S[n:2 * n, n:2 * n] = -np.eye(n), np.eye(n)
    S[2 * n:2 * n + ny, :n], S[2 * n:2 * n + ny, 2 * n:2 * n + ny] = -C, np.eye(ny)
    S[2 * n + ny:, n:2 * n], S[2 * n + ny:, 2 * n + ny:] = -np.eye(n), np.eye(n)
    return np.asarray(S @ G @ np.linalg.inv(S))


def _V(X: tuple[np.ndarray, ...], T: float, so: float, sc: float, v: np.ndarray) -> float:
    """v' X(s_o, s_c) v, X bilinear on the (M + 1) x (M + 1) nodes, row-major (output timer first)."""
    M = math.isqrt(len(X)) - 1
    uo, uc = min(so / T, 1.0) * M, min(sc / T, 1.0) * M
    i, j = min(int(uo), M - 1), min(int(uc), M - 1)
    a, b = uo - i, uc - j

    def node(p: int, q: int) -> np.ndarray:
        return X[p * (M + 1) + q]

    Xs = ((1 - a) * (1 - b) * node(i, j) + a * (1 - b) * node(i + 1, j) + (1 - a) * b * node(i, j + 1)
          + a * b * node(i + 1, j + 1))
    return float(v @ Xs @ v)


def _run(model, cert, switches, v0, t_end, samples=5):  # type: ignore[no-untyped-def]
    """Exact simulation of the hybrid model of docs/time_regularised.md §1; returns the events
    (kind, time, V before, V after) and the flow segments (t0, V0, t1, V1)."""
    T = cert.rule.wait
    Fs = [_flow(sm.A, sm.B, sm.C, sm.K, sm.L) for sm in model.sampled]
    n, ny = model.sampled[0].A.shape[0], model.sampled[0].C.shape[0]
    dy, dz = slice(2 * n, 2 * n + ny), slice(2 * n + ny, 3 * n + ny)
    Cs = [sm.C for sm in model.sampled]
    so_, sc_ = cert.rule.sigma_o, cert.rule.sigma_c

    def q_o(p: int, v: np.ndarray) -> float:
        return float(v[dy] @ v[dy] - so_[p] ** 2 * (Cs[p] @ v[:n]) @ (Cs[p] @ v[:n]))

    def q_c(p: int, v: np.ndarray) -> float:
        z = v[:n] + v[n:2 * n]
        return float(v[dz] @ v[dz] - sc_[p] ** 2 * z @ z)

    events, flows = [], []
    t, so, sc, k = 0.0, 0.0, 0.0, 0
    p = switches[0][1]
    v = v0.copy()
    while t < t_end:
        t_sw = switches[k + 1][0] if k + 1 < len(switches) else t_end
        # the next instant to look at: a timer reaching T, the switch, or a step of T / 8
        cands = [t + T / 8, t_sw] + [t + T - s for s in (so, sc) if s < T]
        h = min(cands) - t
        Phi = sla.expm(Fs[p] * h)
        w = Phi @ v
        watch = [so >= T - 1e-12, sc >= T - 1e-12]
        fire = [watch[0] and q_o(p, w) > 0, watch[1] and q_c(p, w) > 0]
        if any(fire):
            lo, hi = 0.0, h
            while hi - lo > 1e-12:
                mid = 0.5 * (lo + hi)
                u = sla.expm(Fs[p] * mid) @ v
                if (fire[0] and q_o(p, u) > 0) or (fire[1] and q_c(p, u) > 0):
                    hi = mid
                else:
                    lo = mid
            h = hi
            w = sla.expm(Fs[p] * h) @ v
        ts = np.linspace(0.0, h, samples)
        Vs = [_V(cert.X[p], T, min(so + s, T), min(sc + s, T), sla.expm(Fs[p] * s) @ v) for s in ts]
        flows += [(t + ts[i], Vs[i], t + ts[i + 1], Vs[i + 1]) for i in range(samples - 1)]
        t, so, sc, v = t + h, min(so + h, T), min(sc + h, T), w
        if abs(t - t_sw) < 1e-12 and k + 1 < len(switches):
            before = _V(cert.X[p], T, so, sc, v)
            k += 1
            p = switches[k][1]
            v = v.copy()
            v[dy] = 0.0
            v[dz] = 0.0
            so = sc = 0.0
            events.append(("switch", t, before, _V(cert.X[p], T, so, sc, v)))
            continue
        for ch, (s, q, blk) in enumerate(((so, q_o, dy), (sc, q_c, dz))):
            if s >= T - 1e-12 and q(p, v) > -1e-14 * max(1.0, float(v @ v)):
                before = _V(cert.X[p], T, so, sc, v)
                v = v.copy()
                v[blk] = 0.0
                if ch == 0:
                    so = 0.0
                else:
                    sc = 0.0
                events.append(("send_o" if ch == 0 else "send_c", t, before, _V(cert.X[p], T, so, sc, v)))
    return events, flows


def test_lyapunov_inequalities_along_exact_trajectories(loop) -> None:  # type: ignore[no-untyped-def]
    """V_p decays at the verified rate along flows, transmissions do not raise it beyond kappa, switches beyond mu,
    on trajectories computed here with exact exponentials and the paper's resets."""
    model, cert = loop
    rng = np.random.default_rng(7)
    worst = {"flow": -math.inf, "send": -math.inf, "switch": -math.inf}
    n_send = 0
    for trial in range(3):
        v0 = rng.standard_normal(4)
        v0[2:] = 0.0
        dwell = 0.37 + 0.2 * trial
        sw = [(k * dwell, k % 2) for k in range(int(4.0 / dwell) + 1)]
        events, flows = _run(model, cert, sw, v0, 4.0)
        for t0, V0, t1, V1 in flows:
            worst["flow"] = max(worst["flow"], V1 / (V0 * math.exp(-cert.a * (t1 - t0))) - 1)
        for kind, _t, before, after in events:
            if kind == "switch":
                worst["switch"] = max(worst["switch"], after / (cert.mu * before) - 1)
            else:
                n_send += 1
                worst["send"] = max(worst["send"], after / (max(cert.kappa, 1.0) * before) - 1)
    assert n_send > 20, "the trajectories must exercise the triggered transmissions"
    assert worst["flow"] <= SLACK, worst
    assert worst["send"] <= SLACK, worst
    assert worst["switch"] <= SLACK, worst


def test_guaranteed_minimum_and_thresholds_in_simulation(loop) -> None:  # type: ignore[no-untyped-def]
    """certgen's simulator (each mode's own maps) never sends a channel twice within T, sends at least once
    after the wait (sigma > 0 trades some), and converges under the certified switching."""
    model, cert = loop
    fns = [sampled_functions(sm) for sm in model.sampled]
    dwell = max(1.01 * cert.tau_a_bound, 0.3)
    sw = [(k * dwell, k % 2) for k in range(int(10.0 / dwell) + 1)]
    run = simulate_time_regularised(fns, cert.rule, np.array([1.0]), np.array([0.0]), sw, 10.0, stop_ratio=0.0)
    for ev in (run.output_events, run.input_events):
        gaps = np.diff(ev)
        # triggered transmissions; switches restart the timer too, so gaps may only be longer than T
        assert len(ev) > 10
        assert float(np.min(gaps)) >= WAIT * (1 - 1e-9)
        assert float(np.mean(gaps)) > WAIT * 1.01, "with sigma > 0 some ticks after the wait must hold"
    assert run.final_ratio < 1e-2


def test_certgen_simulation_matches_the_exact_one(loop) -> None:  # type: ignore[no-untyped-def]
    """Event times of certgen's simulator (compiled flows, step-and-bisect) equal those of the exact simulation
    written here, to 1e-8 s, over two switches."""
    model, cert = loop
    fns = [sampled_functions(sm) for sm in model.sampled]
    sw = [(0.0, 0), (1.3, 1), (2.9, 0)]
    run = simulate_time_regularised(fns, cert.rule, np.array([0.8]), np.array([0.0]), sw, 4.0, stop_ratio=0.0)
    v0 = np.array([0.8, -0.8, 0.0, 0.0])
    events, _ = _run(model, cert, sw, v0, 4.0)
    mine_o = [t for k, t, *_ in events if k == "send_o"]
    mine_c = [t for k, t, *_ in events if k == "send_c"]
    assert len(mine_o) == len(run.output_events) and len(mine_c) == len(run.input_events)
    assert np.allclose(mine_o, run.output_events, atol=1e-8)
    assert np.allclose(mine_c, run.input_events, atol=1e-8)


def test_wait_beyond_hstar_is_refused(loop) -> None:  # type: ignore[no-untyped-def]
    """With sigma = 0 both channels send every T, in phase after a switch: a wait above the unstable mode's h*
    is the periodically sampled loop at that period, which diverges, so no certificate may exist."""
    model, _ = loop
    sm = model.sampled[0]
    hs = ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0]
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    c = certify_time_regularised(modes[:1], TrRule(1.1 * hs, (0.0,), (0.0,)), nodes=3)
    assert not c.ok
    assert "no timer-dependent quadratic Lyapunov function" in c.reason


def test_pipeline_certificate_verifies_and_tampering_fails(analysed: Certificate) -> None:
    rules = analysed.sampling.rules if analysed.sampling else []
    assert len(rules) == 1 and rules[0].kind == "time_regularised"
    r = rules[0]
    assert r.min_inter_event == WAIT and all(m.sigma_o == SIGMA for m in r.modes)
    assert r.communication is not None and r.communication.output_min is not None
    # guaranteed minimum / simulated minimum (the ratio): at most 1, and here exactly the wait
    assert WAIT / r.communication.output_min <= 1 + 1e-9
    loaded = load_spec(SPEC)
    model = build_model(loaded.spec)
    rep = verify_certificate(analysed, loaded, model)
    rows = [c for c in rep.claims if c.where.startswith("rule T =")]
    assert rows and all(c.status in ("passed", "proved") for c in rows)
    # a claimed rate above the verified one, or a perturbed matrix, must fail the re-check
    bad = r.model_copy(update={"decay_rate": r.decay_rate * 1.5})
    X = [[list(map(list, m)) for m in row] for row in r.lyapunov]
    X[0][5][0][0] *= 0.5
    worse = r.model_copy(update={"lyapunov": X})
    for rr in (bad, worse):
        s = analysed.sampling.model_copy(update={"rules": [rr]}) if analysed.sampling else None
        rep2 = verify_certificate(analysed.model_copy(update={"sampling": s}), loaded, model)
        assert any(c.status == "failed" for c in rep2.claims if c.where.startswith("rule T ="))


def test_cli_rule_options(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["analyze", str(SPEC), "--no-compare", "--rule", "time-regularised", "--period", "0.2",
                              "--sigma", "0.1", "-o", str(tmp_path), "--format", "json,code"])
    assert res.exit_code == 0, res.output
    assert "Time-regularised rule: each channel waits T = 0.2 s" in res.output
    data = json.loads((tmp_path / "scalar_two_mode.json").read_text())
    assert data["sampling"]["rules"][0]["kind"] == "time_regularised"
    assert "class TimeRegularisedRule" in (tmp_path / "scalar_two_mode_rule.py").read_text()
    for args, what in ((["--rule", "hourly", "--period", "1"], "--rule takes"),
                       (["--rule", "periodic"], "needs --period"),
                       (["--rule", "periodic", "--period", "0.1", "--sigma", "0.2"], "--sigma"),
                       (["--period", "0.1"], "describe a rule given with --rule"),
                       (["--rule", "petc", "--period", "-1"], "positive")):
        bad = runner.invoke(app, ["analyze", str(SPEC), "--no-compare", *args])
        assert bad.exit_code == 2 and what in bad.output, (args, bad.output)
    # a rule that does not certify is a failed claim, as a proposed tau_a is: exit 1, with the mode and h*
    slow = runner.invoke(app, ["analyze", str(SPEC), "--no-compare", "--rule", "periodic", "--period", "0.6"])
    assert slow.exit_code == 1, slow.output
    assert "mode unstable: no clock-dependent quadratic Lyapunov function at h = 0.6 s" in slow.output
    assert "h* by monodromy: unstable 0.4714 s" in slow.output
    cascade = Path(__file__).parents[1] / "specs" / "dwell_pair_2.yaml"
    bad = runner.invoke(app, ["analyze", str(cascade), "--no-compare", "--rule", "periodic", "--period", "0.1"])
    assert bad.exit_code == 2 and "--rule" in bad.output and "cascade" in bad.output


# ------------------------------------------------------------------------------- emitted sources

def _sq(v: list[float], w: list[float]) -> float:
    """sum (v - w)^2 left to right (as the rule prescribes)."""
    out = 0.0
    for a, b in zip(v, w, strict=True):
        out = out + (a - b) * (a - b)
    return out


def _reference(rule, mode, steps):  # type: ignore[no-untyped-def]
    """The rule written from docs/time_regularised.md §1: decisions per step (t, y, z) and at switches."""
    T = rule.h
    y_d, z_d, t_o, t_c, out = None, None, None, None, []
    for op in steps:
        if op[0] == "init" or op[0] == "switch":
            _, mode, t, y, z = op
            y_d, z_d, t_o, t_c = list(y), list(z), t, t
            out.append(("S", mode, 3))
            continue
        _, t, y, z = op
        m = rule.modes[mode]
        so = t - t_o >= T and _sq(y, y_d) > m.sigma_o ** 2 * _sq(y, [0.0] * len(y))
        sc = t - t_c >= T and _sq(z, z_d) > m.sigma_c ** 2 * _sq(z, [0.0] * len(z))
        if so:
            y_d, t_o = list(y), t
        if sc:
            z_d, t_c = list(z), t
        out.append(("T", mode, int(so) + 2 * int(sc)))
    return out


def _steps(seed: int = 3) -> list[tuple[object, ...]]:
    rng = np.random.default_rng(seed)
    steps: list[tuple[object, ...]] = [("init", 0, 0.0, [1.0], [0.5])]
    t = 0.0
    for k in range(400):
        t = round(t + float(rng.choice([0.01, 0.05, 0.2, 0.0])), 12)
        if k % 97 == 96:
            steps.append(("switch", int(rng.integers(0, 2)), t, [float(rng.normal())], [float(rng.normal())]))
        else:
            steps.append(("step", t, [float(rng.normal())], [float(rng.normal())]))
    return steps


def _python_trace(src: str, steps):  # type: ignore[no-untyped-def]
    ns: dict[str, object] = {}
    exec(compile(src, "rule.py", "exec"), ns)  # noqa: S102 - our own emitted module under test
    cls = ns["TimeRegularisedRule"]
    out, r, mode = [], None, 0
    for op in steps:
        if op[0] == "init":
            r = cls(op[1], op[2], op[3], op[4])  # type: ignore[operator]
            mode = op[1]
            out.append(("S", mode, 3))
        elif op[0] == "switch":
            r.switch(op[1], op[2], op[3], op[4])  # type: ignore[union-attr]
            mode = op[1]
            out.append(("S", mode, 3))
        else:
            so, sc = r.step(op[1], op[2], op[3])  # type: ignore[union-attr]
            out.append(("T", mode, int(so) + 2 * int(sc)))
    return out


DRIVER = r"""
#include <stdio.h>
int main(void) {
    double y_d[1], z_d[1], y[1], z[1], t;
    int op, mode = 0, out;
    certgen_tr r;
    while (scanf("%d", &op) == 1) {
        if (op == 0 || op == 1) {
            if (scanf("%d %lf %lf %lf", &mode, &t, &y[0], &z[0]) != 4) return 2;
            if (op == 0) { y_d[0] = y[0]; z_d[0] = z[0]; if (certgen_tr_init(&r, mode, t, y_d, 1, z_d, 1)) return 3; }
            else if (certgen_tr_switch(&r, mode, t, y, z)) return 3;
            printf("S %d 3\n", mode);
        } else {
            if (scanf("%lf %lf %lf", &t, &y[0], &z[0]) != 3) return 2;
            out = certgen_tr_step(&r, t, y, z);
            printf("T %d %d\n", r.mode, out);
        }
    }
    return 0;
}
"""


def test_emitted_python_and_c_agree_with_the_rule(analysed: Certificate, tmp_path: Path) -> None:
    """The emitted module and the C unit take the decisions of the rule as written in the docs, step by step,
    on a recorded sequence with waits, thresholds and switches; the C builds with -Wall -Wextra -Werror."""
    assert analysed.sampling is not None
    rule = analysed.sampling.rules[0]
    steps = _steps()
    ref = _reference(rule, 0, steps)
    sent = [d for k, _m, d in ref if k == "T"]
    assert 0 < sum(d & 1 for d in sent) < len(sent), "the sequence must exercise both outcomes of the sensor"
    assert _python_trace(tr_python(analysed, rule), steps) == ref
    with pytest.raises(ValueError, match="tr_python"):
        petc_python(analysed, rule)
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    c = tmp_path / "tr.c"
    c.write_text(tr_c(analysed, rule) + DRIVER)
    exe = tmp_path / "tr"
    res = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", str(c), "-o", str(exe)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = []
    for op in steps:
        if op[0] in ("init", "switch"):
            lines.append(f"{0 if op[0] == 'init' else 1} {op[1]} {op[2]!r} {op[3][0]!r} {op[4][0]!r}")
        else:
            lines.append(f"2 {op[1]!r} {op[2][0]!r} {op[3][0]!r}")
    out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True,
                         timeout=30).stdout.split("\n")
    got = [(k, int(m), int(d)) for k, m, d in (ln.split() for ln in out if ln)]
    assert got == ref


def test_parallel_rule_search_gives_the_same_certificate_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The default analysis searches the recommended rule in a child process (forked from the fork server) beside
    the comparisons; the
    certificate's JSON is byte for byte that of the in-process search (CERTGEN_PARALLEL=0), and the search did run
    in the child (the parent's memo of rule searches did not grow)."""
    import os

    from certgen.pipeline import rules as rules_mod

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: the search stays in this process")
    monkeypatch.setattr(rules_mod, "_MEMO", {})
    monkeypatch.setenv("CERTGEN_PARALLEL", "1")
    par = analyze(SPEC, Options(points=500, parallel=True))
    assert not rules_mod._MEMO, "the parallel path must not search in this process"
    monkeypatch.setenv("CERTGEN_PARALLEL", "0")
    ser = analyze(SPEC, Options(points=500, parallel=True))
    assert rules_mod._MEMO
    assert par.sampling is not None and par.sampling.rules
    assert par.model_dump_json() == ser.model_dump_json()
