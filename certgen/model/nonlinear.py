"""Nonlinear sampled-output-feedback modes: expressions -> derived dynamics -> polytopic enclosures.

With e = z - x, d_y = y_d - y, d_z = z_d - z and w = e + d_z (so u_d = k(x + w)):

    e' = phi(x, e, d_y) = f_o(x + e, k(x + w), h(x) + d_y) - f(x, k(x + w))
    x' = F(x, w)         = f(x, k(x + w))

(L4) needs phi(x, e, 0) =: phi_0(e) free of x and of d_z (then the error is a cascade stage driven by
d_y), which sympy checks structurally. By Clarke's mean-value theorem, for globally Lipschitz
expressions

    phi_0(e)          = A_o(e) e,  A_o(e) in co{vertices of the box enclosure of d phi_0 / d e},
    phi - phi_0       = G(.) d_y,  G(.)   in co{vertices of the box of d phi / d d_y over all (x, e, d_y)},
    F(x, 0)           = A_c(x) x,  F(x, w) - F(x, 0) = B(.) w, both with box enclosures,

with the boxes computed by interval arithmetic on the expression trees (certgen.numeric.interval), over the
whole space. The vertices enter the LMIs (one P per block, common to its vertices), and the ISS
constants take the worst vertex. An unbounded entry means the term is not globally Lipschitz.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from certgen.errors import SpecError
from certgen.numeric import Array
from certgen.numeric.interval import INF, Interval, jacobian_box

MAX_UNCERTAIN = 10  # at most 2**10 vertices per block


@dataclass(frozen=True)
class SymbolicMode:
    """The sympy form of one sampled mode and its derived dynamics."""

    name: str
    n: int
    nu: int
    ny: int
    xs: tuple[Any, ...]
    es: tuple[Any, ...]
    ws: tuple[Any, ...]
    dys: tuple[Any, ...]
    f: tuple[Any, ...]  # plant rhs in (x, u)
    h: tuple[Any, ...]
    fo: tuple[Any, ...]  # observer rhs in (z, u, y)
    k: tuple[Any, ...]
    us: tuple[Any, ...]
    zs: tuple[Any, ...]
    ys: tuple[Any, ...]
    phi: tuple[Any, ...]  # e' in (x, e, w, d_y)
    F: tuple[Any, ...]  # x' in (x, w)


def symbolic_mode(m: Any, index: int) -> SymbolicMode:
    """Parse one spec mode (matrix parts become expressions too) and derive e' and x'."""
    import sympy as sp

    from certgen.spec.expr import make_symbols, parse_expression

    p = f"modes[{index}]"
    pl, ob, co = m.plant, m.observer, m.controller
    if pl.A is not None:
        n, ny, nu = len(pl.A), len(pl.C), len(pl.B[0])
    else:
        n, ny = len(pl.f), len(pl.h)
        nu = len(co.K) if co.K is not None else len(co.k)
    xs = [f"x{i + 1}" for i in range(n)]
    zs = [f"z{i + 1}" for i in range(n)]
    us = [f"u{i + 1}" for i in range(nu)]
    ys = [f"y{i + 1}" for i in range(ny)]
    S = make_symbols(xs + zs + us + ys)
    X = sp.Matrix([S[v] for v in xs])
    Z = sp.Matrix([S[v] for v in zs])
    U = sp.Matrix([S[v] for v in us])
    Y = sp.Matrix([S[v] for v in ys])

    def mat(rows: list[list[float]]) -> Any:
        # the decimal a spec author wrote (repr round-trips the float), as an exact rational
        return sp.Matrix([[sp.Rational(Fraction(repr(float(v)))) for v in row] for row in rows])

    if pl.A is not None:
        A, B, C = mat(pl.A), mat(pl.B), mat(pl.C)
        f = list(A * X + B * U)
        h = list(C * X)
    else:
        f = [parse_expression(t, f"{p}.plant.f[{j}]", {**{v: S[v] for v in xs}, **{v: S[v] for v in us}})
             for j, t in enumerate(pl.f)]
        h = [parse_expression(t, f"{p}.plant.h[{j}]", {v: S[v] for v in xs}) for j, t in enumerate(pl.h)]
    if ob.L is not None:
        A, B, C, L = mat(pl.A), mat(pl.B), mat(pl.C), mat(ob.L)
        fo = list(A * Z + B * U + L * (Y - C * Z))
    else:
        syms = {v: S[v] for v in zs + us + ys}
        fo = [parse_expression(t, f"{p}.observer.f[{j}]", syms) for j, t in enumerate(ob.f)]
    if co.K is not None:
        k = list(-mat(co.K) * Z)
    else:
        k = [parse_expression(t, f"{p}.controller.k[{j}]", {v: S[v] for v in zs}) for j, t in enumerate(co.k)]
    es = sp.symbols(f"e1:{n + 1}", real=True)
    ws = sp.symbols(f"w1:{n + 1}", real=True)
    dys = sp.symbols(f"dy1:{ny + 1}", real=True)
    # u_d = k(x + w); y_d = h(x) + d_y; z = x + e
    ud = [ki.xreplace({Z[i]: X[i] + ws[i] for i in range(n)}) for ki in k]
    sub_u = {U[i]: ud[i] for i in range(nu)}
    F = [fi.xreplace(sub_u) for fi in f]
    yd = [h[i] + dys[i] for i in range(ny)]
    sub_o = {**{Z[i]: X[i] + es[i] for i in range(n)}, **sub_u, **{Y[i]: yd[i] for i in range(ny)}}
    phi = [fo[i].xreplace(sub_o) - F[i] for i in range(n)]
    return SymbolicMode(m.name, n, nu, ny, tuple(X), tuple(es), tuple(ws), tuple(dys), tuple(f), tuple(h),
                        tuple(fo), tuple(k), tuple(U), tuple(Z), tuple(Y), tuple(phi), tuple(F))


def check_lipschitz(m: Any, index: int, sm: SymbolicMode) -> None:
    """Every given expression must have a bounded Jacobian over the whole space (global certificate)."""
    parts = [("plant.f", sm.f, sm.xs + sm.us), ("plant.h", sm.h, sm.xs), ("observer.f", sm.fo, sm.zs + sm.us + sm.ys),
             ("controller.k", sm.k, sm.zs)]
    for label, exprs, variables in parts:
        require_lipschitz(list(exprs), list(variables), f"modes[{index}].{label}")


def require_lipschitz(exprs: list[Any], variables: list[Any], path: str,
                      box: Mapping[Any, Interval] | None = None) -> None:
    """Each expression of the list at ``path`` has a bounded Jacobian enclosure over ``box`` (default: the
    whole space; with a declared region, over the region)."""
    box = box or {}
    jac = _safe_box(exprs, variables, path, box)
    for j, row in enumerate(jac):
        for v, iv in zip(variables, row, strict=True):
            if not iv.bounded:
                if box:
                    free = sorted(str(u) for u in exprs[j].free_symbols
                                  if u not in box or not box[u].bounded)
                    if not free:
                        raise SpecError(f"{path}[{j}]",
                                        f"{exprs[j]}: interval arithmetic finds no bound on its derivative in {v} at "
                                        "some point of the declared region, although every variable in it is bounded "
                                        "(sqrt or sign at 0, for instance); a box cannot fix this: rewrite the term "
                                        "(e.g. x1*abs(x1) for x1**2*sign(x1)) or drop it")
                    what = [f"region.disturbance (for {u})" if re.fullmatch(r"d[0-9]+", u) else f"{u} in region.box"
                            for u in free]
                    raise SpecError(f"{path}[{j}]",
                                    f"{exprs[j]} has an unbounded derivative in {v} on the declared region; "
                                    f"declare {', '.join(what)}")
                raise SpecError(f"{path}[{j}]",
                                f"{exprs[j]} has an unbounded derivative in {v} over the whole space (not globally "
                                "Lipschitz); certgen certifies such terms only on a declared region: add "
                                "region: {box: {x1: [lo, hi], ...}} to the spec (the certificate is then regional)")


def _safe_box(exprs: list[Any], variables: list[Any], path: str,
              box: Mapping[Any, Interval] | None = None) -> list[list[Interval]]:
    """jacobian_box with arithmetic failures (domain errors, overflow, unsupported powers) as spec errors."""
    box = box or {}
    where = "on the declared region" if box else "over the whole space"
    for j, ex in enumerate(exprs):
        try:
            jacobian_box([ex], variables, box)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            raise SpecError(f"{path}[{j}]", f"{ex}: cannot enclose its derivative {where} ({exc}); "
                            "certgen needs Lipschitz, everywhere-defined terms") from None
    return jacobian_box(exprs, variables, box)


def _vertices(box: list[list[Interval]], what: str, mode: str, regional: bool = False,
              culprits: str = "") -> list[Array]:
    lo = np.array([[iv.lo for iv in row] for row in box], dtype=float)
    hi = np.array([[iv.hi for iv in row] for row in box], dtype=float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        if regional:
            hint = (f"bound {culprits} in region.box" if culprits else
                    "every variable in it is bounded, so a term is not Lipschitz at some point of the region")
            raise SpecError("region.box", f"mode {mode}: {what}: the Jacobian enclosure is unbounded on the "
                            f"declared region; {hint}")
        raise SpecError(f"mode {mode}", f"{what}: unbounded Jacobian enclosure (not globally Lipschitz); add "
                        "region: {box: ...} for a regional certificate")
    # interval arithmetic here rounds to nearest, not outward: widen every uncertain entry by a few ulps
    # (point entries come from exact integer arithmetic and stay points, so no vertex is added)
    unc = hi > lo
    lo = np.where(unc, lo - 4 * np.spacing(np.abs(lo)), lo)
    hi = np.where(unc, hi + 4 * np.spacing(np.abs(hi)), hi)
    idx = list(zip(*np.nonzero(hi > lo), strict=True))
    if len(idx) > MAX_UNCERTAIN:
        raise SpecError(f"mode {mode}", f"{what}: {len(idx)} uncertain Jacobian entries; at most {MAX_UNCERTAIN}")
    out = []
    for choice in itertools.product((0, 1), repeat=len(idx)):
        M = lo.copy()
        for (i, j), c in zip(idx, choice, strict=True):
            M[i, j] = hi[i, j] if c else lo[i, j]
        M.setflags(write=False)
        out.append(M)
    return out


@dataclass(frozen=True)
class Enclosure:
    """Vertex sets of one nonlinear mode: A_c (x' at w = 0), B (w gain), A_o (e' at d_y = 0), G (d_y gain),
    H (output map); boxes kept for the report."""

    A_c: tuple[Array, ...]
    B: tuple[Array, ...]
    A_o: tuple[Array, ...]
    G: tuple[Array, ...]
    H: tuple[Array, ...]
    boxes: dict[str, list[list[tuple[float, float]]]]
    reasons: tuple[str, ...]


def sampled_box(sm: SymbolicMode, region: Any) -> dict[Any, Interval]:
    """The region as intervals of the enclosure variables x, e, w = e + d_z and d_y ({} when global)."""
    if region is None:
        return {}
    box: dict[Any, Interval] = {}
    for i, x in enumerate(sm.xs):
        box[x] = region.interval(f"x{i + 1}")
    for i, (e, w) in enumerate(zip(sm.es, sm.ws, strict=True)):
        box[e] = region.interval(f"e{i + 1}")
        box[w] = box[e] + region.interval(f"dz{i + 1}")
    for i, d in enumerate(sm.dys):
        box[d] = region.interval(f"dy{i + 1}")
    return box


def _culprits(exprs: list[Any], jac: list[list[Interval]], box: Mapping[Any, Interval], sm: SymbolicMode) -> str:
    """Region coordinates to bound so that the unbounded entries of ``jac`` become bounded: the unbounded
    free symbols of their rows, in the spec's names (w_i = e_i + d_z,i names both)."""
    if not box:
        return ""
    label = {**{x: f"x{i + 1}" for i, x in enumerate(sm.xs)}, **{e: f"e{i + 1}" for i, e in enumerate(sm.es)},
             **{w: f"e{i + 1}/dz{i + 1}" for i, w in enumerate(sm.ws)},
             **{d: f"dy{i + 1}" for i, d in enumerate(sm.dys)}}
    names: set[str] = set()
    for ex, row in zip(exprs, jac, strict=True):
        if all(iv.bounded for iv in row):
            continue
        for u in ex.free_symbols:
            if u in label and not box.get(u, Interval(-INF, INF)).bounded:
                names.add(label[u])
    return ", ".join(sorted(names))


