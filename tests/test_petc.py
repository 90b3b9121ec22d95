"""Fixed-rate rules (docs/petc.md): the certificate's inequalities along independent simulations, h* brackets,
the recommended rule's policy, and verify's re-check of a stored rule.

Tolerances: V is compared along trajectories with a relative slack of 1e-7 (the integrator's rtol is 1e-10 and
the matrices are verified with 1e-9 margins)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from certgen.bounds import periodic_sampling as ps
from certgen.bounds.petc import PetcRule, certify_petc, petc_modes
from certgen.model.core import build_model, sampled_functions
from certgen.pipeline.rules import H_FRACTIONS, RULE_FACTOR, recommended_rule
from certgen.spec.load import load_spec
from tests.helpers import SPECS

SLACK = 1e-7


def _model(name: str):  # type: ignore[no-untyped-def]
    return build_model(load_spec(SPECS / name).spec)


def _V(X: list[np.ndarray], h: float, s: float, v: np.ndarray) -> float:
    """v' X(s) v with X piecewise linear on the nodes i h / M (written here, not imported)."""
    M = len(X) - 1
    u = min(max(s / h * M, 0.0), float(M))
    i = min(int(math.floor(u)), M - 1)
    th = u - i
    Xs = (1 - th) * X[i] + th * X[i + 1]
    return float(v @ Xs @ v)


def _coords(C: np.ndarray, x: np.ndarray, z: np.ndarray, yd: np.ndarray, zd: np.ndarray) -> np.ndarray:
    return np.concatenate([x, z - x, yd - C @ x, zd - z])


@pytest.fixture(scope="module")
def zt_linear():  # type: ignore[no-untyped-def]
    model = _model("zhang_tanwani_2019_linear.yaml")
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    cert = certify_petc(modes, PetcRule(0.15, (0.0, 0.0), (0.0, 0.0)), nodes=6)
    assert cert.ok, cert.reason
    return model, cert


def _run(model, cert, switch_times, modes_seq, x0, t_end, samples=7):  # type: ignore[no-untyped-def]
    """Simulate the periodically sampled loop with the raw maps; record V before/after ticks and switches and
    along the flow. Returns the list of (kind, before, after, elapsed)."""
    h = cert.rule.h
    fns = [sampled_functions(sm) for sm in model.sampled]
    Cs = [sm.C for sm in model.sampled]
    n = model.n_c
    x, z = np.array(x0, float), np.zeros(n)
    p = modes_seq[0]
    yd, zd = fns[p].h(x), z.copy()
    t, k, si = 0.0, 1, 1
    out = []
    while t < t_end - 1e-12:
        t_tick = k * h
        t_sw = switch_times[si] if si < len(switch_times) else math.inf
        t_next = min(t_tick, t_sw, t_end)
        fn = fns[p]
        ud = fn.k(zd)

        def rhs(_t, s, fn=fn, ud=ud, yd=yd):  # type: ignore[no-untyped-def]
            return np.concatenate([fn.f(s[:n], ud), fn.fo(s[n:], ud, yd)])

        sol = solve_ivp(rhs, (t, t_next), np.concatenate([x, z]), method="DOP853", rtol=1e-10, atol=1e-13,
                        dense_output=True)
        clock0 = t - (k - 1) * h
        X = cert.X[p]
        v0 = _coords(Cs[p], x, z, yd, zd)
        V0 = _V(list(X), h, clock0, v0)
        for tt in np.linspace(t, t_next, samples)[1:]:
            w = sol.sol(tt)
            V1 = _V(list(X), h, clock0 + tt - t, _coords(Cs[p], w[:n], w[n:], yd, zd))
            out.append(("flow", V0, V1, tt - t))
        x, z = sol.y[:n, -1].copy(), sol.y[n:, -1].copy()
        t = t_next
        clock = t - (k - 1) * h
        before = _V(list(X), h, clock, _coords(Cs[p], x, z, yd, zd))
        if t == t_sw:
            q = modes_seq[si]
            si += 1
            yd, zd = fns[q].h(x), z.copy()
            after = _V(list(cert.X[q]), h, clock, _coords(Cs[q], x, z, yd, zd))
            out.append(("switch", before, after, 0.0))
            p = q
        elif t == t_tick:
            k += 1
            yd, zd = fns[p].h(x), z.copy()
            after = _V(list(X), h, 0.0, _coords(Cs[p], x, z, yd, zd))
            out.append(("tick", before, after, 0.0))
    return out


