"""The fixed-rate rule on a spec with a declared region (docs/petc.md §8): its regional claim, checked with
code that shares nothing with certgen's but the rule's stored matrices.

* containment: the extreme point of {v'X_p(s_i)v = c*} along every bounded coordinate lies in the box, and at
  the limiting node it touches the box (1e-6 relative): the level is the largest;
* invariance: the true cubic loop of specs/sampled_regional.yaml, written out here, sampled every h on one
  clock that runs through switches, with random dwells, from initial states on the boundary of the certified
  initial set, stays in {V <= c*} (1e-6 relative, rtol 1e-10) and in the box;
* certgen verify proves the stored level exactly and fails one 1 % too large; a time-regularised rule is refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from certgen.certificate import FixedRateRule
from certgen.model.core import build_model
from certgen.pipeline.options import RuleRequest
from certgen.pipeline.rules import recommended_rule, requested_rule
from certgen.spec.load import load_spec
from tests.helpers import SPECS

SPEC = SPECS / "sampled_regional.yaml"
BOX = {"x1": 1.0, "x2": 1.0, "e1": 0.5, "e2": 0.5, "dy1": 0.2, "dz1": 0.2, "dz2": 0.2}
NAMES = ["x1", "x2", "e1", "e2", "dy1", "dz1", "dz2"]  # v = (x, e, d_y, d_z)


@pytest.fixture(scope="module")
def rule() -> FixedRateRule:
    model = build_model(load_spec(SPEC).spec)
    rules, note = recommended_rule(model, 5.2e-5, None, None)
    assert rules, note
    return rules[0]


def _X(r: FixedRateRule, p: int, s: float) -> np.ndarray:
    """X_p(s), piecewise linear on the nodes i h / M (written here)."""
    nodes = [np.asarray(x) for x in r.lyapunov[p]]
    M = len(nodes) - 1
    u = min(max(s / r.h * M, 0.0), float(M))
    i = min(int(math.floor(u)), M - 1)
    t = u - i
    return (1 - t) * nodes[i] + t * nodes[i + 1]


def test_the_rule_is_regional_and_its_level_is_the_largest_inside_the_box(rule: FixedRateRule) -> None:
    assert rule.region is not None and rule.region.statement.startswith("REGIONAL")
    c = rule.region.level
    touch = 0.0
    for row in rule.lyapunov:
        for Xi in row:
            Xinv = np.linalg.inv(np.asarray(Xi))
            for j, name in enumerate(NAMES):
                # the extreme point along coordinate j of {v'Xv = c}: v = sqrt(c / Xinv_jj) Xinv e_j
                v = math.sqrt(c / Xinv[j, j]) * Xinv[:, j]
                assert all(abs(v[k]) <= BOX[n] * (1 + 1e-9) for k, n in enumerate(NAMES))
                touch = max(touch, abs(v[j]) / BOX[name])
    assert touch == pytest.approx(1.0, rel=1e-6)
    # the initial level leaves room for one switch (N0 = 1) and the tick gain
    assert rule.region.initial_level <= c / (max(rule.jump_gain, 1.0) * max(rule.tick_gain, 1.0)) * (1 + 1e-12)


def _field(_t: float, xi: np.ndarray, mode: int, yd: float, zd: np.ndarray) -> np.ndarray:
    """(x, z) of specs/sampled_regional.yaml, written out: the observer and the controller see the held values."""
    x1, x2, z1, z2 = xi
    u = -zd[0] - 2.0 * zd[1]
    if mode == 0:  # cubic
        return np.array([x2, -x1 + 0.2 * x1**3 + u, z2 + 3 * (yd - z1), -z1 + 0.2 * yd**3 + u + 2 * (yd - z1)])
    return np.array([x2, -x1 + u, z2 + 3 * (yd - z1), -z1 + u + 2 * (yd - z1)])


def test_solutions_from_the_initial_set_stay_in_the_sublevel_set_and_the_box(rule: FixedRateRule) -> None:
    assert rule.region is not None and rule.kind == "periodic"
    h, c, init = rule.h, rule.region.level, rule.region.initial_level
    rng = np.random.default_rng(7)
    worst = 0.0
    for run in range(6):
        ang = 2 * math.pi * (run + 0.5) / 6
        x0 = np.array([math.cos(ang), math.sin(ang)])
        e0 = 0.3 * np.array([math.sin(ang), -math.cos(ang)])
        v0 = np.concatenate([x0, e0, [0.0], [0.0, 0.0]])
        mode, s0 = run % 2, rng.uniform(0, h)  # any phase of the clock at t = 0
        top = max(float(v0 @ np.asarray(X) @ v0) for X in rule.lyapunov[mode])
        v0 *= math.sqrt(0.999 * init / top)
        xi = np.concatenate([v0[:2], v0[:2] + v0[2:4]])  # (x, z), z = x + e
        yd, zd = float(xi[0]), xi[2:4].copy()
        t, T = 0.0, 8.0
        next_tick, next_switch = h - s0, rng.uniform(0.05, 0.6)
        while t < T:
            t1 = min(next_tick, next_switch, T)
            sol = solve_ivp(_field, (t, t1), xi, args=(mode, yd, zd), rtol=1e-10, atol=1e-13, dense_output=True)
            for tau in np.linspace(t, t1, 12):
                w = sol.sol(tau)
                v = np.concatenate([w[:2], w[2:4] - w[:2], [yd - w[0]], zd - w[2:4]])
                for k, n in enumerate(NAMES):
                    assert abs(v[k]) <= BOX[n], (run, tau, n, v[k])
                s = (tau + s0) % h if tau < next_tick else h
                worst = max(worst, float(v @ _X(rule, mode, s) @ v) / c)
            xi, t = sol.y[:, -1], t1
            if t1 == next_switch:
                mode, next_switch = 1 - mode, t1 + rng.uniform(0.05, 0.6)
                yd, zd = float(xi[0]), xi[2:4].copy()  # a switch sends both channels; the clock runs on
            if t1 == next_tick:
                yd, zd = float(xi[0]), xi[2:4].copy()
                next_tick += h
    assert worst <= 1 + 1e-6
    assert worst > 0.3 * init / c  # the runs started near the initial set's boundary, not at the origin


def test_a_requested_time_regularised_rule_on_a_region_is_refused() -> None:
    model = build_model(load_spec(SPEC).spec)
    rules, note = requested_rule(model, RuleRequest(kind="time_regularised", period=0.1, sigma=0.0), None)
    assert not rules and "global only" in note


def test_verify_fails_a_regional_level_one_percent_too_large() -> None:
    from certgen.check.verify import verify_certificate
    from certgen.pipeline import Options, analyze

    loaded = load_spec(SPEC)
    model = build_model(loaded.spec)
    cert = analyze(SPEC, Options(points=500, compare=False, rule=RuleRequest(kind="periodic", period=0.3,
                                                                               sigma=0.0)))
    assert cert.sampling is not None and cert.sampling.rules, cert.sampling and cert.sampling.rules_note
    name = "fixed-rate rule: {v'X_p(s)v <= level} inside the box at every clock node"

    def status(c: object) -> set[str]:
        return {k.status for k in verify_certificate(c, loaded, model).claims  # type: ignore[arg-type]
                if k.name == name}

    assert status(cert) == {"proved"}  # exact LDL^T at every node
    r = cert.sampling.rules[0]
    assert r.region is not None
    bad = r.model_copy(update={"region": r.region.model_copy(update={"level": r.region.level * 1.01})})
    tampered = cert.model_copy(update={"sampling": cert.sampling.model_copy(update={"rules": [bad]})})
    assert status(tampered) == {"failed"}
    # the default rule must be the rule it names: a period that is not the certified one fails
    d = cert.sampling.default_rule
    assert d is not None and d.source == "sampling.rules[0]" and d.period == r.h and d.regional
    wrong = cert.model_copy(update={"sampling": cert.sampling.model_copy(
        update={"default_rule": d.model_copy(update={"period": r.h * 1.01})})})
    named = "default rule is the rule it names, with its period, bound and guaranteed minima"
    assert {k.status for k in verify_certificate(cert, loaded, model).claims if k.name == named} == {"proved"}
    assert {k.status for k in verify_certificate(wrong, loaded, model).claims if k.name == named} == {"failed"}


def test_a_rounding_level_bound_is_said_to_be_one(rule: FixedRateRule) -> None:
    from certgen.report.rule import fixed_rate_text

    # a switch gain of 1 + 1e-9 (what the target 3 x the min-bound search's 5.2e-5 s gave on this spec)
    tiny = rule.model_copy(update={"jump_gain": 1.0 + 1e-9, "tau_a_bound": 3.1e-9})
    assert "rounding-level" in fixed_rate_text([tiny], rule.selection)
    assert "rounding-level" not in fixed_rate_text([rule.model_copy(update={"jump_gain": 3.5})], rule.selection)