def _l4_hint(sm: SymbolicMode, dep: list[list[Interval]]) -> str:
    """What to try when e' depends on x or d_z: the observer must copy the plant's terms so that they cancel."""
    cols = list(sm.xs) + list(sm.ws)
    bad = [cols[j] for j in range(len(cols)) if any(not row[j].is_zero for row in dep)]
    measured = {x: f"y{k + 1}" for k, h in enumerate(sm.h) for x in sm.xs if h == x}
    tips = []
    for u in bad:
        if u in sm.xs:
            i = sm.xs.index(u)
            tips.append(f"x{i + 1} is measured: write the plant's terms in x{i + 1} in the observer as the same terms "
                        f"in {measured[u]} (e.g. sin(x{i + 1}) in the plant, sin({measured[u]}) in the observer)"
                        if u in measured else
                        f"x{i + 1} is not measured: the observer must copy the plant's terms in x{i + 1} as the same "
                        f"terms in z{i + 1}, so that their difference depends on e{i + 1} only")
        else:
            k = sm.ws.index(u) + 1
            tips.append(f"e' depends on z{k} through the held input (w{k} = e{k} + dz{k}): the observer must "
                        "apply the held input u exactly as the plant does (the same terms in u)")
    return "try: " + "; ".join(tips) if tips else "try: make the observer copy the plant's nonlinear terms"


