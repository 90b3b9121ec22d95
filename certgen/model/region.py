"""Regional certificates (issue 5): a declared box R, an invariant sublevel set inside it, and the
ADT bound that makes it invariant (docs/derivations.md §9).

For terms that are not globally Lipschitz (x1**3) the Jacobian enclosures are computed over R instead
of the whole space, so the LDI, the LMIs and every constant hold only while the state stays in R. The
certificate then needs a set of initial states from which solutions provably stay in R:

* cascade kind, with U = exp(a zeta tau) V_p (the square root of W, §3):
  flows U' <= -a (1 - zeta/tau_a) U + chi^N0 gamma |d|^2, switches U+ <= exp(-a zeta) chi U;
* sampled kind, with U = exp(c0 zeta tau) S and S = V_p + eta_o + eta_c: flows U' < 0, switches and
  sampling events U+ <= U.

Let c* be the largest level with {z : max_p V_p(z)-part <= c*} inside R (for a quadratic form z'Mz the
extent along coordinate i is sqrt(c (M^-1)_ii)). Then {U <= c*} is forward invariant when the flow term
is negative at U = c*, and it contains every initial state with V(0) < c* chi^(-N0). Nothing in this
module trusts the designer: levels are recomputed from the final matrices, and the containment
{z'Mz <= c} inside |z_i| <= r_i is the matrix inequality M - (c / r_i^2) e_i e_i' >= 0 (Schur), which
certgen.check.proofs verifies in exact arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from certgen.certificate import Check, RegionCert
from certgen.errors import SpecError
from certgen.numeric.interval import INF, Interval
from certgen.model.core import Array

#: the level actually certified is c* shrunk by this factor, so that the rational proof of the
#: containment has room for the rounding of M^-1
LEVEL_BACKOFF = 1e-9


@dataclass(frozen=True)
class Region:
    """The declared box (coordinate -> (lo, hi)) and the disturbance bound of a spec."""

    box: Mapping[str, tuple[float, float]]
    disturbance: float = 0.0

    def interval(self, name: str) -> Interval:
        lo, hi = self.box.get(name, (-INF, INF))
        return Interval(lo, hi)

    def radius(self, name: str) -> float:
        """The half-width of the largest symmetric interval about 0 inside the coordinate's range."""
        lo, hi = self.box.get(name, (-INF, INF))
        return min(-lo, hi)

    def describe(self) -> str:
        parts = [f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in sorted(self.box.items(), key=_coord_key)]
        return ", ".join(parts)


def _coord_key(item: tuple[str, object]) -> tuple[int, str, int]:
    name = item[0]
    head = name.rstrip("0123456789")
    order = {"x": 0, "e": 1, "dy": 2, "dz": 3}.get(head, 9)
    return order, head, int(name[len(head):] or 0)


