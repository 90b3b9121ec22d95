"""Sampling stage: dynamic filters, event thresholds (D1-D3) and the ADT bound of Theorem 2.

Quadratic instantiation (derivation and the table of printed-vs-derived formulas:
docs/derivations.md §4-§5). Per mode, with V_p = w V_o + V_c and S = V_p + eta_o + eta_c:

    eta_o' = -beta_o eta_o + rho_o |y|^2   + gamma_o^f |y - y_d|^2,   event |y - y_d| >= mu_o sqrt(eta_o)
    eta_c' = -beta_c eta_c + rho_c |z|^2/4 + gamma_c^f |z - z_d|^2,   event |z - z_d| >= mu_c sqrt(eta_c)

On the flow set S' <= -k_o V_o - k_c V_c - k_eo eta_o - k_ec eta_c with

    k_o  = w a_o - gamma_c - rho_c / (2 lambda_min(P_o))
    k_c  = a_c - rho_o ||C||^2 / lambda_min(P_c) - rho_c / (2 lambda_min(P_c))
    k_eo = beta_o - (w gamma_o + gamma_o^f) mu_o^2
    k_ec = beta_c - (gamma_c_d + gamma_c^f) mu_c^2

so S' <= -r_p S with r_p = min(k_o / w, k_c, k_eo, k_ec). Theorem 2 with psi(s) = c0 s and
r = lambda c0 = min_p r_p: zeta* = ln(max(chi, 1)) / c0 and the condition lambda tau_a > zeta*,
i.e. tau_a > ln(max(chi, 1)) / r. D2-D3 (quadratic, errata fixed) choose
mu_o^2 = (1 - lambda) beta_o / ((w + 1) gamma_o), mu_c^2 = (1 - lambda) beta_c / (2 gamma_c_d),
rho_o = (1 - lambda) a_c lambda_min(P_c) / (2 ||C||^2),
rho_c = (1 - lambda) min(a_c lambda_min(P_c), 2 gamma_c lambda_min(P_o)), with beta_o = a_o, beta_c = a_c and
the filters using the ISS gains gamma_o (of L4) and gamma_c_d (the gain of |d_z|^2 in L5).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Any

import numpy as np

import certgen
from certgen.bounds.cascade import SAFETY, ModeGains, exact_chi, round_up
from certgen.certificate import Certificate, Check, Sampling, SamplingMode, SpecRef
from certgen.check.cascade import TOL, grid_check, pd_check, psd_check, sample_points, set_kinks
from certgen.errors import NumericalError
from certgen.model.core import Array, Model, SampledMode, build_model
from certgen.spec.load import LoadedSpec

ETA0 = 1.0  # initial filter states (any positive number; D1 and the flow set need eta >= 0)


@dataclass(frozen=True)
class FilterGains:
    """The emitted filter and event coefficients of one mode, with the decrease coefficients."""

    name: str
    beta_o: float
    rho_o: float
    gamma_o: float
    mu_o: float
    beta_c: float
    rho_c: float
    gamma_c: float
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
    keys = ("beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c")
    vals = {k: getattr(given, k) for k in keys if getattr(given, k) is not None}
    if not vals:
        return f
    f = replace(f, **vals)
    return filter_coefficients(sm, g, f.beta_o, f.rho_o, f.gamma_o, f.mu_o, f.beta_c, f.rho_c, f.gamma_c, f.mu_c,
                               "given")


# --- checks ---------------------------------------------------------------------------------------


def _le(lhs: float, rhs: float) -> bool:
    """lhs <= rhs in exact rational arithmetic on the two floats."""
    return Fraction(lhs) <= Fraction(rhs)


def design_inequality_checks(sm: SampledMode, g: ModeGains, f: FilterGains, lam: float) -> list[Check]:
    """D1-D3 in their quadratic form, each with its two sides (margin = rhs - lhs)."""
    pc_min, po_min = _lmin(g.P_c), _lmin(g.P_o)
    c2 = sm.h_gain**2
    assert g.gamma_c_d is not None
    rows = [
        ("D1: beta_o > 0", 0.0, f.beta_o, True),
        ("D1: beta_c > 0", 0.0, f.beta_c, True),
        ("D2 (output): (w gamma_o + gamma_o^f) mu_o^2 <= (1 - lambda) beta_o",
         (g.weight * g.gamma_o + f.gamma_o) * f.mu_o**2, (1 - lam) * f.beta_o, False),
        ("D2 (input): (gamma_c_d + gamma_c^f) mu_c^2 <= (1 - lambda) beta_c",
         (g.gamma_c_d + f.gamma_c) * f.mu_c**2, (1 - lam) * f.beta_c, False),
        ("D3 (output): rho_o ||C||^2 / lambda_min(P_c) <= (1 - lambda) a_c / 2 (||C||: bound on |h(x)|/|x|)",
         f.rho_o * c2 / pc_min, (1 - lam) * g.a_c / 2, False),
        ("D3 (input, x part): rho_c / (2 lambda_min(P_c)) <= (1 - lambda) a_c / 2",
         f.rho_c / (2 * pc_min), (1 - lam) * g.a_c / 2, False),
        ("D3 (input, e part): rho_c / (2 lambda_min(P_o)) <= (1 - lambda) gamma_c (w a_o / 2 if gamma_c = 0)",
         f.rho_c / (2 * po_min), (1 - lam) * e_budget(g), False),
        ("rho_o > 0 and rho_c > 0 (D3: positive definite)", 0.0, min(f.rho_o, f.rho_c), True),
        ("mu_o > 0 and mu_c > 0", 0.0, min(f.mu_o, f.mu_c), True),
    ]
    out = []
    for name, lhs, rhs, strict in rows:
        ok = (lhs < rhs) if strict else _le(lhs, rhs)
        out.append(Check(name=name, mode=sm.name, method="exact", status="passed" if ok else "failed",
                         worst_margin=rhs - lhs, points=0,
                         detail=f"lhs = {lhs!r}, rhs = {rhs!r} (floats compared exactly; inputs are floating point)"))
    return out


def flow_margin_builder(sm: SampledMode, g: ModeGains, f: FilterGains, rate: float) -> Callable[[Any], Any]:
    """casadi margin of  S' <= -rate S  on the real closed loop, in w = (x, e, d_y, d_z, s_o, s_c).

    The filter states are parametrised as eta = s^2 so the margin is homogeneous of degree 2 in w; the
    caller puts d_y, d_z inside (or on the boundary of) the flow set |d_y| <= mu_o s_o, |d_z| <= mu_c s_c.
    """
    from certgen.check.cascade import mat

    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    maps = casadi_maps(sm)

    def margin(w: Any) -> Any:
        import casadi as ca

        x, e = w[0:n], w[n : 2 * n]
        dy, dz = w[2 * n : 2 * n + ny], w[2 * n + ny : 3 * n + ny]
        so, sc = w[3 * n + ny], w[3 * n + ny + 1]
        eta_o, eta_c = so**2, sc**2
        z = x + e
        y = maps.h(x)
        y_d = y + dy
        z_d = z + dz
        u_d = maps.k(z_d)
        xdot = maps.f(x, u_d)
        zdot = maps.fo(z, u_d, y_d)
        edot = zdot - xdot
        vp = g.weight * ca.dot(e, mat(g.P_o, e)) + ca.dot(x, mat(g.P_c, x))
        vdot = 2 * g.weight * ca.dot(e, mat(g.P_o, edot)) + 2 * ca.dot(x, mat(g.P_c, xdot))
        eo_dot = -f.beta_o * eta_o + f.rho_o * ca.sumsqr(y) + f.gamma_o * ca.sumsqr(y - y_d)
        ec_dot = -f.beta_c * eta_c + f.rho_c * ca.sumsqr(z) / 4 + f.gamma_c * ca.sumsqr(z - z_d)
        s = vp + eta_o + eta_c
        return -rate * s - (vdot + eo_dot + ec_dot)

    return margin


@dataclass(frozen=True)
class CasadiMaps:
    """The mode's plant, output, observer and controller maps on casadi symbols (true dynamics)."""

    f: Any
    h: Any
    fo: Any
    k: Any