def _vanishes_or_value(at0: Any) -> Any:
    """0 when an expression evaluated at the origin is zero, else its simplified value. Substituting numbers
    almost always evaluates to 0 outright, and sympy's ``simplify`` is skipped then: its first call imports
    sympy.physics.units, about 0.6 s of an analysis (measured on the paper's example)."""
    import sympy as sp

    return at0 if at0 == 0 else sp.simplify(at0)


def _simplified(ex: Any) -> Any:
    """``sympy.simplify(ex)``, except for an affine form in its symbols (the common observer error dynamics
    e' = (A - LC) e): its Jacobian is the constant coefficient vector whichever form simplify would choose, so
    the Jacobian enclosure is the same without the call (and without the import :func:`_vanishes_or_value`
    avoids)."""
    import sympy as sp

    syms = sorted(ex.free_symbols, key=str)
    if not syms or (ex.is_polynomial(*syms) and sp.Poly(ex, *syms).total_degree() <= 1):
        return ex
    return sp.simplify(ex)


def enclose_mode(sm: SymbolicMode, region: Any = None) -> Enclosure:
    """The polytopic enclosures of the module docstring, over the whole space or over a declared region;
    ``reasons`` says why the cascade form fails."""

    box = sampled_box(sm, region)

    reasons: list[str] = []
    origin = {v: 0 for v in (*sm.xs, *sm.es, *sm.ws, *sm.dys)}
    # the mean-value argument needs F(0, 0) = 0, phi(0, 0, 0) = 0 and h(0) = 0: a constant offset would
    # leave every Jacobian box unchanged and so go unnoticed by the LMIs
    for label, exprs in (("x' = f(x, k(x)) at x = 0", sm.F), ("e' at the origin", sm.phi), ("h(0)", sm.h)):
        for j, ex in enumerate(exprs):
            at0 = _vanishes_or_value(ex.xreplace(origin))
            if at0 != 0:
                raise SpecError(f"mode {sm.name}", f"the origin is not an equilibrium: {label}, component "
                                f"{j + 1}, equals {at0} (the paper assumes f_c,p(0, 0) = 0, f_o,p(0, 0) = 0 and "
                                "h_p(0) = 0)")
    zero_w = {w: 0 for w in sm.ws}
    zero_d = {d: 0 for d in sm.dys}
    phi0 = [_simplified(p.xreplace({**zero_d})) for p in sm.phi]
    # (L4) needs e' at d_y = 0 to be free of x and of w (i.e. of d_z): check by the Jacobian enclosure
    dep = jacobian_box(phi0, list(sm.xs) + list(sm.ws), box)
    if any(not iv.is_zero for row in dep for iv in row):
        reasons.append(f"mode '{sm.name}': the estimation error dynamics e' = {phi0} depend on x or on the input "
                       "sampling error at d_y = 0, so they are not a cascade stage driven by d_y (L4); "
                       + _l4_hint(sm, dep))
    F0 = [f.xreplace(zero_w) for f in sm.F]
    boxes = {
        "A_c": jacobian_box(F0, list(sm.xs), box),
        "B": jacobian_box(list(sm.F), list(sm.ws), box),
        "A_o": jacobian_box(phi0, list(sm.es), box),
        "G": jacobian_box(list(sm.phi), list(sm.dys), box),
        "H": jacobian_box(list(sm.h), list(sm.xs), box),
    }
    exprs_of = {"A_c": F0, "B": list(sm.F), "A_o": phi0, "G": list(sm.phi), "H": list(sm.h)}
    verts = {k: tuple(_vertices(v, k, sm.name, bool(box), _culprits(exprs_of[k], v, box, sm)))
             for k, v in boxes.items()}
    return Enclosure(verts["A_c"], verts["B"], verts["A_o"], verts["G"], verts["H"],
                     {k: [[(iv.lo, iv.hi) for iv in row] for row in v] for k, v in boxes.items()}, tuple(reasons))