def region_from_spec(spec: object, coords: Sequence[str], disturbance: bool = True) -> Region | None:
    """The spec's ``region`` checked against the coordinates of its kind (``None`` when absent).

    Raises
    ------
    SpecError
        ``region.box.<name>`` for an unknown coordinate or an interval that does not contain 0 in its
        interior (the LDI argument runs along the segment from the origin); ``region.disturbance`` when
        the kind has no disturbance input (``disturbance=False``).
    """
    reg = getattr(spec, "region", None)
    if reg is None:
        return None
    if not disturbance and reg.disturbance > 0:
        raise SpecError("region.disturbance", "the sampled-output-feedback kind has no external disturbance "
                        "(its only inputs are the sampling errors, bounded by the event rule); remove it")
    box: dict[str, tuple[float, float]] = {}
    for name, (lo, hi) in reg.box.items():
        if name not in coords:
            raise SpecError(f"region.box.{name}", f"unknown coordinate; expected one of {', '.join(coords)}")
        if not lo < 0 < hi:
            raise SpecError(f"region.box.{name}", f"expected [lo, hi] with lo < 0 < hi (the origin inside the "
                            f"region), got [{lo:g}, {hi:g}]")
        box[name] = (float(lo), float(hi))
    return Region(box, float(reg.disturbance))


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
    from certgen.bounds.cascade import round_up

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
    statement = (f"REGIONAL certificate: for every initial state with V_sigma(0)(x0, e0) < {init:.6g}, every "
                 f"disturbance with sup |d| <= {region.disturbance:g} and every switching signal with ADT "
                 f"tau_a > {tau:.6g} and chatter bound N0 = {N0:g}, the solution stays in "
                 f"{{V_sigma <= {level:.6g}}}, which lies inside the region {region.describe()}; the ISS "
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
    bound = f"{tau_bound:.6g}" if tau_bound is not None else "n/a"
    statement = (f"REGIONAL certificate: for every initial state with V_sigma(0)(x0, z0 - x0) + eta_o(0) + "
                 f"eta_c(0) < {init:.6g} (both channels sampled at t = 0) and every switching signal with ADT "
                 f"tau_a > {bound} and chatter bound N0 = {N0:g}, the closed loop stays in "
                 f"{{V_sigma + eta_o + eta_c <= {level:.6g}}}, whose states and sampling errors lie inside the "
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


def sampled_region(model: object, gains: Sequence[object], filters: Sequence[object], chi: float,
                   tau_bound: float | None, N0: float) -> tuple[RegionCert | None, list[Check], str | None]:
    """The regional claim of a sampled spec: its JSON block, the exact containment proofs and the reason
    when there is none (all empty without a region). V_p's matrix is M_p on (x, e); the sampling errors
    are bounded on the flow set by |d_y| <= mu_o sqrt(eta_o) <= mu_o sqrt(c*)."""
    from certgen.model.core import Model

    assert isinstance(model, Model)
    region = model.region
    if region is None:
        return None, [], None
    assert isinstance(region, Region)
    n, ny = model.n_c, model.n_d
    names = [f"x{i + 1}" for i in range(n)] + [f"e{i + 1}" for i in range(n)]
    forms = [(g.name, g.M(), f.mu_o, f.mu_c) for g, f in zip(gains, filters, strict=True)]  # type: ignore[attr-defined]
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


def box_points(pts: Array, coords: Sequence[str], region: Region, extra: int = 0, seed: int = 0,
               clip: Mapping[str, tuple[float, float]] | None = None) -> Array:
    """Sample points pulled into the region: each row scaled towards the origin until its bounded
    coordinates fit (homogeneous claims and cones such as the flow set are preserved), then the ``clip``
    coordinates (e.g. the disturbance, |d_i| <= sup|d|) clipped, plus ``extra`` uniform points of the box
    (unbounded coordinates drawn from [-10, 10])."""
    lo = np.array([region.box.get(c, (-INF, INF))[0] for c in coords], dtype=float)
    hi = np.array([region.box.get(c, (-INF, INF))[1] for c in coords], dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(pts > 0, hi / pts, INF)
        down = np.where(pts < 0, lo / pts, INF)
    t = np.minimum(1.0, np.minimum(up, down).min(axis=1))
    # the product can overshoot a bound by an ulp; clipping moves the point by at most that ulp
    out = np.clip(pts * t[:, None], lo, hi)
    if extra > 0:
        rng = np.random.default_rng(seed)
        u = rng.uniform(np.where(np.isfinite(lo), lo, -10.0), np.where(np.isfinite(hi), hi, 10.0),
                        (extra, len(coords)))
        out = np.concatenate([out, u], axis=0)
    for name, (a, b) in (clip or {}).items():
        if name in coords:
            j = list(coords).index(name)
            out[:, j] = np.clip(out[:, j], a, b)
    return np.asarray(out, dtype=float)


def interval_box(region: Region | None, symbols: Mapping[str, object]) -> dict[object, Interval]:
    """The region as the ``box`` argument of certgen.numeric.interval.jacobian_box (symbol -> Interval)."""
    if region is None:
        return {}
    return {sym: region.interval(name) for name, sym in symbols.items() if name in region.box}


__all__ = ["Region", "region_from_spec", "level_in_box", "RegionalClaim", "cascade_claim", "sampled_claim",
           "sampled_region", "containment_checks",
           "box_points", "interval_box", "LEVEL_BACKOFF"]