def _assert_inequalities(cert, rec) -> None:  # type: ignore[no-untyped-def]
    kinds = {r[0] for r in rec}
    assert {"flow", "tick"} <= kinds
    a_flow = cert.a + max(0.0, math.log(cert.kappa)) / cert.rule.h  # the flow rate before the tick allowance
    for kind, b, a, dt in rec:
        if kind == "flow":
            assert a <= b * math.exp(-a_flow * dt) * (1 + SLACK) + 1e-300, (kind, b, a, dt)
        elif kind == "tick":
            assert a <= cert.kappa * b * (1 + SLACK), (kind, b, a)
        else:
            assert a <= cert.mu * b * (1 + SLACK), (kind, b, a)


def test_linear_rule_inequalities_hold_along_an_independent_simulation(zt_linear) -> None:  # type: ignore[no-untyped-def]
    model, cert = zt_linear
    # switches off the tick grid, one of them inside the first tick interval
    rec = _run(model, cert, [0.0, 0.07, 1.33, 2.9], [0, 1, 0, 1], [0.6, -0.8], 4.0)
    assert any(r[0] == "switch" for r in rec)
    _assert_inequalities(cert, rec)


def test_nonlinear_rule_inequalities_hold_with_the_true_maps() -> None:
    model = _model("zhang_tanwani_2019.yaml")
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    cert = certify_petc(modes, PetcRule(0.1, (0.0, 0.0), (0.0, 0.0)), nodes=6)
    assert cert.ok, cert.reason
    # mode 2 is nonlinear (sat, abs): large states exercise the enclosure away from its linearisation
    rec = _run(model, cert, [0.0, 0.55, 2.05, 3.3], [1, 0, 1, 0], [3.0, -2.0], 4.0)
    _assert_inequalities(cert, rec)


def test_rule_beyond_hstar_is_not_certified_and_half_of_it_is() -> None:
    model = _model("tabuada_observer.yaml")
    sm = model.sampled[0]
    hs = ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0]
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    # the discrete-time loop at 1.05 h* has spectral radius > 1: no Lyapunov function of any kind exists
    assert not certify_petc(modes, PetcRule(1.05 * hs, (0.0,), (0.0,)), nodes=6).ok
    good = certify_petc(modes, PetcRule(0.5 * hs, (0.0,), (0.0,)), nodes=6)
    assert good.ok and good.tau_a_bound == 0.0 and good.a > 0


def test_tampered_matrices_change_the_verified_numbers(zt_linear) -> None:  # type: ignore[no-untyped-def]
    from certgen.bounds.petc import verify

    model, cert = zt_linear
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    v = verify(modes, cert.rule, cert.X, cert.tau)
    assert v.a == pytest.approx(cert.a, rel=0, abs=0) and v.bound == cert.tau_a_bound
    X = [list(row) for row in cert.X]
    X[1][3] = X[1][3] * 0.5  # one node matrix of mode 2 halved: the flow or switch condition must suffer
    bad = verify(modes, cert.rule, X, cert.tau)
    assert bad.bound > cert.tau_a_bound * 1.01 or not math.isfinite(bad.bound)


@pytest.mark.parametrize("name", ["zhang_tanwani_2019_linear.yaml", "tabuada_observer.yaml",
                                  "sampled_double_integrator.yaml"])
def test_recommended_rule_is_between_a_tenth_of_hstar_and_hstar(name: str) -> None:
    model = _model(name)
    hs = min(ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0] for sm in model.sampled)
    rules, note = recommended_rule(model, None, None, hs)
    assert rules, note
    r = rules[0]
    assert 0.1 * hs <= r.h <= hs
    assert r.min_inter_event == r.h
    # the policy: the largest fraction that certifies (no target here), so the fraction above it failed
    f = r.h / hs
    assert any(abs(f - g) < 1e-12 for g in H_FRACTIONS)
    # issue #14: guaranteed minimum / simulated minimum of triggered events in [0.1, 1] on both channels
    # (1 + 1e-9: the simulated ticks k h carry rounding of a few ulps of the tick times)
    com = r.communication
    assert com is not None and com.converged
    for sim_min in (com.output_min, com.input_min):
        assert sim_min is not None
        assert 0.1 <= r.min_inter_event / sim_min <= 1 + 1e-9
        if name == "tabuada_observer.yaml":
            assert r.min_inter_event / sim_min >= 0.5  # issue #14, the Tabuada observer spec