# --- sympy -> casadi / numpy ----------------------------------------------------------------------


def to_casadi(expr: Any, env: dict[Any, Any]) -> Any:
    """Translate a parser-produced sympy tree into casadi (SX or MX), symbols looked up in ``env``."""
    import casadi as ca
    import sympy as sp

    def go(node: Any) -> Any:
        if node.is_Number or node.is_number:
            return float(node)
        if node.is_Symbol:
            return env[node]
        args = [go(a) for a in node.args]
        if isinstance(node, sp.Add):
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if isinstance(node, sp.Mul):
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if isinstance(node, sp.Pow):
            ex = node.args[1]
            if ex == sp.Rational(1, 2):
                return ca.sqrt(args[0])
            return args[0] ** float(ex)
        table: dict[type, Callable[..., Any]] = {
            sp.Abs: ca.fabs, sp.sign: ca.sign, sp.exp: ca.exp, sp.sin: ca.sin, sp.cos: ca.cos, sp.tanh: ca.tanh,
        }
        for cls, fn in table.items():
            if isinstance(node, cls):
                return fn(args[0])
        if isinstance(node, (sp.Min, sp.Max)):
            fn2 = ca.fmin if isinstance(node, sp.Min) else ca.fmax
            out = args[0]
            for a in args[1:]:
                out = fn2(out, a)
            return out
        raise ValueError(f"cannot translate {type(node).__name__}")

    return go(expr)


