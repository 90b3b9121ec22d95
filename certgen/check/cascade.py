"""The cascade checks (Sections 2-3): every inequality Corollary 1 / Theorem 1 relies on, per mode and per
switch, by eigenvalues and on sampled grids of the real vector field (the engine is :mod:`certgen.check.grid`),
with IPOPT falsification for nonlinear modes. A margin is ``rhs - lhs`` divided by |w|^2."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from certgen.bounds.cascade import ModeGains, SwitchBound
from certgen.certificate import Check
from certgen.check.grid import (
    DEFAULT_POINTS,
    _Rhs,
    grid_check,
    mat,
    pd_check,
    psd_check,
    quad,
    sample_points,
)
from certgen.model.core import CascadeMode, Jump, Model
from certgen.numeric import Array


def _split(w: Any, sizes: Sequence[int]) -> list[Any]:
    out, k = [], 0
    for s in sizes:
        out.append(w[k : k + s])
        k += s
    return out


def cascade_checks(model: Model, gains: Sequence[ModeGains], sb: SwitchBound, points: int = DEFAULT_POINTS,
                   seed: int = 0) -> list[Check]:
    """Every inequality that Corollary 1 / Theorem 1 uses, by eigenvalues and on sampled points (inside
    the declared region for a regional certificate, where the enclosures hold).

    Per mode: P_o, P_c > 0 and Q_o, Q_c > 0 (lmi); V_o' <= -a_o V_o + gamma_o |d|^2,
    V_c' <= -a_c V_c + gamma_c V_o and V_p' <= -a_p V_p + gamma_p |d|^2 along the real vector field
    (grid), the last also as a matrix inequality (lmi). Per switch p -> q:
    V_q(J z + E d) <= chi_bar V_p(z) + rho |d|^2 (lmi and grid).
    """
    import scipy.linalg as sla


    nc, no, nd = model.n_c, model.n_o, model.n_d
    xs = [f"x{i + 1}" for i in range(nc)]
    es = [f"e{i + 1}" for i in range(no)]
    ds = [f"d{i + 1}" for i in range(nd)]
    out: list[Check] = []
    by_name: dict[str, ModeGains] = {}
    for mode, g in zip(model.modes, gains, strict=True):
        by_name[g.name] = g
        for label, sol in (("o", g.lyap_o), ("c", g.lyap_c)):
            out.append(pd_check(f"P_{label} > 0", g.name, sol.P))
            out.append(pd_check(f"Q_{label} = -(A'P_{label} + P_{label}A) > 0", g.name, sol.Q))
        Po, Pc, w = g.P_o, g.P_c, g.weight

        # a mode over a parameter box is checked at its nominal matrices and at every sampled parameter point
        rhss = [cascade_rhs(mode)] + [_matrix_rhs(*mats) for mats in (mode.samples or ())]
        at = "" if mode.samples is None else f" (nominal and {len(mode.samples)} sampled parameter points)"

        def vo_margin(fx: _Rhs, fe: _Rhs, g: ModeGains = g) -> Callable[[Any], Any]:
            def m(v: Any) -> Any:
                e, d = _split(v, (no, nd))
                edot = fe(e, d)
                vdot = 2 * _dot(e, mat(g.P_o, edot))
                return -g.a_o * quad(g.P_o, e) + g.gamma_o * _sumsqr(d) - vdot
            return m

        def vc_margin(fx: _Rhs, fe: _Rhs, g: ModeGains = g) -> Callable[[Any], Any]:
            def m(v: Any) -> Any:
                x, e = _split(v, (nc, no))
                xdot = fx(x, e)
                return -g.a_c * quad(g.P_c, x) + g.gamma_c * quad(g.P_o, e) - 2 * _dot(x, mat(g.P_c, xdot))
            return m

        def vp_margin(fx: _Rhs, fe: _Rhs, g: ModeGains = g) -> Callable[[Any], Any]:
            def m(v: Any) -> Any:
                x, e, d = _split(v, (nc, no, nd))
                xdot = fx(x, e)
                edot = fe(e, d)
                vp = g.weight * quad(g.P_o, e) + quad(g.P_c, x)
                vdot = 2 * g.weight * _dot(e, mat(g.P_o, edot)) + 2 * _dot(x, mat(g.P_c, xdot))
                return -g.a_p * vp + g.gamma_p * _sumsqr(d) - vdot
            return m

        kinks = mode.nonlinear and mode.exprs is not None
        pts_o = cascade_points(model, es + ds, points, seed, kinks)
        pts_c = cascade_points(model, xs + es, points, seed + 1, kinks)
        pts_p = cascade_points(model, xs + es + ds, points, seed + 2, kinks)
        claims = (("V_o' <= -a_o V_o + gamma_o |d|^2", vo_margin, es + ds, pts_o),
                  ("V_c' <= -a_c V_c + gamma_c V_o", vc_margin, xs + es, pts_c),
                  ("V_p' <= -a_p V_p + gamma_p |d|^2", vp_margin, xs + es + ds, pts_p))
        for name, make, coords, pts in claims:
            results = [grid_check(name + at, g.name, make(fx, fe), coords, pts) for fx, fe in rhss]
            out.append(min(results, key=lambda c: c.worst_margin if c.worst_margin is not None else math.inf))
            if mode.nonlinear and mode.exprs is not None:
                fx0, fe0 = rhss[0]
                out.append(falsify_in_region(model, name, g.name, make(fx0, fe0), coords, pts))
        # the same inequality as a quadratic form in (x, e, d): it holds iff this matrix is <= 0 (for an
        # LDI at every vertex, the form being affine in the vertex matrices); the worst vertex is kept
        worst: Check | None = None
        for A, B, F, G in itertools.product(*(mode.vertices(k) for k in "ABFG")):
            big = decrease_matrix(A, B, F, G, Pc, Po, w, g.a_p, g.gamma_p)
            chk = psd_check("V_p' <= -a_p V_p + gamma_p |d|^2 (as a matrix inequality"
                            + (", every vertex of the enclosure)" if mode.nonlinear else ")"), g.name, -big)
            if worst is None or (chk.worst_margin or 0.0) < (worst.worst_margin or 0.0):
                worst = chk
        assert worst is not None
        out.append(worst)
    for (p, q), jump in sorted(model.jumps.items()):
        gp, gq = by_name[p], by_name[q]
        Mp, Mq = gp.M(), gq.M()
        rho = sb.rho if np.any(jump.E) else 0.0
        chi = sb.chi_bar

        def jump_margin(v: Any, jump: Jump = jump, Mp: Array = Mp, Mq: Array = Mq,
                        rho: float = rho, chi: float = chi) -> Any:
            z, d = _split(v, (nc + no, nd))
            zp = mat(jump.J, z) + mat(jump.E, d)
            return chi * quad(Mp, z) + rho * _sumsqr(d) - quad(Mq, zp)

        pts = cascade_points(model, xs + es + ds, points, seed + 3)
        label = f"{p}->{q}"
        out.append(grid_check("V_q(x+, e+) <= chi_bar V_p(x, e) + rho |d|^2", label, jump_margin,
                              xs + es + ds, pts))
        if not np.any(jump.E):
            out.append(psd_check("chi_bar M_p - J'M_q J >= 0", label, chi * Mp - jump.J.T @ Mq @ jump.J))
        else:
            big = sla.block_diag(chi * Mp, rho * np.eye(nd))
            JE = np.hstack([jump.J, jump.E])
            out.append(psd_check("[chi_bar M_p, 0; 0, rho I] - [J E]'M_q[J E] >= 0", label,
                                 big - JE.T @ Mq @ JE))
    return out


#: values at and next to the kinks of abs, sign (0) and sat (+-1)
KINKS = (0.0, 1e-7, -1e-7, 1.0, -1.0, 1 + 1e-7, 1 - 1e-7, -1 + 1e-7, -1 - 1e-7)


def falsify_in_region(model: Model, name: str, mode: str, margin: Callable[[Any], Any], coords: Sequence[str],
                      pts: Array) -> Check:
    """IPOPT from the five worst grid points (certgen.check.falsify), inside the region when one is declared."""
    from certgen.check.falsify import falsify_check, with_box, worst_points

    region = getattr(model, "region", None)
    cons = None
    if region is not None:
        dmax = region.disturbance
        box = {**region.box, **({c: (-dmax, dmax) for c in coords if c.startswith("d")} if dmax > 0 else {})}
        cons = with_box(lambda w: [], coords, box)
    return falsify_check(name, mode, margin, coords, worst_points(margin, pts, 5), cons)


def set_kinks(pts: Array, rng: np.random.Generator, ncols: int | None = None) -> None:
    """Put one coordinate (among the first ``ncols``) of a tenth of the rows at or next to a kink of
    abs/sat (in place): uniform samples almost never land on the switching surfaces."""
    rows = rng.choice(pts.shape[0], pts.shape[0] // 10, replace=False)
    cols = rng.integers(0, pts.shape[1] if ncols is None else ncols, rows.size)
    pts[rows, cols] = rng.choice(KINKS, rows.size)


def cascade_points(model: Model, coords: Sequence[str], count: int, seed: int, kinks: bool = False) -> Array:
    """sample_points, pulled into the model's region when it declares one (disturbance clipped to its
    bound), then, when ``kinks``, a tenth of the rows with one coordinate at or next to a kink (after the
    scaling, which would move them; kink values outside the region are clipped back into it)."""
    pts = sample_points(len(coords), count, seed)
    region = getattr(model, "region", None)
    clip: dict[str, tuple[float, float]] = {}
    if region is not None:
        from certgen.model.region import box_points

        dmax = region.disturbance
        # with no disturbance declared the enclosures leave d unbounded (nonlinear.cascade_box): so do the points
        clip = {c: (-dmax, dmax) for c in coords if c.startswith("d")} if dmax > 0 else {}
        pts = box_points(pts, coords, region, extra=count // 4, seed=seed, clip=clip)
    if kinks:
        set_kinks(pts, np.random.default_rng(seed + 7919))
        if region is not None:
            bounds = {**region.box, **clip}
            lo = np.array([bounds.get(c, (-np.inf, np.inf))[0] for c in coords])
            hi = np.array([bounds.get(c, (-np.inf, np.inf))[1] for c in coords])
            pts = np.clip(pts, lo, hi)
    return pts


def _matrix_rhs(A: Array, B: Array, F: Array, G: Array) -> tuple[_Rhs, _Rhs]:
    """x' = A x + B e and e' = F e + G d as casadi builders, for given matrices."""
    return (lambda x, e: mat(A, x) + mat(B, e)), (lambda e, d: mat(F, e) + mat(G, d))


def cascade_rhs(mode: CascadeMode) -> tuple[_Rhs, _Rhs]:
    """casadi builders of x' = f_c(x, e) and e' = f_o(e, d): the matrices for a linear mode, the parsed
    expressions (the true vector field, not its enclosure) for a nonlinear one."""

    cx = mode.exprs
    if cx is None:
        return (lambda x, e: mat(mode.A, x) + mat(mode.B, e)), (lambda e, d: mat(mode.F, e) + mat(mode.G, d))
    from certgen.model.nonlinear import casadi_vector


    def env(names: tuple[object, ...], vec: Any) -> dict[object, Any]:
        return {s: vec[i] for i, s in enumerate(names)}

    return (lambda x, e: casadi_vector(cx.f_c, {**env(cx.xs, x), **env(cx.es, e)}),
            lambda e, d: casadi_vector(cx.f_o, {**env(cx.es, e), **env(cx.ds, d)}))


def _dot(a: Any, b: Any) -> Any:
    import casadi as ca

    return ca.dot(a, b)


def _sumsqr(a: Any) -> Any:
    import casadi as ca

    return ca.sumsqr(a)


def decrease_matrix(A: Array, B: Array, F: Array, G: Array, Pc: Array, Po: Array, w: float, a: float,
                    gamma: float) -> Array:
    """The matrix of V_p' + a V_p - gamma |d|^2 as a quadratic form in (x, e, d), V_p = x'P_c x + w e'P_o e: the
    decrease V_p' <= -a V_p + gamma |d|^2 holds iff it is <= 0 (docs/derivations.md §2)."""
    nc, nd = Pc.shape[0], G.shape[1]
    return np.asarray(np.block([
        [A.T @ Pc + Pc @ A + a * Pc, Pc @ B, np.zeros((nc, nd))],
        [B.T @ Pc, w * (F.T @ Po + Po @ F) + a * w * Po, w * Po @ G],
        [np.zeros((nd, nc)), w * G.T @ Po, -gamma * np.eye(nd)],
    ]))