def casadi_maps(sm: SampledMode) -> CasadiMaps:
    """Linear modes through their matrices, nonlinear ones through their parsed expressions."""
    from certgen.check.cascade import mat

    sym = sm.symbolic
    if sym is None:
        return CasadiMaps(f=lambda x, u: mat(sm.A, x) + mat(sm.B, u), h=lambda x: mat(sm.C, x),
                          fo=lambda z, u, y: mat(sm.A, z) + mat(sm.B, u) + mat(sm.L, y - mat(sm.C, z)),
                          k=lambda z: -mat(sm.K, z))
    from certgen.model.nonlinear import SymbolicMode, casadi_vector

    assert isinstance(sym, SymbolicMode)

    def env(names: tuple[Any, ...], vec: Any) -> dict[Any, Any]:
        return {s: vec[i] for i, s in enumerate(names)}

    return CasadiMaps(
        f=lambda x, u: casadi_vector(sym.f, {**env(sym.xs, x), **env(sym.us, u)}),
        h=lambda x: casadi_vector(sym.h, env(sym.xs, x)),
        fo=lambda z, u, y: casadi_vector(sym.fo, {**env(sym.zs, z), **env(sym.us, u), **env(sym.ys, y)}),
        k=lambda z: casadi_vector(sym.k, env(sym.zs, z)),
    )