def casadi_vector(exprs: Sequence[Any], env: dict[Any, Any]) -> Any:
    import casadi as ca

    return ca.vertcat(*[to_casadi(e, env) for e in exprs])


def numpy_function(exprs: Sequence[Any], variables: Sequence[Any]) -> Callable[..., Array]:
    """A numpy-callable of the expressions through a casadi Function (no code generation from strings)."""
    import casadi as ca

    v = ca.SX.sym("v", len(variables))
    env = {s: v[i] for i, s in enumerate(variables)}
    fn = ca.Function("f", [v], [casadi_vector(exprs, env)])

    def call(*parts: Array) -> Array:
        arg = np.concatenate([np.atleast_1d(np.asarray(p, dtype=float)) for p in parts])
        return np.asarray(fn(arg), dtype=float).ravel()

    return call


# --- evidence from the true dynamics --------------------------------------------------------------


def find_equilibria(F: Callable[[Array], Array], n: int, seed: int = 0, starts: int = 60) -> list[Array]:
    """Nonzero equilibria of x' = F(x) found by root finding from a fixed set of starting points."""
    from scipy.optimize import root

    rng = np.random.default_rng(seed)
    found: list[Array] = []
    for _ in range(starts):
        x0 = rng.uniform(-5, 5, n)
        sol = root(F, x0, method="hybr", tol=1e-14)
        x = np.asarray(sol.x, dtype=float)
        if np.linalg.norm(F(x)) < 1e-10 and np.linalg.norm(x) > 1e-6:
            if not any(np.linalg.norm(x - y) < 1e-6 for y in found):
                found.append(x)
    return found


