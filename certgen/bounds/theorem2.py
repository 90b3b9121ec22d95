"""Theorem 2 with psi(s) = c0 s: the rate lambda c0 = min_p r_p, the jump gain chi and the ADT bound.

tau_a > zeta*/lambda = ln(max(chi, 1)) / min_p r_p (docs/derivations.md §5, "Theorem 2 with psi(s) = c0 s").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from certgen.bounds.cascade import ModeGains, identity_switch_gains, worst_pair
from certgen.bounds.filters import FilterGains, given_filters
from certgen.model.core import Model
from certgen.numeric import SAFETY, lmax, lmin, round_up


@dataclass(frozen=True)
class Theorem2:
    """Filters, rate, chi and the bound of Theorem 2 for verified mode gains."""

    filters: list[FilterGains]
    rate: float
    rate_mode: str
    chi: float
    chi_exact: float
    chi_samp: float
    pair: tuple[str, str] | None
    c0: float
    zeta_star: float
    tau_bound: float | None


def theorem2_bound(filters: list[FilterGains], chi_exact: float, chi_samp: float, pair: tuple[str, str] | None,
                   lam: float) -> Theorem2:
    """Theorem 2's ADT bound from verified per-mode rates r_p and the jump gain.

    lambda c0 = min_p r_p, chi = min(chi_exact, chi_samp), zeta* = ln(max(chi, 1)) / c0 and
    tau_a > zeta* / lambda (docs/derivations.md §5, "Theorem 2 with psi(s) = c0 s"); None when the
    rate is not positive.
    """
    rate_mode = min(filters, key=lambda f: f.rate)
    rate = rate_mode.rate
    chi = min(chi_exact, chi_samp)
    c0 = rate / lam if rate > 0 else 0.0
    zeta_star = math.log(max(chi, 1.0)) / c0 if c0 > 0 else math.inf
    tau_bound = (round_up(zeta_star / lam) if zeta_star > 0 else 0.0) if c0 > 0 else None
    return Theorem2(filters, rate, rate_mode.name, chi, chi_exact, chi_samp, pair, c0, zeta_star, tau_bound)


def chi_samp(gains: list[ModeGains]) -> float:
    """Eq. (chiSamp) in quadratic form: max over p != q of (w_q lmax(P_o,q) + lmax(P_c,q)) / min(w_p lmin(P_o,p),
    lmin(P_c,p)), times (1 + SAFETY); 1 with one mode (docs/derivations.md §5, "Jumps")."""
    out = 0.0 if len(gains) > 1 else 1.0
    for gp in gains:
        for gq in gains:
            if gp.name != gq.name:
                low_p = min(gp.weight * lmin(gp.P_o), lmin(gp.P_c))
                up_q = gq.weight * lmax(gq.P_o) + lmax(gq.P_c)
                out = max(out, up_q / low_p * (1 + SAFETY))
    return out


def theorem2(model: Model, gains: list[ModeGains], lam: float) -> Theorem2:
    """D1-D3 filters per mode, lambda c0 = min_p r_p, chi (exact and eq. chiSamp) and the ADT bound."""
    by_name = {sm.name: sm for sm in model.sampled}
    filters = [given_filters(by_name[g.name], g, lam) for g in gains]
    chi_exact, pair = worst_pair(identity_switch_gains([(g.name, g.M()) for g in gains]))
    return theorem2_bound(filters, chi_exact, chi_samp(gains), pair, lam)