def flow_points(sm: SampledMode, f: FilterGains, count: int, seed: int, boundary_share: float = 0.6,
                mu_factor: float = 1.0) -> Array:
    """Points of the flow set: (x, e) on spheres/box, filters over six decades, d's on or inside the
    threshold balls (``boundary_share`` of them on the boundary, where the claim is tight). For
    nonlinear modes a tenth of the points have one coordinate at or next to the kinks of abs and sat."""
    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    rng = np.random.default_rng(seed)
    base = sample_points(2 * n, count, seed)
    m = base.shape[0]
    if sm.nonlinear:
        set_kinks(base, rng, 2 * n)
    scale = np.linalg.norm(base, axis=1)
    so = scale * 10 ** rng.uniform(-3, 3, m)
    sc = scale * 10 ** rng.uniform(-3, 3, m)

    def ball(dim: int, radius: Array) -> Array:
        u = rng.standard_normal((m, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        r = np.where(rng.uniform(size=m) < boundary_share, 1.0, rng.uniform(size=m) ** (1 / dim))
        return u * (r * radius)[:, None]

    dy = ball(ny, mu_factor * f.mu_o * so)
    dz = ball(n, mu_factor * f.mu_c * sc)
    return np.concatenate([base, dy, dz, so[:, None], sc[:, None]], axis=1)


def flow_matrix(sm: SampledMode, g: ModeGains, f: FilterGains, rate: float) -> Array | None:
    """The flow-set claim with eta at its flow-set minimum, as a symmetric matrix N in (x, e, d_y, d_z):
    the claim holds on the whole flow set iff N >= 0, provided the eta coefficients beta - rate are >= 0
    (then the margin increases with eta and eta = |d|^2 / mu^2 is the worst case). None otherwise."""
    if sm.nonlinear or f.beta_o - rate < 0 or f.beta_c - rate < 0 or f.mu_o <= 0 or f.mu_c <= 0:
        return None
    n, ny = sm.A.shape[0], sm.C.shape[0]
    dim = 3 * n + ny
    BK = sm.B @ sm.K
    Acl, F = sm.A - BK, sm.A - sm.L @ sm.C
    I_n = np.eye(n)
    # linear maps from v = (x, e, d_y, d_z) to xdot, edot, y, z, d_y, d_z
    X = np.hstack([I_n, 0 * I_n, np.zeros((n, ny)), 0 * I_n])
    E = np.hstack([0 * I_n, I_n, np.zeros((n, ny)), 0 * I_n])
    Dy = np.hstack([np.zeros((ny, 2 * n)), np.eye(ny), np.zeros((ny, n))])
    Dz = np.hstack([np.zeros((n, 2 * n + ny)), I_n])
    Xdot = Acl @ X - BK @ E - BK @ Dz
    Edot = F @ E + sm.L @ Dy
    Y = sm.C @ X
    Z = X + E

    def sym(M: Array) -> Array:
        return 0.5 * (M + M.T)

    vp = g.weight * E.T @ g.P_o @ E + X.T @ g.P_c @ X
    vdot = sym(2 * g.weight * E.T @ g.P_o @ Edot + 2 * X.T @ g.P_c @ Xdot)
    eta_o = Dy.T @ Dy / f.mu_o**2
    eta_c = Dz.T @ Dz / f.mu_c**2
    eo_dot = -f.beta_o * eta_o + f.rho_o * Y.T @ Y + f.gamma_o * Dy.T @ Dy
    ec_dot = -f.beta_c * eta_c + f.rho_c * Z.T @ Z / 4 + f.gamma_c * Dz.T @ Dz
    N = -rate * (vp + eta_o + eta_c) - (vdot + eo_dot + ec_dot)
    assert N.shape == (dim, dim)
    return sym(N)


def sampled_checks(model: Model, gains: list[ModeGains], filters: list[FilterGains], lam: float, rate: float,
                   chi: float, points: int, seed: int = 0, design_checks: bool = True) -> list[Check]:
    """Every inequality Theorem 2's bound uses: D1-D3 (when the gains come from them), the flow-set
    decrease at the global rate, the jumps."""
    out: list[Check] = []
    for sm, g, f in zip(model.sampled, gains, filters, strict=True):
        for label, sol in (("o", g.lyap_o), ("c", g.lyap_c)):
            out.append(pd_check(f"P_{label} > 0", sm.name, sol.P))
            out.append(pd_check(f"Q_{label} > 0", sm.name, sol.Q))
        if design_checks:
            out += design_inequality_checks(sm, g, f, lam)
        n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
        coords = ([f"x{i + 1}" for i in range(n)] + [f"e{i + 1}" for i in range(n)]
                  + [f"dy{i + 1}" for i in range(ny)] + [f"dz{i + 1}" for i in range(n)] + ["sqrt_eta_o",
                                                                                         "sqrt_eta_c"])
        pts = flow_points(sm, f, points, seed)
        region = model.region
        if region is not None:
            from certgen.model.region import Region, box_points

            assert isinstance(region, Region)
            # radial scaling keeps the flow-set cone |d| <= mu s; large spheres land on the box boundary
            pts = box_points(pts, coords, region)
        r = max(rate, 0.0)
        out.append(grid_check("flow set: d/dt (V_p + eta_o + eta_c) <= -lambda c0 (V_p + eta_o + eta_c)", sm.name,
                              flow_margin_builder(sm, g, f, r), coords, pts,
                              detail=f"real closed loop; lambda c0 = {r!r}; 60% of points on the event boundary"))
        if sm.nonlinear:
            from certgen.check.falsify import falsify_check, flow_set_constraints, worst_points

            margin = flow_margin_builder(sm, g, f, r)
            cons = flow_set_constraints(n, ny, f.mu_o, f.mu_c)
            if region is not None:
                from certgen.check.falsify import with_box

                cons = with_box(cons, coords, region.box)
            out.append(falsify_check(out[-1].name, sm.name, margin, coords, worst_points(margin, pts, 5),
                                     cons, detail=f"lambda c0 = {r!r}"))
        N = flow_matrix(sm, g, f, r)
        if N is not None:
            chk = psd_check("flow set (eta at its flow-set minimum): quadratic form >= 0", sm.name, N)
            out.append(chk.model_copy(update={"detail": "exact reduction: the margin grows with eta when "
                                              "beta >= lambda c0, so eta = |d|^2/mu^2 is the worst case"}))
    names = [g.name for g in gains]
    for i, p in enumerate(names):
        for j, q in enumerate(names):
            if i == j:
                continue
            Mp, Mq = gains[i].M(), gains[j].M()
            out.append(psd_check("switch (G_sw): max(chi, 1) M_p - M_q >= 0, so S+ <= max(chi, 1) S",
                                 f"{p}->{q}", max(chi, 1.0) * Mp - Mq))
    return out


# --- the whole sampled analysis -------------------------------------------------------------------


def event_rule_text(fg: list[FilterGains], eta0: float = 1.0, regional: bool = False) -> str:
    lines = ["Event rule (monitored continuously), per active mode p:"]
    for f in fg:
        lines.append(
            f"  mode {f.name}: eta_o' = -{f.beta_o:.6g} eta_o + {f.rho_o:.6g} |y|^2 + {f.gamma_o:.6g} |y - y_d|^2;"
            f" send y when |y - y_d| >= {f.mu_o:.6g} sqrt(eta_o)")
        lines.append(
            f"  {' ' * (len(f.name) + 5)} eta_c' = -{f.beta_c:.6g} eta_c + {f.rho_c:.6g} |z|^2/4 + "
            f"{f.gamma_c:.6g} |z - z_d|^2; send u when |z - z_d| >= {f.mu_c:.6g} sqrt(eta_c)")
    init = ("(any positive value)" if not regional else
            "(regional certificate: V(x0, e0) + eta_o(0) + eta_c(0) must lie below the initial level)")
    lines.append(f"  initial filter states eta_o(0) = eta_c(0) = {eta0:g} {init}; at a switch "
                 "resample both channels (y_d = h_q(x), z_d = z), keep eta_o, eta_c.")
    return "\n".join(lines)


INTER_EVENT = ("No guaranteed positive lower bound on inter-event times is derived for this filter in the "
               "quadratic case (the paper defers to Tanwani & Teel 2015, Thm. 2, under extra assumptions); "
               "certgen simulate reports the observed minimum.")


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


def theorem2(model: Model, gains: list[ModeGains], lam: float) -> Theorem2:
    """D1-D3 filters per mode, lambda c0 = min_p r_p, chi (exact and eq. chiSamp) and the ADT bound."""
    by_name = {sm.name: sm for sm in model.sampled}
    filters = [given_filters(by_name[g.name], g, lam) for g in gains]
    rate_mode = min(filters, key=lambda f: f.rate)
    rate = rate_mode.rate
    chi_exact, chi_samp, pair = 1.0, 1.0, None
    if len(gains) > 1:
        chi_exact, chi_samp = 0.0, 0.0
        for gp in gains:
            for gq in gains:
                if gp.name == gq.name:
                    continue
                c = exact_chi(gq.M(), gp.M())
                low_p = min(gp.weight * _lmin(gp.P_o), _lmin(gp.P_c))
                up_q = gq.weight * float(np.linalg.eigvalsh(gq.P_o).max()) + float(np.linalg.eigvalsh(gq.P_c).max())
                chi_samp = max(chi_samp, up_q / low_p * (1 + SAFETY))
                if c > chi_exact:
                    chi_exact, pair = c, (gp.name, gq.name)
    chi = min(chi_exact, chi_samp)
    c0 = rate / lam if rate > 0 else 0.0
    zeta_star = math.log(max(chi, 1.0)) / c0 if c0 > 0 else math.inf
    tau_bound = (round_up(zeta_star / lam) if zeta_star > 0 else 0.0) if c0 > 0 else None
    return Theorem2(filters, rate, rate_mode.name, chi, chi_exact, chi_samp, pair, c0, zeta_star, tau_bound)


D13 = "Theorem 2, quadratic V_p = 4 nu_bar V_o + V_c with D1-D3 filters (derived, errata fixed)"
LMI_FLOOR = ("Theorem 2, flow-set decrease as one LMI per mode (filters from the LMI, not from D1-D3), relative "
             "thresholds floored at the D1-D3 rule's")
LMI_FREE = "Theorem 2, flow-set decrease as one LMI per mode, no threshold floor"
DIRECT = ("direct: one full quadratic form on (x, e) per mode in S, same flow-set LMI and threshold floor "
          "(comparison, not the paper's cascade construction)")


def _thresholds_text(t2: Theorem2) -> str:
    from certgen.design.min_bound_sampled import floors_of

    th = [v for pair in floors_of(t2.filters) for v in pair]
    mus = [min(f.mu_o, f.mu_c) for f in t2.filters]
    return f"min mu = {min(mus):.3g}, min relative threshold theta = {min(th):.3g}"


def _side_by_side(loaded: LoadedSpec, model: Model, objective: str, lam: float, t2: Theorem2, lmi_used: bool,
                  d13: Theorem2, floors: tuple[tuple[float, float], ...], checks: list[Check], proofs: list[Check],
                  compare: bool = True, floored: bool = True) -> tuple[list[object], float | None]:
    """Theorem 2's bound under every objective and construction, and the periodic lower bound of the
    unsampled loop. ``t2`` is the certificate's design, ``d13`` the D1-D3 design of the per-block objective
    (the same as ``t2`` unless the LMI design was chosen) and ``floors`` the relative thresholds of ``d13``."""
    from certgen.certificate import BoundEntry
    from certgen.errors import NumericalError
    from certgen.bounds.periodic import periodic_lower_bound
    from certgen.pipeline.cascade import design_modes
    from certgen.design.min_bound_sampled import direct_bound

    status = "failed" if any(c.status == "failed" for c in checks) else (
        "proved" if proofs and all(c.status == "proved" for c in proofs)
        and not any(sm.nonlinear for sm in model.sampled) else "passed")
    out: list[object] = [BoundEntry(objective=objective,
                                    construction=(LMI_FLOOR if floored else LMI_FREE) if lmi_used else D13,
                                    tau_a_bound=t2.tau_bound, status=status,
                                    detail="the certificate's objective" + (f"; {_thresholds_text(t2)}"
                                                                            if lmi_used else ""))]
    nonlinear = any(sm.nonlinear for sm in model.sampled)
    for other in ("lyapunov", "max-decay"):
        if not compare or other == objective or (nonlinear and other == "lyapunov"):
            continue
        if other == "max-decay" and lmi_used:  # the fallback design, already computed
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=d13.tau_bound, status="passed",
                                  detail="P verified by eigenvalues; not grid-checked"))
            continue
        try:
            st = design_modes(loaded, other, sampled=True)
            gains = [g for g in st.gains if isinstance(g, ModeGains)]
            val = None if st.reasons else theorem2(model, gains, lam).tau_bound
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=val, status="passed",
                                  detail="P verified by eigenvalues; not grid-checked"))
        except NumericalError as exc:
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=None, status="error",
                                  detail=str(exc)))
    if compare and not any(m.given is not None for m in model.modes):
        runs: list[tuple[str, str, tuple[tuple[float, float], ...] | None]] = []
        if not lmi_used or not floored:
            runs.append(("min-bound", LMI_FLOOR, floors))
        if not lmi_used or floored:
            runs.append(("min-bound, no threshold floor", LMI_FREE, None))
        for name, construction, fl in runs:
            try:
                _, t2o = _min_bound_design(model, lam, fl)
                warn = ("; the bound and the communication trade off: this rule samples far more often"
                        if fl is None else "")
                out.append(BoundEntry(objective=name, construction=construction, tau_a_bound=t2o.tau_bound,
                                      status="passed", detail="verified by generalised eigenvalues, not grid-checked "
                                      f"here; {_thresholds_text(t2o)}{warn}"))
            except NumericalError as exc:
                out.append(BoundEntry(objective=name, construction=construction, tau_a_bound=None, status="error",
                                      detail=str(exc)))
        try:
            val, _ = direct_bound(model, floors)
            out.append(BoundEntry(objective="min-bound", construction=DIRECT, tau_a_bound=val, status="passed",
                                  detail="rate by generalised eigenvalues, chi exact; not part of the certificate"))
        except NumericalError as exc:
            out.append(BoundEntry(objective="min-bound", construction=DIRECT, tau_a_bound=None, status="error",
                                  detail=str(exc)))
    known = [b.tau_a_bound for b in out if b.tau_a_bound is not None]  # type: ignore[attr-defined]
    lower = periodic_lower_bound(model, 2 * max(known + [1.0]), simulate=compare, key=loaded.sha256)
    return out, lower