@pytest.mark.parametrize("name, event_bound", [("zhang_tanwani_2019.yaml", 2.6), ("sampled_regional.yaml", 5.2e-5)])
def test_nonlinear_specs_rule_lies_between_a_tenth_of_hstar_and_every_hstar_p(name: str, event_bound: float) -> None:
    """Issue #14 on the shipped specs with a nonlinear mode: h <= h*_p for every mode (exact for the linear
    modes, the simulated estimate for the nonlinear ones) and h >= 0.1 min_p h*_p; guaranteed / simulated
    minimum in [0.1, 1] on both channels. (The same arguments as the policy test below, so that the paper
    example's search is served by the in-process memo.)"""
    from certgen.bounds.periodic_sampling import hstar_per_mode
    from certgen.model.core import sampled_functions
    from certgen.simulate.fixed_rate import hstar_estimate

    model = _model(name)
    rules, note = recommended_rule(model, event_bound, None, None)
    assert rules, note
    r = rules[0]
    exact = hstar_per_mode(model)
    hs = {sm.name: exact[sm.name] if exact[sm.name] is not None else hstar_estimate(sampled_functions(sm), model.n_c)
          for sm in model.sampled}
    assert all(v is not None for v in hs.values()), hs
    known = [v for v in hs.values() if v is not None]
    assert 0.1 * min(known) <= r.h <= min(known), (r.h, hs)
    assert r.min_inter_event == r.h
    com = r.communication
    assert com is not None and com.converged
    for sim_min in (com.output_min, com.input_min):
        assert sim_min is not None
        assert 0.1 <= r.min_inter_event / sim_min <= 1 + 1e-9


def test_policy_respects_the_target_factor() -> None:
    model = _model("zhang_tanwani_2019.yaml")
    event_bound = 2.6
    rules, note = recommended_rule(model, event_bound, None, None)
    assert rules, note
    assert rules[0].tau_a_bound <= RULE_FACTOR * event_bound
    # the unconditional line of issue #15: a bound <= 10 s with h >= 0.037 h* (h* of mode 1 = 0.480 s)
    assert rules[0].tau_a_bound <= 10.0 and rules[0].h >= 0.037 * 0.480


def test_periodic_rule_agrees_with_the_exact_periodic_certificate_in_kind() -> None:
    """Both analyses certify the same loop at the same h; the clock-restart certificate (expm-based) and the
    fixed-clock one (piecewise-linear X) differ, but neither may certify where the loop is unstable, and the
    fixed-clock bound is finite wherever the loop is stable at 0.5 h*."""
    model = _model("zhang_tanwani_2019_linear.yaml")
    hs = min(ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0] for sm in model.sampled)
    modes = petc_modes(model)
    assert not isinstance(modes, str)
    c = certify_petc(modes, PetcRule(0.5 * hs, (0.0, 0.0), (0.0, 0.0)), nodes=6)
    assert c.ok and math.isfinite(c.tau_a_bound) and c.tau_a_bound > 0
    # monodromy of each mode at that h: stable (spectral radius < 1), as the certificate implies
    for sm in model.sampled:
        lm = ps.loop_matrices(sm.A, sm.B, sm.C, sm.K, sm.L)
        assert ps.spectral_radius(lm.S @ sla.expm(lm.F * 0.5 * hs) @ lm.T) < 1


def _raw_monodromy(model, h: float, w, restart: bool = False) -> float:  # type: ignore[no-untyped-def]
    """One period of a bracket's witness signal on (x, z, y_d, z_d) with the spec's matrices (written here,
    not through certgen's coordinates): x' = Ax - BK z_d, z' = Az - BK z_d + L(y_d - Cz); at a tick and at a
    switch y_d := C x and z_d := z (C of the mode entered); the clock runs through the switches, or restarts at
    them with ``restart``."""
    sms = {sm.name: sm for sm in model.sampled}
    n, ny = model.n_c, model.sampled[0].C.shape[0]
    N = 3 * n + ny

    def G(sm):  # type: ignore[no-untyped-def]
        M = np.zeros((N, N))
        BK = sm.B @ sm.K
        M[:n, :n], M[:n, 2 * n + ny:] = sm.A, -BK
        M[n:2 * n, n:2 * n] = sm.A - sm.L @ sm.C
        M[n:2 * n, 2 * n:2 * n + ny], M[n:2 * n, 2 * n + ny:] = sm.L, -BK
        return M

    def sample(sm):  # type: ignore[no-untyped-def]
        S = np.eye(N)
        S[2 * n:2 * n + ny, :] = 0.0
        S[2 * n:2 * n + ny, :n] = sm.C
        S[2 * n + ny:, :] = 0.0
        S[2 * n + ny:, n:2 * n] = np.eye(n)
        return S

    Phi = np.eye(N)
    clock = w.phase
    seq = [sms[w.modes[0]], sms[w.modes[1]]]
    for k in range(2):
        sm, left = seq[k], w.dwells[k]
        while left > 1e-12:
            step = min(h - clock, left)
            Phi = sla.expm(G(sm) * step) @ Phi
            clock, left = clock + step, left - step
            if clock >= h - 1e-12:
                Phi = sample(sm) @ Phi
                clock = 0.0
        Phi = sample(seq[(k + 1) % 2]) @ Phi
        if restart:
            clock = 0.0
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


