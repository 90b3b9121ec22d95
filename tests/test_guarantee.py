"""The guarantee sentence (issue #17 item 1) and the ISS estimate it states: |z(t)| <= c e^{-r t}|z(0)| + g sup|d|
at tau_a = 2 x the bound, checked along simulated solutions of the cascade (scipy, independent of certgen's
simulator) switched every 2T with a bounded disturbance, from several initial states."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from certgen.numeric import fmt_up
from certgen.pipeline import Options, run_analysis
from certgen.spec.load import load_spec
from tests.helpers import SPECS


def test_the_iss_estimate_holds_along_switched_solutions() -> None:
    analysis = run_analysis(load_spec(SPECS / "cascade_two_mode.yaml"), Options(points=500, compare=False))
    cert, model = analysis.certificate, analysis.model
    T = cert.tau_a_bound
    assert T is not None and T > 0
    num = r"([0-9.e+-]+)"
    m = re.search(rf"at tau_a = {num} with N0 = ([0-9.]+): \|\(x, e\)\(t\)\| <= {num} e\^\(-{num} t\)"
                  rf" \|\(x, e\)\(0\)\| \+ {num} sup\|d\|", cert.guarantee)
    assert m, cert.guarantee
    tau, c, r, g = float(m[1]), float(m[3]), float(m[4]), float(m[5])
    assert tau == pytest.approx(2 * T, rel=1e-3) and "for every N0" in cert.guarantee
    mats = [np.block([[md.A, md.B], [np.zeros((md.F.shape[0], md.A.shape[0])), md.F]]) for md in model.modes]
    Es = [np.vstack([np.zeros((md.A.shape[0], md.G.shape[1])), md.G]) for md in model.modes]
    rng = np.random.default_rng(0)
    dmax = 0.3
    for trial in range(4):
        z = rng.normal(size=mats[0].shape[0])
        z0 = float(np.linalg.norm(z))
        t0, worst = 0.0, -np.inf
        for k in range(6):  # a periodic signal with dwell tau: ADT(tau, N0) for every N0 >= 1
            A, E = mats[k % 2], Es[k % 2]
            w = rng.uniform(0.5, 3.0, size=E.shape[1])

            def rhs(t: float, s: np.ndarray, A: np.ndarray = A, E: np.ndarray = E, w: np.ndarray = w) -> np.ndarray:
                return A @ s + E @ (dmax * np.sin(w * t))

            sol = solve_ivp(rhs, (t0, t0 + tau), z, rtol=1e-9, atol=1e-12, dense_output=True)
            ts = np.linspace(t0, t0 + tau, 200)
            norms = np.linalg.norm(sol.sol(ts), axis=0)
            bound = c * np.exp(-r * ts) * z0 + g * dmax
            worst = max(worst, float(np.max(norms / bound)))
            z, t0 = sol.y[:, -1], t0 + tau
        assert worst <= 1.0, (trial, worst)


def test_a_sampled_certificate_says_stability_not_iss() -> None:
    analysis = run_analysis(load_spec(SPECS / "zhang_tanwani_2019_linear.yaml"), Options(points=500, compare=False))
    text = analysis.certificate.guarantee
    assert "globally asymptotically stable" in text and "not ISS" in text and "monitored continuously" in text
    # printed rounded up, so that the printed bound is never below the proved one
    assert analysis.certificate.tau_a_bound is not None
    printed = fmt_up(analysis.certificate.tau_a_bound)
    assert f"tau_a > {printed}" in text and float(printed) >= analysis.certificate.tau_a_bound


@pytest.mark.parametrize("x", [7.78518, 0.538615, 2.14929, 9.99961, 1.0, 1.23456e-05, 123456.7, 0.1681])
def test_printed_bounds_round_towards_the_safe_side(x: float) -> None:
    """fmt_up never prints a number below x and fmt_down never above it, each within one unit of the fourth
    significant digit (so 7.78518 prints as 7.786, which %.4g would print as 7.785, below the proved bound)."""
    from certgen.numeric import fmt_down

    up, down = float(fmt_up(x)), float(fmt_down(x))
    assert down <= x <= up
    unit = 10.0 ** (math.floor(math.log10(x)) - 3)
    assert up - x <= unit * (1 + 1e-9) and x - down <= unit * (1 + 1e-9)
