"""Regional certificates: the invariant sublevel set inside the declared box and the regional ADT bound.

The derivation is docs/derivations.md §9; the box itself and its parsing live in
:mod:`certgen.model.region`.

* cascade kind, with U = exp(a zeta tau) V_p (the square root of W, §3):
  flows U' <= -a (1 - zeta/tau_a) U + chi^N0 gamma |d|^2, switches U+ <= exp(-a zeta) chi U;
* sampled kind, with U = exp(c0 zeta tau) S and S = V_p + eta_o + eta_c: flows U' < 0, switches and
  sampling events U+ <= U.

Let c* be the largest level with {z : max_p V_p(z)-part <= c*} inside R (for a quadratic form z'Mz the
extent along coordinate i is sqrt(c (M^-1)_ii)). Then {U <= c*} is forward invariant when the flow term
is negative at U = c*, and it contains every initial state with V(0) < c* chi^(-N0). Nothing in this
module trusts the designer: levels are recomputed from the final matrices, and the containment
{z'Mz <= c} inside |z_i| <= r_i is the matrix inequality M - (c / r_i^2) e_i e_i' >= 0 (Schur), verified
here in exact arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from certgen.bounds.cascade import ModeGains
from certgen.bounds.filters import FilterGains
from certgen.certificate import Check, RegionCert
from certgen.model.core import Model
from certgen.model.region import Region
from certgen.numeric import Array, fmt_down, fmt_up
from certgen.numeric.interval import INF

#: the level actually certified is c* shrunk by this factor, so that the rational proof of the
#: containment has room for the rounding of M^-1
LEVEL_BACKOFF = 1e-9


def level_in_box(M: Array, names: Sequence[str], region: Region, scale: Mapping[str, float] | None = None) -> float:
    """Largest c with {v : v'Mv <= c} inside the box on the coordinates ``names`` of v.

    ``scale`` maps a coordinate that is not a component of v but bounded by ``scale * sqrt(c)`` on the
    set (the sampling errors of the sampled kind: |d_y| <= mu_o sqrt(eta_o) <= mu_o sqrt(c)).
    Returns ``inf`` when no named coordinate is bounded.
    """
    Minv = np.linalg.inv(0.5 * (M + M.T))
    c = INF
    for i, name in enumerate(names):
        r = region.radius(name)
        if math.isfinite(r):
            c = min(c, r * r / float(Minv[i, i]))
    for name, s in (scale or {}).items():
        r = region.radius(name)
        if math.isfinite(r) and s > 0:
            c = min(c, r * r / (s * s))
    return c


@dataclass(frozen=True)
class RegionalClaim:
    """What a regional certificate states (all levels are for the quadratic forms of the certificate).

    Attributes
    ----------
    level:
        c*: every state with V_p (cascade) or S (sampled) at most c* lies in the region, for every mode.
    initial_level:
        c* chi^(-N0): initial states with V_sigma(0) (resp. S(0)) below it stay in {U <= c*}.
    tau_a_bound:
        The ADT bound under which the claim holds (larger than the global formula when d != 0).
    limiting:
        The mode that sets c*.
    disturbance_limit:
        Cascade kind: the sup|d| below which some tau_a makes {U <= c*} invariant, sqrt(a c* / (chi^N0 gamma)).
    """

    level: float
    initial_level: float
    tau_a_bound: float | None
    disturbance: float
    limiting: str
    statement: str
    disturbance_limit: float | None = None


def cascade_claim(region: Region, Ms: Sequence[tuple[str, Array]], names: Sequence[str], a: float, chi: float,
                  gamma: float, N0: float) -> tuple[RegionalClaim | None, str | None]:
    """The regional claim of the cascade kind, or the reason there is none.

    Parameters
    ----------
    Ms:
        (mode name, M_p) with V_p(z) = z'M_p z on z = (x, e).
    a, chi, gamma:
        min_p a_p, the jump gain chi_bar and max_p gamma_p (V_p' <= -a_p V_p + gamma_p |d|^2 on R).
    """
    from certgen.numeric import round_up

    level, limiting = INF, ""
    for name, M in Ms:
        c = level_in_box(M, names, region)
        if c < level:
            level, limiting = c, name
    if not math.isfinite(level):
        return None, "the region bounds no state coordinate"
    level *= 1 - LEVEL_BACKOFF
    chi_p = max(chi, 1.0)
    growth = chi_p**N0
    d2 = region.disturbance**2
    # U' <= -a (1 - zeta/tau_a) U + chi^N0 gamma |d|^2 at U = c*, zeta -> ln(chi)/a (derivations §9)
    slack = 1.0 - growth * gamma * d2 / (a * level) if a > 0 else -1.0
    d_lim = math.sqrt(a * level / (growth * gamma)) if gamma > 0 else INF
    if not slack > 0:
        return None, (f"the disturbance bound {region.disturbance:g} is too large for the region: at the level "
                      f"c* = {level:.6g} the decrease a c* = {a * level:.6g} does not beat chi^N0 gamma |d|^2 = "
                      f"{growth * gamma * d2:.6g} (this design tolerates sup|d| < {d_lim:.6g})")
    zeta_star = math.log(chi_p) / a
    tau = round_up(zeta_star / slack) if zeta_star > 0 else 0.0
    init = level / growth
    # printed in the safe direction: the initial level down, the bound up; the invariant level in full (repr), since
    # the sentence claims both that the solution stays below it (safe up) and that its set lies in the region (safe
    # down), and the disturbance as the spec gives it
    statement = (f"REGIONAL certificate: for every initial state with V_sigma(0)(x0, e0) < {fmt_down(init, 6)}, every "
                 f"disturbance with sup |d| <= {region.disturbance!r} and every switching signal with ADT "
                 f"tau_a > {fmt_up(tau, 6)} and chatter bound N0 = {N0:g}, the solution stays in "
                 f"{{V_sigma <= {level!r}}}, which lies inside the region {region.describe()}; the ISS "
                 "estimate holds there. Nothing is claimed outside the region.")
    return RegionalClaim(level, init, tau, region.disturbance, limiting, statement,
                         d_lim if math.isfinite(d_lim) else None), None


def sampled_claim(region: Region, forms: Sequence[tuple[str, Array, float, float]], names: Sequence[str],
                  chi: float, N0: float, tau_bound: float | None,
                  ny: int, n: int) -> tuple[RegionalClaim | None, str | None]:
    """The regional claim of the sampled kind: ``forms`` holds (mode, M_p on (x, e), mu_o, mu_c)."""
    level, limiting = INF, ""
    for name, M, mu_o, mu_c in forms:
        scale = {**{f"dy{i + 1}": mu_o for i in range(ny)}, **{f"dz{i + 1}": mu_c for i in range(n)}}
        c = level_in_box(M, names, region, scale)
        if c < level:
            level, limiting = c, name
    if not math.isfinite(level):
        return None, "the region bounds no state coordinate"
    level *= 1 - LEVEL_BACKOFF
    init = level / max(chi, 1.0) ** N0
    bound = fmt_up(tau_bound, 6) if tau_bound is not None else "n/a"
    statement = (f"REGIONAL certificate: for every initial state with V_sigma(0)(x0, z0 - x0) + eta_o(0) + "
                 f"eta_c(0) < {fmt_down(init, 6)} (both channels sampled at t = 0) and every switching signal with ADT "
                 f"tau_a > {bound} and chatter bound N0 = {N0:g}, the closed loop stays in "
                 f"{{V_sigma + eta_o + eta_c <= {level!r}}}, whose states and sampling errors lie inside the "
                 f"region {region.describe()}. Nothing is claimed outside the region.")
    return RegionalClaim(level, init, tau_bound, 0.0, limiting, statement), None


def containment_checks(mode: str, M: Array, names: Sequence[str], region: Region, level: float,
                       scale: Mapping[str, float] | None = None) -> list[Check]:
    """Exact proofs that {v'Mv <= level} lies in the box: M - (level / r_i^2) e_i e_i' >= 0 per bounded
    coordinate (Schur complement: equivalent to level (M^-1)_ii <= r_i^2), and level s^2 <= r^2 for a
    coordinate bounded by s sqrt(level) (``scale``). ``failed`` when a test does not go through: nothing
    else backs the claim."""
    from fractions import Fraction

    from certgen.numeric import exact as X

    out: list[Check] = []
    Mq = X.frac(0.5 * (M + M.T))
    n = len(Mq)
    for i in range(n):
        for j in range(i):
            Mq[i][j] = Mq[j][i]
    c = Fraction(level)
    for i, name in enumerate(names):
        r = region.radius(name)
        if not math.isfinite(r):
            continue
        D = [row[:] for row in Mq]
        D[i][i] -= c / Fraction(r) ** 2
        ok = X.pd(D) if n <= X.MAX_DIM else False
        out.append(Check(name=f"region: {{V <= c*}} inside |{name}| <= {r:g}", mode=mode, method="exact",
                         status="proved" if ok else "failed", worst_margin=None, points=0,
                         detail=f"c* = {level!r}; M - (c*/r^2) e_i e_i' > 0 by exact LDL^T ({n}x{n})"))
    for name, s in (scale or {}).items():
        r = region.radius(name)
        if not math.isfinite(r):
            continue
        ok = c * Fraction(s) ** 2 <= Fraction(r) ** 2
        out.append(Check(name=f"region: |{name}| <= {s:.6g} sqrt(c*) <= {r:g} on the flow set", mode=mode,
                         method="exact", status="proved" if ok else "failed", worst_margin=None, points=0,
                         detail=f"c* = {level!r}; compared in rational arithmetic"))
    return out


def common_forms(model: Model, X: Array, mus: Sequence[tuple[float, float]]
                 ) -> tuple[list[str], list[tuple[str, dict[str, float]]]]:
    """The coordinates of v = (x, e) and, per mode, the flow-set scale of the sampling errors (|d_y| <= mu_o
    sqrt(eta_o), |d_z| <= mu_c sqrt(eta_c)) for one quadratic form X common to every mode
    (certgen.bounds.sampled_mdt, the event rule under every switching signal)."""
    n, ny = model.n_c, model.n_d
    names = [f"x{i + 1}" for i in range(n)] + [f"e{i + 1}" for i in range(n)]
    scales = [(sm.name, {**{f"dy{i + 1}": mo for i in range(ny)}, **{f"dz{i + 1}": mc for i in range(n)}})
              for sm, (mo, mc) in zip(model.sampled, mus, strict=True)]
    return names, scales


def common_level(model: Model, X: Array, mus: Sequence[tuple[float, float]]) -> float:
    """The largest c, backed off by LEVEL_BACKOFF, with {v'Xv + eta_o + eta_c <= c} inside the declared box on
    the flow set of every mode: v = (x, e) by X, the sampling errors by mu sqrt(c) (:func:`level_in_box`)."""
    assert model.region is not None
    names, scales = common_forms(model, X, mus)
    return min(level_in_box(X, names, model.region, sc) for _, sc in scales) * (1 - LEVEL_BACKOFF)


def sampled_region(model: Model, gains: Sequence[ModeGains], filters: Sequence[FilterGains], chi: float,
                   tau_bound: float | None, N0: float) -> tuple[RegionCert | None, list[Check], str | None]:
    """The regional claim of a sampled spec: its JSON block, the exact containment proofs and the reason
    when there is none (all empty without a region). V_p's matrix is M_p on (x, e); the sampling errors
    are bounded on the flow set by |d_y| <= mu_o sqrt(eta_o) <= mu_o sqrt(c*)."""
    region = model.region
    if region is None:
        return None, [], None
    n, ny = model.n_c, model.n_d
    names = [f"x{i + 1}" for i in range(n)] + [f"e{i + 1}" for i in range(n)]
    forms = [(g.name, g.M(), f.mu_o, f.mu_c) for g, f in zip(gains, filters, strict=True)]
    claim, why = sampled_claim(region, forms, names, chi, N0, tau_bound, ny, n)
    if claim is None:
        return None, [], f"regional certificate: {why}"
    checks: list[Check] = []
    for name, M, mu_o, mu_c in forms:
        scale = {**{f"dy{i + 1}": mu_o for i in range(ny)}, **{f"dz{i + 1}": mu_c for i in range(n)}}
        checks += containment_checks(name, M, names, region, claim.level, scale)
    cert = RegionCert(box={k: [lo, hi] for k, (lo, hi) in region.box.items()}, disturbance=0.0, level=claim.level,
                      initial_level=claim.initial_level, limiting_mode=claim.limiting, statement=claim.statement)
    return cert, checks, None


def rule_names(n: int, ny: int) -> list[str]:
    """The region's names of the fixed-rate analysis' coordinates v = (x, e, d_y, d_z) (docs/petc.md eq. (P1))."""
    return ([f"x{i + 1}" for i in range(n)] + [f"e{i + 1}" for i in range(n)]
            + [f"dy{i + 1}" for i in range(ny)] + [f"dz{i + 1}" for i in range(n)])


def _node_levels(region: Region, X: Sequence[Sequence[Array]], names: Sequence[str]) -> list[float]:
    """Per mode, the largest c with {v'X_p(s_i)v <= c} inside the box over that mode's nodes."""
    return [min(level_in_box(np.asarray(Xj, dtype=float), names, region) for Xj in row) for row in X]


def rule_level(region: Region, X: Sequence[Sequence[Array]], names: Sequence[str]) -> float:
    """c* of a fixed-rate rule: the largest c with {v : v'X_p(s)v <= c} inside the box for every mode and every
    clock value s. X_p(s) is piecewise linear in s and the containment test X - (c / r_i^2) e_i e_i' >= 0 is
    affine in X, so the nodes suffice. Not backed off."""
    return min(_node_levels(region, X, names))


def rule_initial_level(level: float, mu: float, kappa: float, N0: float, n_modes: int) -> float:
    """The initial level of a fixed-rate rule's regional claim, level / (max(mu, 1)^N0 max(kappa, 1)) (docs/petc.md
    §8); one mode has no switch, so no mu."""
    return float(level / (max(mu if n_modes > 1 else 1.0, 1.0) ** N0 * max(kappa, 1.0)))


def rule_region(region: Region, mode_names: Sequence[str], X: Sequence[Sequence[Array]], names: Sequence[str],
                mu: float, kappa: float, N0: float, tau_bound: float, wait: float) -> tuple[RegionCert | None, str]:
    """The regional claim of a periodic or PETC rule certified on the region's enclosures, or why there is none.

    The derivation is docs/petc.md §8: with ``V~ = kappa^(s/h) V`` (s the clock's phase) the flow decays at the
    rate ``a``, a tick does not raise ``V~`` and a switch multiplies it by at most ``mu``; with
    ``U = exp(a zeta tau) V~`` the argument of docs/derivations.md §9 keeps ``{U <= c*}`` invariant, and
    ``{V~ <= c*}`` lies in ``{V <= c*}``, inside the box. The containment is proved at every node of every mode
    by exact LDL^T (:func:`containment_checks`); a proof that does not go through means no claim.

    Parameters
    ----------
    X : per mode, the node matrices of ``V_p(v, s) = v'X_p(s)v`` on ``v`` with coordinate ``names``.
    mu, kappa : the verified switch and tick gains.
    tau_bound : the rule's ADT bound (for the statement).
    wait : the tick period h (for the statement).
    """
    per_mode = _node_levels(region, X, names)
    raw = min(per_mode)
    if not math.isfinite(raw):
        return None, "the region bounds no coordinate of (x, e, d_y, d_z)"
    level = raw * (1 - LEVEL_BACKOFF)
    for name, row in zip(mode_names, X, strict=True):
        for j, Xj in enumerate(row):
            for chk in containment_checks(name, np.asarray(Xj, dtype=float), names, region, level):
                if chk.status != "proved":
                    return None, f"mode {name}, clock node {j}: {chk.name} was not proved ({chk.detail})"
    limiting = mode_names[per_mode.index(raw)]
    init = rule_initial_level(level, mu, kappa, N0, len(mode_names))
    statement = (f"REGIONAL certificate: for every initial state with both channels sent at t = 0 and "
                 f"v0' X_sigma(0)(s) v0 < {fmt_down(init, 6)} at every clock phase s (v0 = (x0, z0 - x0, 0, 0)), and "
                 f"every switching signal with ADT tau_a > {fmt_up(tau_bound, 6)} and chatter bound N0 = {N0:g}, the "
                 f"fixed-rate loop (ticks every {wait!r} s) stays in {{v' X_sigma(s) v <= {level!r}}}, whose "
                 "states and "
                 f"sampling errors lie inside the region {region.describe()}. Nothing is claimed outside the "
                 "region.")
    return RegionCert(box={k: [lo, hi] for k, (lo, hi) in region.box.items()}, disturbance=0.0, level=level,
                      initial_level=init, limiting_mode=limiting, statement=statement), ""


__all__ = ["level_in_box", "RegionalClaim", "cascade_claim", "sampled_claim", "containment_checks",
           "sampled_region", "LEVEL_BACKOFF", "rule_names", "rule_level", "rule_initial_level", "rule_region"]