@pytest.mark.parametrize("name", ["zhang_tanwani_2019_linear.yaml", "sampled_double_integrator.yaml"])
def test_rule_bracket_signals_destabilise_the_raw_loop_and_stay_below_the_bound(name: str) -> None:
    """The lower end of the recommended rule's bracket (docs/petc.md §7): each witness destabilises the loop
    written here from the spec's matrices (spectral radius > 1, equal to the stored one to 1e-8), is admissible
    at its bound, and lies below the rule's certified bound (a witness above it would refute the certificate)."""
    from certgen.bounds.dwell import signal_adt

    model = _model(name)
    hs = min(ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0] for sm in model.sampled)
    rules, note = recommended_rule(model, None, None, hs, 1.0)
    assert rules, note
    r = rules[0]
    if name.startswith("zhang"):
        assert {w.n0 for w in r.lower} == {1.0, None}, r.lower_note
    for w in r.lower:
        rho = _raw_monodromy(model, r.h, w)
        assert rho > 1 + 1e-9 and rho == pytest.approx(w.rho, rel=1e-8)
        adm = signal_adt(w.dwells, w.n0) if w.n0 is not None else 0.5 * sum(w.dwells)
        assert adm == pytest.approx(w.bound, rel=1e-12)
        assert w.bound < r.tau_a_bound
    assert r.lower_note


def test_rule_bracket_is_reported_absent_where_it_is_not_exact() -> None:
    one, _ = recommended_rule(_model("tabuada_observer.yaml"), None, None, None)
    assert one and not one[0].lower and "one mode" in one[0].lower_note
    nonlinear, _ = recommended_rule(_model("zhang_tanwani_2019.yaml"), 2.6, None, None)
    assert nonlinear and not nonlinear[0].lower and "nonlinear" in nonlinear[0].lower_note


def test_periodic_samplers_brackets_destabilise_the_raw_loop_with_the_clock_restarted() -> None:
    """The certified periodic samplers of sampling.periodic (clock restarted at each switch) carry destabilising
    signals of that loop: recomputed here on (x, z, y_d, z_d) with the clock restarted at the switches, spectral
    radius > 1 and equal to the stored one, and every witness below the sampler's certified bound."""
    from certgen.pipeline.sampled import periodic_baseline

    model = _model("zhang_tanwani_2019_linear.yaml")
    pb = periodic_baseline(model, certify=True, n0=1.0)
    assert pb.certified
    for per in pb.certified:
        assert {w.n0 for w in per.lower} == {1.0, None}, per.h
        for w in per.lower:
            assert w.phase == 0.0
            rho = _raw_monodromy(model, per.h, w, restart=True)
            assert rho > 1 + 1e-9 and rho == pytest.approx(w.rho, rel=1e-8)
            assert w.bound < per.tau_a_bound


class _Threshold:
    """A RuleLmi whose step is feasible iff a <= t (a monotone oracle); the solution is the rate itself."""

    def __init__(self, t: float) -> None:
        self.t, self.solves, self.failed = t, 0, 0

    def solve(self, a: float, mu: float) -> float | None:
        self.solves += 1
        return a if a <= self.t else None


def _per_mode_ceiling(o: _Threshold, steps: int) -> float:
    """The per-mode search of certify_petc before the joint one (written out here): doubling from 0.5 up to 1e3,
    then ``steps`` halvings; the largest feasible rate found."""
    lo, hi = 0.0, 0.5
    while hi < 1e3:
        if o.solve(hi, 1.0) is None:
            break
        lo, hi = hi, 2 * hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if o.solve(mid, 1.0) is None:
            hi = mid
        else:
            lo = mid
    return lo


@pytest.mark.parametrize("seed", range(40))
def test_joint_ceiling_is_the_minimum_of_the_per_mode_ceilings(seed: int) -> None:
    """On monotone oracles the joint rate-ceiling search returns exactly min_p of the per-mode searches' answers
    (compared with ==: the same grid point), in no more solves than the per-mode searches together."""
    import random

    from certgen.bounds.petc import _joint_ceiling

    rng = random.Random(seed)
    n = rng.randint(2, 4)
    # thresholds from below the first grid step to past the doubling's end (1e3), equal ones included
    ts = [rng.choice([0.01, 0.3, 0.5, 0.7, 1.0, 2.5, 7.0, 600.0, 5e3, rng.uniform(0, 20)]) for _ in range(n)]
    steps = rng.randint(0, 5)
    singles = [_Threshold(t) for t in ts]
    per_mode = [_per_mode_ceiling(o, steps) for o in singles]
    joint = [_Threshold(t) for t in ts]
    got = _joint_ceiling(joint, steps)
    assert got == min(per_mode)
    assert sum(o.solves for o in joint) <= sum(o.solves for o in singles)
