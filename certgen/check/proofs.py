"""Exact proofs of the inequalities each bound uses (status ``proved``), built in rational arithmetic.

Cascade (Corollary 1 / Theorem 1): M_p > 0; the quadratic form of V_p' + a_p V_p - gamma_p |d|^2 in
(x, e, d) is <= 0; the jump forms chi_bar M_p - J'M_q J >= 0 (with rho |d|^2 when jumps carry d).
Sampled, linear modes (Theorem 2): the flow-set claim with eta at its flow-set minimum (the exact
reduction of certgen.pipeline.sampled.flow_matrix) and max(chi, 1) M_p - M_q >= 0. Together with the scalar
conditions (beta >= lambda c0, mu > 0, compared exactly) these imply every step of the bound for the
rounded data that the certificate reports (P is rounded to 15 significant digits in certgen.design.lyapunov).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np

from certgen.certificate import Check
from certgen.numeric import exact as X

if TYPE_CHECKING:  # at run time the functions import these themselves, as before
    from certgen.bounds.cascade import ModeGains, SwitchBound
    from certgen.bounds.filters import FilterGains
    from certgen.model.core import CascadeMode, Model, SampledMode
    from certgen.spec.parameters import Family


def _check(name: str, mode: str, ok: bool, dim: int) -> Check:
    return Check(name=name, mode=mode, method="exact", status="proved" if ok else "passed", worst_margin=None,
                 points=0, detail=(f"LDL^T in exact rational arithmetic on the {dim}x{dim} matrix" if ok else
                                   "the exact LDL^T test did not go through; only the numeric check stands"))


def _M(g: ModeGains) -> X.Q:
    Pc, Po = X.frac(g.P_c), X.frac(g.P_o)
    w = Fraction(g.weight)
    nc, no = len(Pc), len(Po)
    return X.block([[Pc, X.zeros(nc, no)], [X.zeros(no, nc), X.scale(w, Po)]])


def exact_box_sets(family: Family | None, model: Model, mode: CascadeMode) -> dict[str, list[X.Q]] | None:
    """A family mode's A, B, F, G vertex sets as exact rationals, when every ranged matrix of the mode has exact
    vertices (certgen.spec.parameters.Family.exact_vertices: entries multi-affine in the ranged parameters; an
    unranged matrix is its own float's rational), in the order of the model's sets; None for any other mode.
    Their hull holds the mode's matrices for every parameter value in the box, so an inequality affine in them
    that holds at every combination holds over the box, for parameters varying in time too."""
    if family is None or mode.samples is None:
        return None
    index = model.mode_names.index(mode.name)
    out: dict[str, list[X.Q]] = {}
    for k in "ABFG":
        path = f"modes[{index}].{k}"
        if path in family.vertices:
            if path not in family.exact_vertices or len(family.exact_vertices[path]) != len(mode.vertices(k)):
                return None
            out[k] = [[list(r) for r in m] for m in family.exact_vertices[path]]
        elif len(mode.vertices(k)) != 1:
            return None
        else:
            out[k] = [X.frac(mode.vertices(k)[0])]
    return out


def box_decrease_proved(sets: dict[str, list[X.Q]], Pc: X.Q, Po: X.Q, w: Fraction, a: Fraction,
                        gam: Fraction) -> tuple[bool, int]:
    """The decrease form of V_p (as for one matrix) is <= 0 at every combination of the exact vertex sets, by exact
    LDL^T; returns the verdict and the number of combinations."""
    import itertools

    combos = list(itertools.product(*(sets[k] for k in "ABFG")))
    for A, B, F, G in combos:
        N = exact_decrease_matrix(A, B, F, G, Pc, Po, w, a, gam)
        if not (len(N) <= X.MAX_DIM and X.psd(X.scale(Fraction(-1), N))):
            return False, len(combos)
    return True, len(combos)


def prove_cascade(model: Model, gains: Sequence[ModeGains], sb: SwitchBound,
                  family: Family | None = None) -> list[Check]:
    """Exact checks of the cascade certificate (module docstring); ``family``: a spec over a parameter box, whose
    exact vertices (:func:`exact_box_sets`) let the robust decrease be proved too."""

    nc, no, nd = model.n_c, model.n_o, model.n_d
    if nc + no + nd > X.MAX_DIM:
        return []
    out = []
    Ms = {}
    for mode, g in zip(model.modes, gains, strict=True):
        Pc, Po = X.frac(g.P_c), X.frac(g.P_o)
        w, a, gam = Fraction(g.weight), Fraction(g.a_p), Fraction(g.gamma_p)
        A, B, F, G = (X.frac(m) for m in (mode.A, mode.B, mode.F, mode.G))
        M = _M(g)
        Ms[g.name] = M
        out.append(_check("M_p = blkdiag(P_c, weight P_o) > 0", g.name, X.pd(M), nc + no))
        sets = exact_box_sets(family, model, mode)
        if sets is not None:
            ok, count = box_decrease_proved(sets, Pc, Po, w, a, gam)
            out.append(Check(name="V_p' <= -a_p V_p + gamma_p |d|^2 (every vertex of the box)", mode=g.name,
                             method="exact", status="proved" if ok else "passed", worst_margin=None, points=0,
                             detail=(f"LDL^T in exact rational arithmetic at all {count} vertex combinations of the "
                                     "box (entries multi-affine in the parameters: the hull is exact)" if ok else
                                     "the exact LDL^T test did not go through at a vertex; only the numeric check "
                                     "stands")))
            continue
        if mode.nonlinear:
            # the enclosure's vertices are floating-point interval results: the decrease is not proved
            out.append(Check(name="V_p' <= -a_p V_p + gamma_p |d|^2", mode=g.name, method="exact", status="passed",
                             worst_margin=None, points=0,
                             detail="not proved: the LDI vertices come from floating-point interval arithmetic"))
            continue
        N = exact_decrease_matrix(A, B, F, G, Pc, Po, w, a, gam)
        out.append(_check("V_p' <= -a_p V_p + gamma_p |d|^2 (quadratic form in (x, e, d))", g.name,
                          X.psd(X.scale(Fraction(-1), N)), nc + no + nd))
    chi = Fraction(sb.chi_bar)
    for (p, q), jump in sorted(model.jumps.items()):
        J = X.frac(jump.J)
        if np.any(jump.E):
            JE = X.frac(np.hstack([jump.J, jump.E]))
            lhs = X.block([[X.scale(chi, Ms[p]), X.zeros(nc + no, nd)],
                           [X.zeros(nd, nc + no), X.scale(Fraction(sb.rho), X.eye(nd))]])
            D = X.add(lhs, X.scale(Fraction(-1), X.mul(X.tr(JE), X.mul(Ms[q], JE))))
            name = "[chi_bar M_p, 0; 0, rho I] - [J E]'M_q[J E] >= 0"
        else:
            D = X.add(X.scale(chi, Ms[p]), X.scale(Fraction(-1), X.mul(X.tr(J), X.mul(Ms[q], J))))
            name = "chi_bar M_p - J'M_q J >= 0"
        out.append(_check(name, f"{p}->{q}", X.psd(D), len(D)))
    return out


def prove_sampled(model: Model, gains: Sequence[ModeGains], filters: Sequence[FilterGains], rate: float,
                  chi: float) -> list[Check]:
    """Exact checks of Theorem 2's certificate for linear modes (module docstring)."""

    out = []
    r = Fraction(max(rate, 0.0))
    for sm, g, f in zip(model.sampled, gains, filters, strict=True):
        name = ("flow set: d/dt (V_p + eta_o + eta_c) <= -lambda c0 (V_p + eta_o + eta_c) "
                "(exact reduction, eta at its flow-set minimum)")

        def skipped(why: str, sm: SampledMode = sm, name: str = name) -> Check:
            return Check(name=name, mode=sm.name, method="exact", status="passed", worst_margin=None,
                         points=0, detail=f"not proved: {why}; only the numeric checks stand")

        if sm.nonlinear:
            out.append(skipped("the mode is nonlinear (floating-point interval enclosure)"))
            continue
        n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
        if 3 * n + ny > X.MAX_DIM:
            k = 3 * n + ny
            out.append(skipped(f"the flow-set matrix is {k} x {k}, above the exact limit {X.MAX_DIM}"))
            continue
        beta_o, beta_c = Fraction(f.beta_o), Fraction(f.beta_c)
        mu_o, mu_c = Fraction(f.mu_o), Fraction(f.mu_c)
        if not (beta_o >= r and beta_c >= r and mu_o > 0 and mu_c > 0):
            out.append(skipped("beta < lambda c0 or mu <= 0, so the exact reduction does not apply"))
            continue
        lp = sm.loops()[0]
        C, L, K = (X.frac(m) for m in (lp.C, lp.L, lp.K))
        if sm.family:
            if sm.exact_members is None:
                out.append(skipped("an entry is not multi-affine in the ranged parameters, so the box's vertices "
                                   "are floating-point enclosures"))
                continue
            members = list(sm.exact_members)
            name += f" at the {len(members)} vertices of the parameter box (N is affine in (A, B): the whole box)"
        else:
            members = [(X.frac(lp.A), X.frac(lp.B))]
        ok = True
        for A, B in members:
            N = exact_flow_matrix(A, X.mul(B, K), C, L, X.frac(g.P_c), X.frac(g.P_o), Fraction(g.weight),
                                  (beta_o, Fraction(f.rho_o), Fraction(f.gammaf_o), mu_o),
                                  (beta_c, Fraction(f.rho_c), Fraction(f.gammaf_c), mu_c), r)
            ok = ok and X.psd(N)
        out.append(_check(name, sm.name, ok, 3 * n + ny))
    names = [g.name for g in gains]
    Ms = {g.name: _M(g) for g in gains}
    c = Fraction(max(chi, 1.0))
    for p in names:
        for q in names:
            if p != q:
                D = X.add(X.scale(c, Ms[p]), X.scale(Fraction(-1), Ms[q]))
                out.append(_check("switch (G_sw): max(chi, 1) M_p - M_q >= 0", f"{p}->{q}", X.psd(D), len(D)))
    return out


def exact_flow_matrix(A: X.Q, BK: X.Q, C: X.Q, L: X.Q, Pc: X.Q, Po: X.Q, w: Fraction,
                      out_filter: tuple[Fraction, Fraction, Fraction, Fraction],
                      in_filter: tuple[Fraction, Fraction, Fraction, Fraction], r: Fraction) -> X.Q:
    """N of docs/derivations.md §5 "The flow-set matrix" in v = (x, e, d_y, d_z), in rational arithmetic.

    ``out_filter`` and ``in_filter`` are (beta, rho, gamma^f, mu) of eta_o and eta_c; the claim
    d/dt(V_p + eta_o + eta_c) <= -r (V_p + eta_o + eta_c) on the flow set holds iff N >= 0 (given beta >= r).
    The one exact home of this formula: the proofs and ``certgen verify`` both call it.
    """
    beta_o, rho_o, gammaf_o, mu_o = out_filter
    beta_c, rho_c, gammaf_c, mu_c = in_filter
    n, ny = len(A), len(C)
    eye_n, Z0 = X.eye(n), X.zeros

    def row(*blocks: X.Q) -> X.Q:
        return X.block([list(blocks)])

    Xm = row(eye_n, Z0(n, n), Z0(n, ny), Z0(n, n))
    Em = row(Z0(n, n), eye_n, Z0(n, ny), Z0(n, n))
    Dy = row(Z0(ny, n), Z0(ny, n), X.eye(ny), Z0(ny, n))
    Dz = row(Z0(n, n), Z0(n, n), Z0(n, ny), eye_n)
    neg = Fraction(-1)
    Xdot = X.add(X.mul(A, Xm), X.scale(neg, X.mul(BK, X.add(Xm, Em, Dz))))
    Edot = X.add(X.mul(X.add(A, X.scale(neg, X.mul(L, C))), Em), X.mul(L, Dy))
    Y = X.mul(C, Xm)
    Zs = X.add(Xm, Em)

    def gram(U: X.Q, P: X.Q | None = None, V: X.Q | None = None) -> X.Q:
        V = U if V is None else V
        return X.mul(X.tr(U), V if P is None else X.mul(P, V))

    def sym(M: X.Q) -> X.Q:
        return X.scale(Fraction(1, 2), X.add(M, X.tr(M)))

    vp = X.add(X.scale(w, gram(Em, Po)), gram(Xm, Pc))
    vdot = sym(X.add(X.scale(2 * w, gram(Em, Po, Edot)), X.scale(Fraction(2), gram(Xm, Pc, Xdot))))
    eta_o = X.scale(1 / mu_o**2, gram(Dy))
    eta_c = X.scale(1 / mu_c**2, gram(Dz))
    eo = X.add(X.scale(-beta_o, eta_o), X.scale(rho_o, gram(Y)),
               X.scale(gammaf_o, gram(Dy)))
    ec = X.add(X.scale(-beta_c, eta_c), X.scale(rho_c / 4, gram(Zs)),
               X.scale(gammaf_c, gram(Dz)))
    return X.add(X.scale(-r, X.add(vp, eta_o, eta_c)), X.scale(neg, X.add(vdot, eo, ec)))


def exact_decrease_matrix(A: X.Q, B: X.Q, F: X.Q, G: X.Q, Pc: X.Q, Po: X.Q, w: Fraction, a: Fraction,
                          gamma: Fraction) -> X.Q:
    """:func:`certgen.check.cascade.decrease_matrix` in rational arithmetic: V_p' <= -a V_p + gamma |d|^2 iff
    this is <= 0. The one exact home of the formula: the proofs and ``certgen verify`` both call it."""
    nc, nd = len(Pc), len(G[0]) if G and G[0] else 0
    top = X.add(X.lyapunov_form(A, Pc), X.scale(a, Pc))
    PcB = X.mul(Pc, B)
    mid = X.scale(w, X.add(X.lyapunov_form(F, Po), X.scale(a, Po)))
    PoG = X.scale(w, X.mul(Po, G))
    return X.block([[top, PcB, X.zeros(nc, nd)],
                    [X.tr(PcB), mid, PoG],
                    [X.zeros(nd, nc), X.tr(PoG), X.scale(-gamma, X.eye(nd))]])