def unstable_linearisation(F: Callable[[Array], Array], n: int,
                           seed: int = 0) -> tuple[Array, NDArray[np.inexact[Any]]] | None:
    """A point near the origin where the (finite-difference) Jacobian has an eigenvalue with positive real
    part, searched along small random directions."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        x = rng.standard_normal(n) * 1e-2
        J = np.empty((n, n))
        h = 1e-7
        for j in range(n):
            dx = np.zeros(n)
            dx[j] = h
            J[:, j] = (F(x + dx) - F(x - dx)) / (2 * h)
        ev = np.linalg.eigvals(J)
        if ev.real.max() > 1e-6:
            return x, ev
    return None


__all__ = ["SymbolicMode", "symbolic_mode", "check_lipschitz", "Enclosure", "enclose_mode", "to_casadi",
           "casadi_vector", "numpy_function", "find_equilibria", "unstable_linearisation", "INF"]


# --- cascade modes given by expressions -----------------------------------------------------------


@dataclass(frozen=True)
class CascadeExprs:
    """x' = f_c(x, e), e' = f_o(e, d) as sympy expressions over their symbols."""

    xs: tuple[Any, ...]
    es: tuple[Any, ...]
    ds: tuple[Any, ...]
    f_c: tuple[Any, ...]
    f_o: tuple[Any, ...]


def cascade_box(cx: CascadeExprs | None, region: Any, names: dict[str, Any] | None = None) -> dict[Any, Interval]:
    """The region as intervals of x, e and d (d in [-sup|d|, sup|d|] per component); {} when global."""
    if region is None:
        return {}
    syms = names if names is not None else {s.name: s for s in (*cx.xs, *cx.es, *cx.ds)}  # type: ignore[union-attr]
    box = {s: region.interval(k) for k, s in syms.items() if k in region.box}
    dmax = float(region.disturbance)
    if dmax > 0:
        # with no disturbance declared d stays unbounded, so that the reported ISS gains are the global ones
        # and not the zero gains of d in [0, 0]
        box.update({s: Interval(-dmax, dmax) for k, s in syms.items() if k.startswith("d")})
    return box


def cascade_exprs(m: Any, index: int, nc: int, no: int, nd: int, region: Any = None) -> CascadeExprs:
    """Parse a cascade mode's f_c, f_o and check them: Lipschitz (globally, or on the declared region),
    zero at the origin."""

    from certgen.spec.expr import make_symbols, parse_expression

    S = make_symbols([f"x{i + 1}" for i in range(nc)] + [f"e{i + 1}" for i in range(no)]
                     + [f"d{i + 1}" for i in range(nd)])
    xs = tuple(S[f"x{i + 1}"] for i in range(nc))
    es = tuple(S[f"e{i + 1}"] for i in range(no))
    ds = tuple(S[f"d{i + 1}"] for i in range(nd))
    p = f"modes[{index}]"
    fc = tuple(parse_expression(t, f"{p}.f_c[{j}]", {s.name: s for s in xs + es}) for j, t in enumerate(m.f_c))
    fo = tuple(parse_expression(t, f"{p}.f_o[{j}]", {s.name: s for s in es + ds}) for j, t in enumerate(m.f_o))
    box = cascade_box(None, region, {s.name: s for s in xs + es + ds})
    for label, exprs, variables in (("f_c", fc, xs + es), ("f_o", fo, es + ds)):
        require_lipschitz(list(exprs), list(variables), f"{p}.{label}", box)
        zero = {v: 0 for v in variables}
        for j, ex in enumerate(exprs):
            at0 = _vanishes_or_value(ex.xreplace(zero))
            if at0 != 0:
                raise SpecError(f"{p}.{label}[{j}]", f"must vanish at the origin (the paper's f(0, 0) = 0); "
                                f"it equals {at0} there")
    return CascadeExprs(xs, es, ds, fc, fo)


def enclose_cascade(cx: CascadeExprs, name: str, region: Any = None) -> dict[str, tuple[Array, ...]]:
    """Vertex sets: A of f_c(x, 0) in x, B of f_c in e, F of f_o(e, 0) in e, G of f_o in d (over the whole
    space, or over the declared region)."""
    box = cascade_box(cx, region)
    zero_e = {e: 0 for e in cx.es}
    zero_d = {d: 0 for d in cx.ds}
    fc0 = [f.xreplace(zero_e) for f in cx.f_c]
    fo0 = [f.xreplace(zero_d) for f in cx.f_o]
    boxes = {
        "A": jacobian_box(fc0, list(cx.xs), box),
        "B": jacobian_box(list(cx.f_c), list(cx.es), box),
        "F": jacobian_box(fo0, list(cx.es), box),
        "G": jacobian_box(list(cx.f_o), list(cx.ds), box),
    }
    return {k: tuple(_vertices(v, f"{k} of mode {name}", name, bool(box))) for k, v in boxes.items()}
