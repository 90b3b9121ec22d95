"""The tightest certified bound (issue 8): min-bound objective, exact proofs, periodic lower bound."""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from certgen.numeric import exact as X
from certgen.pipeline import Options, analyze
from tests.helpers import SPECS

CASCADES = sorted(SPECS.glob("cascade_*.yaml"))
ALL = sorted(SPECS.glob("*.yaml"))


@pytest.fixture(scope="module")
def certs():
    return {p.stem: analyze(p, Options(points=1000, rules=False)) for p in ALL}  # rules: test_petc.py


@pytest.mark.parametrize("spec", [p.stem for p in ALL])
def test_periodic_lower_bound_never_exceeds_the_certified_bound(certs, spec):
    c = certs[spec]
    assert c.verdict == "certified", c.reasons
    if c.tau_a_periodic_lower is not None:
        assert c.tau_a_periodic_lower <= c.tau_a_bound


@pytest.mark.parametrize("spec", [p.stem for p in CASCADES])
def test_min_bound_is_never_worse_than_fixed_q(certs, spec):
    c = certs[spec]
    assert c.objective == "min-bound"
    fixed = [b for b in c.bounds if b.objective == "lyapunov"]
    assert fixed and fixed[0].tau_a_bound is not None
    assert c.tau_a_bound <= fixed[0].tau_a_bound * (1 + 1e-9)


@pytest.mark.parametrize("spec", [p.stem for p in CASCADES if "f_c:" not in p.read_text()])
def test_linear_cascade_bounds_are_proved_exactly(certs, spec):
    c = certs[spec]
    exact = [ch for ch in c.checks if ch.method == "exact"]
    assert exact and all(ch.status == "proved" for ch in exact)
    assert any(b.status == "proved" and b.tau_a_bound == c.tau_a_bound for b in c.bounds)


def test_exact_psd_rejects_a_just_indefinite_matrix():
    rng = np.random.default_rng(3)
    for n in (2, 4, 7):
        R = rng.standard_normal((n, n))
        P = R @ R.T
        lam = np.linalg.eigvalsh(P)
        v = np.linalg.eigh(P)[1][:, 0]
        psd_P = P - (lam[0] - 1e-9) * np.outer(v, v)  # smallest eigenvalue now 1e-9 > 0
        bad_P = P - (lam[0] + 1e-9) * np.outer(v, v)  # smallest eigenvalue now -1e-9 < 0
        sym = lambda M: (M + M.T) / 2  # noqa: E731
        good, bad = X.frac(sym(psd_P)), X.frac(sym(bad_P))
        for Q in (good, bad):
            for i in range(n):
                for j in range(i):
                    Q[i][j] = Q[j][i]
        assert X.psd(good)
        assert not X.psd(bad)
    assert X.psd([[Fraction(0), Fraction(0)], [Fraction(0), Fraction(1)]])  # zero row dropped, rest PD
    assert not X.psd([[Fraction(1), Fraction(2)], [Fraction(2), Fraction(1)]])


def test_exact_proof_fails_when_the_rate_is_raised_past_feasibility():
    from certgen.bounds.cascade import switch_bound
    from certgen.check.proofs import prove_cascade
    from certgen.design.min_bound import certified_rate
    from certgen.model.core import build_model
    from certgen.pipeline.modes import min_bound_gains
    from certgen.spec import load_spec

    model = build_model(load_spec(SPECS / "cascade_two_mode.yaml").spec)
    gains, _ = min_bound_gains(model)
    sb = switch_bound(model, gains, None)
    assert all(c.status == "proved" for c in prove_cascade(model, gains, sb))
    g0 = gains[0]
    # the exact decay rate of this V_p (no back-off), then a rate just past it
    a_exact = certified_rate(model.modes[0], g0.P_c, g0.P_o)[0] / (1 - 1e-6)
    bumped = [replace(g0, a_p=a_exact * (1 + 1e-7)), *gains[1:]]
    res = {c.name: c.status for c in prove_cascade(model, bumped, sb) if c.mode == g0.name}
    decrease = [v for k, v in res.items() if k.startswith("V_p'")]
    assert decrease == ["passed"]  # the proof does not go through
    # and a chi_bar just below the exact one is not provable either
    low = replace(sb, chi_bar=sb.chi_exact * (1 - 1e-7))
    jumps = [c.status for c in prove_cascade(model, gains, low) if "->" in (c.mode or "")]
    assert "passed" in jumps


def _monodromy_growth(mats: list[np.ndarray], T: float, periods: int) -> float:
    """Brute force: integrate the periodic switched system with an adaptive ODE solver."""
    z = np.ones(mats[0].shape[0]) / math.sqrt(mats[0].shape[0])
    for _ in range(periods):
        for M in mats:
            sol = solve_ivp(lambda t, v, M=M: M @ v, (0.0, T), z, rtol=1e-10, atol=1e-13)
            z = sol.y[:, -1]
    return float(np.linalg.norm(z))


def test_periodic_lower_bound_matches_brute_force_simulation(certs):
    c = certs["cascade_two_mode"]
    T = c.tau_a_periodic_lower
    assert T is not None and T > 0
    from certgen.model.core import build_model
    from certgen.spec import load_spec

    model = build_model(load_spec(SPECS / "cascade_two_mode.yaml").spec)
    mats = [np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]]) for m in model.modes]
    # just below the threshold the 2-cycle grows, just above it it decays (monodromy spectral radius ~ 1)
    rho = [max(abs(np.linalg.eigvals(sla.expm(mats[1] * t) @ sla.expm(mats[0] * t)))) for t in (0.9 * T, 1.1 * T)]
    assert rho[0] > 1 > rho[1]
    assert _monodromy_growth(mats, 0.9 * T, 60) > 1.0
    assert _monodromy_growth(mats, 1.1 * T, 60) < 1.0


def test_nonlinear_cascade_is_certified_on_its_true_vector_field(certs):
    c = certs["cascade_nonlinear"]
    grids = [ch for ch in c.checks if ch.method == "grid"]
    assert grids and all(ch.status == "passed" for ch in grids)
    # independent numpy check of V_p' <= -a_p V_p + gamma_p |d|^2 on the printed vector field
    rng = np.random.default_rng(0)
    m = {mc.name: mc for mc in c.modes}["tanh_spring"]
    Pc, Po, w = np.array(m.P_c), np.array(m.P_o), m.weight
    worst = np.inf
    for _ in range(20000):
        r = 10 ** rng.uniform(-3, 3)
        x, e, d = rng.standard_normal(2) * r, rng.standard_normal(1) * r, rng.standard_normal(1) * r
        xd = np.array([x[1], -x[0] - x[1] - 0.5 * np.tanh(x[0]) + e[0]])
        ed = np.array([-2 * e[0] + 0.5 * np.clip(e[0], -1, 1) + d[0]])
        vp = w * e @ Po @ e + x @ Pc @ x
        vdot = 2 * w * e @ Po @ ed + 2 * x @ Pc @ xd
        margin = (-m.a_p * vp + m.gamma_p * d @ d - vdot) / (x @ x + e @ e + d @ d)
        worst = min(worst, margin)
    assert worst >= -1e-9 * max(1.0, m.gamma_p)