def _min_bound_design(model: Model, lam: float, floors: tuple[tuple[float, float], ...] | None
                      ) -> tuple[list[ModeGains], Theorem2]:
    """Gains, filters, rate and chi from certgen.design.min_bound_sampled, verified, in Theorem 2's terms; ``floors``
    are the per-mode (theta_o*, theta_c*) the final relative thresholds must reach (None: no floor)."""
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import verify
    from certgen.design.min_bound import certified_rate
    from certgen.design.min_bound_sampled import design_sampled_min_bound

    d = design_sampled_min_bound(model, floors)
    gains: list[ModeGains] = []
    filters: list[FilterGains] = []
    for sm, Pc, W, gk, r in zip(model.sampled, d.P_c, d.W, d.gains, d.rates, strict=True):
        c = sm.cascade
        lo = verify(c.vertices("F"), W, "min-bound", "CLARABEL")
        lc = verify(c.vertices("A"), Pc, "min-bound", "CLARABEL")
        if lo.min_eig_P <= 0 or lc.min_eig_P <= 0 or lo.min_eig_Q <= 0 or lc.min_eig_Q <= 0:
            raise NumericalError(f"mode '{sm.name}': the LMI design's P fails verification")
        g = mode_gains(c, lo, lc, 1.0, sm.B_z, sm.B_z_set)
        a_p, gamma_p = certified_rate(c, lc.P, lo.P)  # V_p's own ISS rate along the unsampled cascade
        gains.append(replace(g, a_p=a_p, gamma_p=gamma_p))
        f = filter_coefficients(sm, g, gk["beta_o"], gk["rho_o"], gk["gamma_o"], gk["mu_o"], gk["beta_c"],
                                gk["rho_c"], gk["gamma_c"], gk["mu_c"], "min-bound LMI")
        filters.append(replace(f, rate=r))
    rate_f = min(filters, key=lambda f: f.rate)
    chi_exact, pair = 1.0, None
    for gp in gains:
        for gq in gains:
            if gp.name != gq.name:
                c2 = exact_chi(gq.M(), gp.M())
                if c2 > chi_exact or pair is None:
                    chi_exact, pair = max(c2, chi_exact), (gp.name, gq.name)
    rate = rate_f.rate
    c0 = rate / lam
    zeta_star = math.log(max(chi_exact, 1.0)) / c0
    tau = round_up(zeta_star / lam) if zeta_star > 0 else 0.0
    return gains, Theorem2(filters, rate, rate_f.name, chi_exact, chi_exact, chi_exact, pair, c0, zeta_star, tau)


