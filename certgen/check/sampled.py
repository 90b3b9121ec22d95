"""Checks of the sampled-data design: D1-D3 inequalities, the flow-set decrease on grids and as a matrix.

The claim is S' <= -r S on the flow set, S = V_p + eta_o + eta_c (docs/derivations.md §5).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from certgen.bounds.cascade import ModeGains
from certgen.bounds.filters import FilterGains, e_budget
from certgen.certificate import Check
from certgen.check.cascade import set_kinks
from certgen.check.grid import grid_check, pd_check, psd_check, sample_points
from certgen.model.core import LinearLoop, Model, SampledMode
from certgen.numeric import Array
from certgen.numeric import lmin as _lmin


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
         (g.weight * g.gamma_o + f.gammaf_o) * f.mu_o**2, (1 - lam) * f.beta_o, False),
        ("D2 (input): (gamma_c_d + gamma_c^f) mu_c^2 <= (1 - lambda) beta_c",
         (g.gamma_c_d + f.gammaf_c) * f.mu_c**2, (1 - lam) * f.beta_c, False),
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


def flow_margin_builder(sm: SampledMode, g: ModeGains, f: FilterGains, rate: float,
                        loop: LinearLoop | None = None) -> Callable[[Any], Any]:
    """casadi margin of  S' <= -rate S  on the real closed loop, in w = (x, e, d_y, d_z, s_o, s_c).

    The filter states are parametrised as eta = s^2 so the margin is homogeneous of degree 2 in w; the
    caller puts d_y, d_z inside (or on the boundary of) the flow set |d_y| <= mu_o s_o, |d_z| <= mu_c s_c.
    ``loop``: the matrices of one member of a family mode (else the mode's own dynamics).
    """
    from certgen.check.grid import mat

    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    maps = casadi_maps(sm, loop)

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
        eo_dot = -f.beta_o * eta_o + f.rho_o * ca.sumsqr(y) + f.gammaf_o * ca.sumsqr(y - y_d)
        ec_dot = -f.beta_c * eta_c + f.rho_c * ca.sumsqr(z) / 4 + f.gammaf_c * ca.sumsqr(z - z_d)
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


def casadi_maps(sm: SampledMode, loop: LinearLoop | None = None) -> CasadiMaps:
    """Linear modes through their matrices (``loop``'s, for one member of a family), nonlinear ones through
    their parsed expressions."""
    from certgen.check.grid import mat

    sym = sm.symbolic
    if sym is None:
        lp = _one_loop(sm, loop)
        return CasadiMaps(f=lambda x, u: mat(lp.A, x) + mat(lp.B, u), h=lambda x: mat(lp.C, x),
                          fo=lambda z, u, y: mat(lp.A, z) + mat(lp.B, u) + mat(lp.L, y - mat(lp.C, z)),
                          k=lambda z: -mat(lp.K, z))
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


def _one_loop(sm: SampledMode, loop: LinearLoop | None) -> LinearLoop:
    """``loop``, else the mode's one linear loop; a family's mode has several, so the caller names the member."""
    if loop is not None:
        return loop
    if sm.family:
        raise ValueError(f"mode '{sm.name}' ranges over a parameter box: name the member (loop=)")
    return sm.loops()[0]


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


def flow_matrix(sm: SampledMode, g: ModeGains, f: FilterGains, rate: float,
                loop: LinearLoop | None = None) -> Array | None:
    """The flow-set claim with eta at its flow-set minimum, as a symmetric matrix N in (x, e, d_y, d_z):
    the claim holds on the whole flow set iff N >= 0, provided the eta coefficients beta - rate are >= 0
    (then the margin increases with eta and eta = |d|^2 / mu^2 is the worst case). None otherwise.
    ``loop``: one member of a family mode (N is affine in (A, B), so N >= 0 at every member covers the box)."""
    if sm.nonlinear or f.beta_o - rate < 0 or f.beta_c - rate < 0 or f.mu_o <= 0 or f.mu_c <= 0:
        return None
    lp = _one_loop(sm, loop)
    n, ny = lp.A.shape[0], lp.C.shape[0]
    dim = 3 * n + ny
    BK = lp.B @ lp.K
    Acl, F = lp.A - BK, lp.A - lp.L @ lp.C
    I_n = np.eye(n)
    # linear maps from v = (x, e, d_y, d_z) to xdot, edot, y, z, d_y, d_z
    X = np.hstack([I_n, 0 * I_n, np.zeros((n, ny)), 0 * I_n])
    E = np.hstack([0 * I_n, I_n, np.zeros((n, ny)), 0 * I_n])
    Dy = np.hstack([np.zeros((ny, 2 * n)), np.eye(ny), np.zeros((ny, n))])
    Dz = np.hstack([np.zeros((n, 2 * n + ny)), I_n])
    Xdot = Acl @ X - BK @ E - BK @ Dz
    Edot = F @ E + lp.L @ Dy
    Y = lp.C @ X
    Z = X + E

    def sym(M: Array) -> Array:
        return 0.5 * (M + M.T)

    vp = g.weight * E.T @ g.P_o @ E + X.T @ g.P_c @ X
    vdot = sym(2 * g.weight * E.T @ g.P_o @ Edot + 2 * X.T @ g.P_c @ Xdot)
    eta_o = Dy.T @ Dy / f.mu_o**2
    eta_c = Dz.T @ Dz / f.mu_c**2
    eo_dot = -f.beta_o * eta_o + f.rho_o * Y.T @ Y + f.gammaf_o * Dy.T @ Dy
    ec_dot = -f.beta_c * eta_c + f.rho_c * Z.T @ Z / 4 + f.gammaf_c * Dz.T @ Dz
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
            from certgen.model.region import box_points

            # radial scaling keeps the flow-set cone |d| <= mu s; large spheres land on the box boundary
            pts = box_points(pts, coords, region)
        r = max(rate, 0.0)
        name = "flow set: d/dt (V_p + eta_o + eta_c) <= -lambda c0 (V_p + eta_o + eta_c)"
        detail = f"real closed loop; lambda c0 = {r!r}; 60% of points on the event boundary"
        if sm.family:
            out += _family_flow_checks(sm, g, f, r, name, detail, coords, pts)
            continue
        out.append(grid_check(name, sm.name, flow_margin_builder(sm, g, f, r), coords, pts, detail=detail))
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
    out += switch_checks(gains, chi)
    return out


def _family_flow_checks(sm: SampledMode, g: ModeGains, f: FilterGains, r: float, name: str, detail: str,
                        coords: list[str], pts: Array) -> list[Check]:
    """The flow-set claim of a mode over a parameter box: on the grid at every member (vertex) and every sampled
    parameter point (the worst is kept), and as a quadratic form at every member, which covers the box (N is affine
    in (A, B)); the sampled points' forms are evidence of the same."""
    assert sm.members is not None
    loops = list(sm.members) + list(sm.samples or ())
    where = f" (every vertex of the box and {len(sm.samples or ())} sampled parameter points)"
    grids = [grid_check(name + where, sm.name, flow_margin_builder(sm, g, f, r, lp), coords, pts, detail=detail)
             for lp in loops]
    out = [min(grids, key=_worst_first)]
    forms = [flow_matrix(sm, g, f, r, lp) for lp in loops]
    if all(N is not None for N in forms):
        checks = [psd_check("flow set (eta at its flow-set minimum): quadratic form >= 0" + where, sm.name, N)
                  for N in forms if N is not None]
        worst = min(checks, key=_worst_first)
        out.append(worst.model_copy(update={"detail": "exact reduction: the margin grows with eta when beta >= "
                                            "lambda c0, so eta = |d|^2/mu^2 is the worst case; N is affine in "
                                            f"(A, B), so N >= 0 at the {len(sm.members)} vertices covers the box"}))
    return out


def _worst_first(c: Check) -> tuple[bool, float]:
    """Sort key: a failed check before a passed one, then the smaller margin."""
    return (c.status != "failed", c.worst_margin if c.worst_margin is not None else -math.inf)


def switch_checks(gains: list[ModeGains], chi: float) -> list[Check]:
    """S+ <= max(chi, 1) S at every switch (G_sw keeps x and z and resamples both channels)."""
    out: list[Check] = []
    names = [g.name for g in gains]
    for i, p in enumerate(names):
        for j, q in enumerate(names):
            if i == j:
                continue
            Mp, Mq = gains[i].M(), gains[j].M()
            out.append(psd_check("switch (G_sw): max(chi, 1) M_p - M_q >= 0, so S+ <= max(chi, 1) S",
                                 f"{p}->{q}", max(chi, 1.0) * Mp - Mq))
    return out
