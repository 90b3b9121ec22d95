"""Dynamic filters and event thresholds of the sampled-data design (D1-D3, docs/derivations.md §5).

Per mode, eta_o' = -beta_o eta_o + rho_o |y|^2 + gamma_o^f |y - y_d|^2 and
eta_c' = -beta_c eta_c + rho_c |z|^2/4 + gamma_c^f |z - z_d|^2, with events |y - y_d| >= mu_o sqrt(eta_o) and
|z - z_d| >= mu_c sqrt(eta_c). D2-D3 in quadratic form (errata fixed) choose
mu_o^2 = (1 - lambda) beta_o / ((w + 1) gamma_o), mu_c^2 = (1 - lambda) beta_c / (2 gamma_c_d),
rho_o = (1 - lambda) a_c lambda_min(P_c) / (2 ||C||^2),
rho_c = (1 - lambda) min(a_c lambda_min(P_c), 2 gamma_c lambda_min(P_o)),
with beta_o = a_o and beta_c = a_c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from certgen.bounds.cascade import ModeGains
from certgen.model.core import SampledMode
from certgen.numeric import SAFETY, Array

ETA0 = 1.0  # initial filter states (any positive number; D1 and the flow set need eta >= 0)




@dataclass(frozen=True)
class FilterGains:
    """The emitted filter and event coefficients of one mode, with the decrease coefficients."""

    name: str
    beta_o: float
    rho_o: float
    gammaf_o: float  # the filter's gain of |y - y_d|^2 (gamma_o^f), not the ISS gain gamma_o of (L4)
    mu_o: float
    beta_c: float
    rho_c: float
    gammaf_c: float  # the filter's gain of |z - z_d|^2 (gamma_c^f), not the ISS gain gamma_c of (L5)
    mu_c: float
    k_o: float
    k_c: float
    k_eo: float
    k_ec: float
    rate: float  # r_p = min(k_o / w, k_c, k_eo, k_ec)
    source: str  # "designed" or "given"


def _lmin(M: Array) -> float:
    return float(np.linalg.eigvalsh(M).min())


def design_filters(sm: SampledMode, g: ModeGains, lam: float) -> FilterGains:
    """Choose beta, rho, gamma, mu for one mode from D1-D3 (quadratic case, errata fixed).

    Notes
    -----
    D2 (paper: gamma_o(mu_o(s)) [1 + nu(theta(mu_o(s)))] <= (1 - lambda) beta_o(s)) with
    gamma_o(r) = gamma_o r^2, nu = w, mu_o(s) = mu_o sqrt(s) gives (w + 1) gamma_o mu_o^2 <= (1 - lambda) beta_o;
    the second line gives 2 gamma_c_d mu_c^2 <= (1 - lambda) beta_c. D3 (first line) gives
    rho_o ||C||^2 / lambda_min(P_c) <= (1 - lambda) a_c / 2; D3 (second line, with the composition with
    the lower bound of V_o that the proof needs) gives rho_c / (2 lambda_min(P_c)) <= (1 - lambda) a_c / 2 and
    rho_c / (2 lambda_min(P_o)) <= (1 - lambda) gamma_c.
    """
    if g.gamma_c_d is None:
        raise ValueError("sampled-data gains need gamma_c_d (mode_gains with B_z)")
    pc_min, po_min = _lmin(g.P_c), _lmin(g.P_o)
    c2 = sm.h_gain**2
    shrink = 1 - SAFETY
    beta_o, beta_c = g.a_o, g.a_c
    gamma_of, gamma_cf = g.gamma_o, g.gamma_c_d
    mu_o = math.sqrt((1 - lam) * beta_o / ((g.weight + 1) * g.gamma_o)) * shrink if g.gamma_o > 0 else 1.0
    mu_c = math.sqrt((1 - lam) * beta_c / (2 * g.gamma_c_d)) * shrink if g.gamma_c_d > 0 else 1.0
    rho_o = (1 - lam) * g.a_c * pc_min / (2 * c2) * shrink if c2 > 0 else 1.0
    rho_c = (1 - lam) * min(g.a_c * pc_min, 2 * e_budget(g) * po_min) * shrink
    return filter_coefficients(sm, g, beta_o, rho_o, gamma_of, mu_o, beta_c, rho_c, gamma_cf, mu_c, "designed")


def e_budget(g: ModeGains) -> float:
    """The V_o budget of the rho_c term, per unit (1 - lambda): gamma_c (D3, second line, with the
    composition the proof needs). When gamma_c = 0 (no coupling from e into x) D3 cannot be met by a
    positive rho_c; the quadratic derivation only needs k_o > 0, so half of w a_o is used instead."""
    return g.gamma_c if g.gamma_c > 0 else g.weight * g.a_o / 2


def filter_coefficients(sm: SampledMode, g: ModeGains, beta_o: float, rho_o: float, gamma_of: float, mu_o: float,
                        beta_c: float, rho_c: float, gamma_cf: float, mu_c: float, source: str) -> FilterGains:
    """The decrease coefficients k_* and the rate r_p for given filter gains (module docstring)."""
    assert g.gamma_c_d is not None
    pc_min, po_min = _lmin(g.P_c), _lmin(g.P_o)
    c2 = sm.h_gain**2
    k_o = g.weight * g.a_o - g.gamma_c - rho_c / (2 * po_min)
    k_c = g.a_c - rho_o * c2 / pc_min - rho_c / (2 * pc_min)
    k_eo = beta_o - (g.weight * g.gamma_o + gamma_of) * mu_o**2
    k_ec = beta_c - (g.gamma_c_d + gamma_cf) * mu_c**2
    rate = min(k_o / g.weight, k_c, k_eo, k_ec) * (1 - SAFETY)
    return FilterGains(sm.name, beta_o, rho_o, gamma_of, mu_o, beta_c, rho_c, gamma_cf, mu_c, k_o, k_c, k_eo,
                       k_ec, rate, source)


def given_filters(sm: SampledMode, g: ModeGains, lam: float) -> FilterGains:
    """Designed gains with any gain of the mode's ``given:`` block substituted (verify, don't design)."""
    f = design_filters(sm, g, lam)
    given = sm.given
    if given is None:
        return f
    # the spec's given block names the filter gains as the certificate JSON does (gamma_o, gamma_c)
    fields = {"beta_o": "beta_o", "rho_o": "rho_o", "gamma_o": "gammaf_o", "mu_o": "mu_o", "beta_c": "beta_c",
              "rho_c": "rho_c", "gamma_c": "gammaf_c", "mu_c": "mu_c"}
    vals = {fields[k]: getattr(given, k) for k in fields if getattr(given, k) is not None}
    if not vals:
        return f
    f = replace(f, **vals)
    return filter_coefficients(sm, g, f.beta_o, f.rho_o, f.gammaf_o, f.mu_o, f.beta_c, f.rho_c, f.gammaf_c, f.mu_c,
                               "given")