def _verify_design(model: Model, gains: list[ModeGains], t2: Theorem2, lam: float, points: int,
                   lmi: bool) -> tuple[list[Check], list[Check], list[str]]:
    """The checks and proofs of one design (D1-D3 inequalities only when the filters come from them), with
    the proofs separately, and the reasons a D1-D3 flow-set decrease coefficient gives."""
    from certgen.check.proofs import prove_sampled

    reasons = []
    for f in [] if lmi else t2.filters:
        for k, label in (("k_o", "V_o"), ("k_c", "V_c"), ("k_eo", "eta_o"), ("k_ec", "eta_c")):
            if getattr(f, k) <= 0:
                reasons.append(f"mode '{f.name}': flow-set decrease fails: the coefficient of {label} in "
                               f"-d/dt(V_p + eta_o + eta_c) is {getattr(f, k):.6g} (must be > 0)")
    checks = sampled_checks(model, gains, t2.filters, lam, t2.rate, t2.chi, points, design_checks=not lmi)
    proofs = prove_sampled(model, gains, t2.filters, t2.rate, t2.chi)
    return checks + proofs, proofs, reasons


def analyze_sampled(loaded: LoadedSpec, options: object) -> Certificate:
    """Theorem 2 for linear sampled-output-feedback modes (see the module docstring)."""
    from certgen.pipeline.cascade import Options, design_modes, failed_check_reasons, mode_cert, solver_info
    from certgen.report.symbolic import build_symbolic

    assert isinstance(options, Options)
    spec = loaded.spec
    model = build_model(spec)
    lam = float(spec.design.lambda_)  # type: ignore[union-attr]
    objective = options.objective or spec.design.objective
    want_min_bound = objective == "min-bound"
    if want_min_bound:  # the per-block designs below serve as the fallback and for the comparison
        objective = "max-decay"
    tau_a = options.tau_a if options.tau_a is not None else spec.dwell.tau_a
    stage = design_modes(loaded, objective, sampled=True)
    reasons = list(stage.reasons)
    checks = list(stage.checks)
    gains = [g for g in stage.gains if isinstance(g, ModeGains)]
    ref = SpecRef(name=spec.name, path=loaded.file, sha256=loaded.sha256)
    theorem = "Theorem 2 (quadratic V_p, linear filters, psi(s) = c0 s)"
    base = dict(certgen_version=certgen.__version__, spec=ref, kind=model.kind, tau_a=tau_a, N0=spec.dwell.N0,
                theorem=theorem, solver=solver_info(), epsilon=None, rho=0.0)
    if reasons:
        return Certificate(verdict="not-certified", reasons=reasons, modes=[mode_cert(g) for g in gains],
                           chi_bar=None, chi_exact=None, chi_defchibar=None, chi_pair=None, a=None, a_mode=None,
                           tau_a_bound=None, checks=checks, **base)
    # objective selection (issue 8): the threshold-floored LMI design when its bound is smaller than the D1-D3
    # design's and it passes every check; otherwise D1-D3 of the per-block objective, and the theorem says why
    from certgen.design.min_bound_sampled import floors_of

    d13_gains, d13 = gains, theorem2(model, gains, lam)
    floors = floors_of(d13.filters)
    floored = getattr(spec.design, "threshold_floor", "d1-d3") == "d1-d3"
    lmi_design: tuple[list[ModeGains], Theorem2] | None = None
    if want_min_bound and not any(m.given is not None for m in model.modes):
        try:
            cand = _min_bound_design(model, lam, floors if floored else None)
            if d13.tau_bound is None or (cand[1].tau_bound is not None and cand[1].tau_bound < d13.tau_bound):
                lmi_design = cand
            else:
                theorem += (f"; the min-bound design's bound {cand[1].tau_bound!r} is not below D1-D3's "
                            f"{d13.tau_bound!r}, so max-decay is used")
        except NumericalError as exc:
            theorem += f"; min-bound failed ({exc}), max-decay used"
    new_checks: list[Check] = []
    proofs: list[Check] = []
    if lmi_design is not None:
        gains, t2 = lmi_design
        new_checks, proofs, new_reasons = _verify_design(model, gains, t2, lam, options.points, lmi=True)
        bad = new_reasons + failed_check_reasons(new_checks)
        if bad:
            theorem += f"; the min-bound design failed a check ({bad[0]}), max-decay used"
            lmi_design = None
    if lmi_design is not None:
        objective = "min-bound"
        theorem = ("Theorem 2 (quadratic V_p, linear filters, psi(s) = c0 s), with the flow-set decrease "
                   "certified directly as one LMI per mode (D1-D3 are a sufficient condition for it) and the "
                   "relative event thresholds mu_o^2 rho_o / beta_o, mu_c^2 rho_c / (4 beta_c) floored per mode at "
                   "those of the D1-D3 design, so the rule is never finer than D1-D3's in that sense"
                   if floored else
                   "Theorem 2 (quadratic V_p, linear filters, psi(s) = c0 s), with the flow-set decrease "
                   "certified directly as one LMI per mode and NO threshold floor (design.threshold_floor: none): "
                   "the smallest bound, with event thresholds far finer than D1-D3's, so this rule samples far "
                   "more often")
    else:
        gains, t2 = d13_gains, d13
        new_checks, proofs, new_reasons = _verify_design(model, gains, t2, lam, options.points, lmi=False)
    reasons += new_reasons
    checks += new_checks
    base["theorem"] = theorem
    filters, rate, rate_mode, chi, chi_exact, chi_samp, pair = (t2.filters, t2.rate, t2.rate_mode, t2.chi,
                                                                t2.chi_exact, t2.chi_samp, t2.pair)
    c0, zeta_star, tau_bound = t2.c0, t2.zeta_star, t2.tau_bound
    a_min = min(g.a_p for g in gains)
    from certgen.model.region import sampled_region

    region_cert, region_checks, region_reason = sampled_region(model, gains, filters, chi, tau_bound,
                                                               float(spec.dwell.N0))
    checks += region_checks
    if region_reason:
        reasons.append(region_reason)
    reasons += failed_check_reasons(checks)
    bounds, lower = _side_by_side(loaded, model, objective, lam, t2, lmi_design is not None, d13, floors, checks,
                                  proofs, options.compare, floored)
    if tau_bound is None:
        reasons.append(f"no ADT bound: the flow-set decrease rate lambda c0 = {rate:.6g} (mode '{rate_mode}') "
                       "is not positive")
    elif tau_a is not None and not tau_a > tau_bound:
        reasons.append(f"proposed tau_a = {tau_a:.6g} is not above the certified bound {tau_bound:.6g} "
                       f"(Theorem 2: lambda tau_a > zeta* = ln(chi)/c0 with chi = {chi:.6g}, c0 = {c0:.6g}, "
                       f"lambda = {lam:g})")
    # a regional claim counts the initial filter states in its initial set: start them well inside it
    eta0 = ETA0 if region_cert is None else min(ETA0, region_cert.initial_level / 4)
    sampling = Sampling(
        lambda_=lam, c0=c0, zeta_star=zeta_star if math.isfinite(zeta_star) else None, chi=chi, chi_chisamp=chi_samp,
        modes=[SamplingMode(name=f.name, beta_o=f.beta_o, rho_o=f.rho_o, gamma_o=f.gamma_o, mu_o=f.mu_o,
                            beta_c=f.beta_c, rho_c=f.rho_c, gamma_c=f.gamma_c, mu_c=f.mu_c, c0_p=f.rate / lam,
                            eta0_o=eta0, eta0_c=eta0) for f in filters],
        event_rule=event_rule_text(filters, eta0, region_cert is not None), inter_event_lower_bound=INTER_EVENT,
        corollary1_tau_a_bound=round_up(math.log(chi) / a_min) if chi > 1 else 0.0)
    sym = build_symbolic([g.name for g in gains], [g.weight for g in gains], [g.P_o for g in gains],
                         [g.P_c for g in gains], c0, sampled=True)
    a_mode = min(gains, key=lambda g: g.a_p)
    return Certificate(
        verdict="not-certified" if reasons else "certified", reasons=reasons, modes=[mode_cert(g) for g in gains],
        chi_bar=chi, chi_exact=chi_exact, chi_defchibar=chi_samp, chi_pair=list(pair) if pair else None,
        a=a_mode.a_p, a_mode=a_mode.name, tau_a_bound=tau_bound, checks=checks, sampling=sampling, V=sym.V,
        objective=objective, bounds=bounds, tau_a_periodic_lower=lower, regional=region_cert is not None,
        region=region_cert, W=sym.W, **base)


__all__ = ["FilterGains", "design_filters", "given_filters", "filter_coefficients", "analyze_sampled",
           "flow_margin_builder", "flow_points", "flow_matrix", "sampled_checks", "TOL"]
