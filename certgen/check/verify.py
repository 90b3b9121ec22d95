"""Trust without re-solving: re-check every claim of a stored certificate against its spec (issue #17, item 11).

``certgen verify CERT.json SPEC`` reads the certificate's numbers (P matrices, weights, rates, gains, chi,
rho, filter coefficients, levels, bounds) and the spec's matrices, and checks each claim again. It calls no
solver and no design function: the spec is loaded (certgen.spec.load) and turned into numbers
(certgen.model.core.build_model, which for nonlinear modes recomputes the interval enclosure); everything
else is arithmetic.

Status of a claim:

* ``proved``: exact rational arithmetic (``Fraction`` of each float, LDL^T of the matrix inequality), or a
  scalar inequality whose logarithm/exponential is evaluated by :mod:`decimal` at 60 significant digits
  (correctly rounded) and bounded outward by a relative 1e-55 before an exact comparison;
* ``passed``: checked in floating point only (nonlinear modes: at the vertices of the floating-point
  interval enclosure, lambda_min >= -1e-9 ||M||; or an exact test that did not go through for a tight
  matrix while the eigenvalue test holds);
* ``failed``: the claim is false for the certificate's numbers (the numbers are named);
* ``not-checked``: the claim needs what a certificate does not carry (grid and falsification evidence of
  the true nonlinear vector field, the emitted event-rule text), listed so that nothing passes silently.

The inequalities are those of docs/derivations.md §2-§5 and §9, in the form certgen.check.proofs proves them.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from decimal import Decimal, localcontext
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import numpy as np

from certgen.certificate import Certificate, DwellBrackets, ModeCert, SamplingMode
from certgen.check.cascade import decrease_matrix
from certgen.check.proofs import box_decrease_proved, exact_box_sets, exact_decrease_matrix, exact_flow_matrix
from certgen.errors import ExitCode, SpecError
from certgen.model.core import CascadeMode, Model, SampledMode
from certgen.numeric import Array
from certgen.numeric import exact as X
from certgen.spec.load import LoadedSpec

Status = Literal["proved", "passed", "failed", "not-checked"]
Method = Literal["exact", "decimal", "float", "none"]

#: floating-point PSD tolerance (relative to ||M||), as certgen's own psd_check
FLOAT_TOL = 1e-9
#: digits of the decimal logarithm / exponential, and the outward relative margin put on it
LOG_DIGITS = 60
LOG_MARGIN = Fraction(1, 10**55)


@dataclass(frozen=True)
class Claim:
    """One claim of the certificate and the outcome of re-checking it."""

    name: str
    where: str  # "mode m", "switch p->q" or "global"
    status: Status
    method: Method
    detail: str = ""

    def line(self) -> str:
        text = f"{self.status:<11} [{self.method}] {self.where}: {self.name}"
        return f"{text} -- {self.detail}" if self.detail else text


class VerifyInputError(Exception):
    """Bad input (exit 2): unreadable certificate, spec error, certificate of another spec."""


@dataclass(frozen=True)
class Verification:
    claims: tuple[Claim, ...]

    @property
    def failed(self) -> list[Claim]:
        return [c for c in self.claims if c.status == "failed"]

    @property
    def code(self) -> int:
        return int(ExitCode.NOT_CERTIFIED) if self.failed else int(ExitCode.OK)

    def verdict(self) -> str:
        n = {s: sum(c.status == s for c in self.claims) for s in ("proved", "passed", "failed", "not-checked")}
        counts = (f"{n['proved']} proved exactly, {n['passed']} passed numerically (floating point, not proved), "
                  f"{n['not-checked']} not checked, {n['failed']} failed")
        if self.failed:
            first = self.failed[0]
            return f"verdict: NOT VERIFIED ({counts}); first failure: {first.where}: {first.name}"
        return f"verdict: VERIFIED ({counts})"

    def render(self) -> str:
        return "\n".join([c.line() for c in self.claims] + [self.verdict()])


# --- arithmetic helpers ------------------------------------------------------------------------------


def _f(v: float) -> Fraction:
    return Fraction(v)


def _to_float(M: X.Q) -> Array:
    return np.array([[float(v) for v in row] for row in M], dtype=float)


def _lmin(M: Array) -> float:
    S = 0.5 * (M + M.T)
    return float(np.linalg.eigvalsh(S).min()) if S.size else 0.0


def _float_psd(M: Array) -> tuple[bool, float]:
    """lambda_min(M) >= -FLOAT_TOL ||M|| (and the lambda_min)."""
    lm = _lmin(M)
    scale = float(np.linalg.norm(M, 2)) if M.size else 0.0
    return lm >= -FLOAT_TOL * max(scale, 1e-300), lm


def _exact_psd(M: X.Q, strict: bool = False) -> tuple[Status, Method, str]:
    """Exact LDL^T; when it does not go through, the eigenvalue test decides between passed and failed."""
    if len(M) <= X.MAX_DIM and (X.pd(M) if strict else X.psd(M)):
        return "proved", "exact", f"LDL^T in rational arithmetic ({len(M)}x{len(M)})"
    F = _to_float(M)
    lm = _lmin(F)
    ok = lm > 0 if strict else _float_psd(F)[0]
    if ok and not strict:
        return "passed", "float", (f"the exact LDL^T test did not go through; lambda_min = {lm:.6g} is within the "
                                   f"floating-point tolerance {FLOAT_TOL:g} ||M||")
    return "failed", "exact", f"lambda_min = {lm:.6g} (matrix {len(M)}x{len(M)})"


def _neg(M: X.Q) -> X.Q:
    return X.scale(Fraction(-1), M)


def _sym_exact(rows: Sequence[Sequence[float]]) -> tuple[X.Q, bool]:
    M = X.frac(np.asarray(rows, dtype=float))
    n = len(M)
    return M, all(M[i][j] == M[j][i] for i in range(n) for j in range(i))


def _ln_interval(x: float) -> tuple[Fraction, Fraction]:
    """An enclosure [lo, hi] of ln(x) for a float x > 0 (decimal ln is correctly rounded)."""
    with localcontext() as ctx:
        ctx.prec = LOG_DIGITS
        d = Fraction(Decimal(x).ln())  # Decimal(float) is exact
    err = abs(d) * LOG_MARGIN + Fraction(1, 10 ** (LOG_DIGITS + 300))
    return d - err, d + err


def _pow_upper(x: float, p: float) -> Fraction:
    """An upper bound of x**p (x > 0, p >= 0): exact for integer p, else decimal exp(p ln x) raised outward."""
    if float(p).is_integer():
        return _f(x) ** int(p)
    with localcontext() as ctx:
        ctx.prec = LOG_DIGITS
        hi = _ln_interval(x)[1] * _f(p)
        val = Fraction((Decimal(hi.numerator) / Decimal(hi.denominator)).exp())
    return val * (1 + Fraction(1, 10**40))


# --- the checker -------------------------------------------------------------------------------------


class _Checker:
    def __init__(self, cert: Certificate, loaded: LoadedSpec, model: Model) -> None:
        self.cert, self.loaded, self.model = cert, loaded, model
        self.out: list[Claim] = []
        self.modes = {m.name: m for m in cert.modes}
        self.M: dict[str, X.Q] = {}
        self.decrease_ok: dict[str, Status] = {}

    def add(self, name: str, where: str, status: Status, method: Method, detail: str = "") -> Status:
        self.out.append(Claim(name, where, status, method, detail))
        return status

    def le(self, name: str, where: str, lhs: Fraction, rhs: Fraction, lhs_text: str, rhs_text: str,
           method: Method = "exact", strict: bool = False) -> Status:
        ok = lhs < rhs if strict else lhs <= rhs
        detail = f"{lhs_text} = {float(lhs):.12g}, {rhs_text} = {float(rhs):.12g}"
        return self.add(name, where, "proved" if ok else "failed", method, detail)

    # -- per-mode Lyapunov data ------------------------------------------------------------------------

    def lyapunov_data(self, mc: ModeCert) -> tuple[X.Q, X.Q, Fraction] | None:
        where = f"mode {mc.name}"
        Pc, sc = _sym_exact(mc.P_c)
        Po, so = _sym_exact(mc.P_o)
        good = True
        for label, ok in (("P_c", sc), ("P_o", so)):
            if not ok:
                self.add(f"{label} is symmetric", where, "failed", "exact", "the stored matrix is not symmetric")
                good = False
        for label, P in (("P_c", Pc), ("P_o", Po)):
            st, method, detail = _exact_psd(P, strict=True)
            if st != "proved":
                good = False
            self.add(f"{label} > 0", where, st, method, detail)
        w = _f(mc.weight)
        self.le("weight > 0", where, Fraction(0), w, "0", "weight", strict=True)
        if not good or w <= 0:
            return None
        nc, no = len(Pc), len(Po)
        self.M[mc.name] = X.block([[Pc, X.zeros(nc, no)], [X.zeros(no, nc), X.scale(w, Po)]])
        return Pc, Po, w

    def q_claims(self, mc: ModeCert, Pc: X.Q, Po: X.Q, A: X.Q, F: X.Q) -> None:
        """Q_c = -(A'P_c + P_cA) > 0 and Q_o = -(F'P_o + P_oF) > 0, recomputed exactly; the stored Q must match."""
        where = f"mode {mc.name}"
        for label, P, Am, stored in (("Q_c", Pc, A, mc.Q_c), ("Q_o", Po, F, mc.Q_o)):
            Qx = _neg(X.lyapunov_form(Am, P))
            st, method, detail = _exact_psd(Qx, strict=True)
            self.add(f"{label} = -(A'P + PA) > 0 (recomputed from P and the spec)", where, st, method, detail)
            Qf, S = _to_float(Qx), np.asarray(stored, dtype=float)
            dev = float(np.abs(Qf - S).max()) / max(float(np.abs(Qf).max()), 1e-300)
            self.add(f"stored {label} equals the recomputed one", where, "passed" if dev <= 1e-8 else "failed",
                     "float", f"max relative deviation {dev:.3g} (tolerance 1e-8)")

    def cascade_decrease(self, name: str, where: str, Pc: X.Q, Po: X.Q, w: Fraction, a: Fraction,
                         gam: Fraction, A: X.Q, B: X.Q, F: X.Q, G: X.Q) -> Status:
        """-[[A'Pc + PcA + a Pc, PcB, 0], [B'Pc, w(F'Po + PoF + a Po), w PoG], [0, w G'Po, -gam I]] >= 0."""
        st, method, detail = _exact_psd(_neg(exact_decrease_matrix(A, B, F, G, Pc, Po, w, a, gam)))
        return self.add(name, where, st, method, detail)

    def box_decrease(self, mc: ModeCert, Pc: X.Q, Po: X.Q, w: Fraction, sets: dict[str, list[X.Q]]) -> bool:
        """The decrease inequality of V_p at every exact vertex of a family's box (certgen.check.proofs
        box_decrease_proved): True, with one ``proved`` claim, when every vertex's LDL^T goes through; False (and no
        claim: the floating-point check then runs) otherwise."""
        ok, count = box_decrease_proved(sets, Pc, Po, w, _f(mc.a_p), _f(mc.gamma_p))
        if ok:
            self.add("V_p' <= -a_p V_p + gamma_p |d|^2 (every vertex of the box, exact)", f"mode {mc.name}",
                     "proved", "exact", f"LDL^T in rational arithmetic at all {count} vertex combinations of the box; "
                     "the inequality is affine in the matrices, so it holds on their hull, for parameters varying in "
                     "time too")
        return ok

    def vertex_decrease(self, name: str, where: str, mc: ModeCert, mode: CascadeMode, a: float, gam: float) -> Status:
        """The same matrix inequality at every vertex of the enclosure, in floating point."""
        Pc, Po, w = np.asarray(mc.P_c), np.asarray(mc.P_o), mc.weight
        Pc, Po = 0.5 * (Pc + Pc.T), 0.5 * (Po + Po.T)
        worst, count = math.inf, 0
        for A, B, F, G in itertools.product(*(mode.vertices(k) for k in "ABFG")):
            big = decrease_matrix(A, B, F, G, Pc, Po, w, a, gam)
            ok, lm = _float_psd(-big)
            count += 1
            scale = float(np.linalg.norm(big, 2))
            rel = lm / max(scale, 1e-300)
            worst = min(worst, rel)
            if not ok:
                return self.add(name, where, "failed", "float",
                                f"at vertex {count} of the enclosure: lambda_min = {lm:.6g} (relative {rel:.3g})")
        return self.add(name, where, "passed", "float",
                        f"all {count} vertices of the floating-point interval enclosure, worst relative lambda_min "
                        f"{worst:.3g}; not proved (the enclosure is not computed with directed rounding)")

    # -- cascade kind ----------------------------------------------------------------------------------

    def cascade(self) -> None:
        model = self.model
        for mode in model.modes:
            mc = self.modes[mode.name]
            where = f"mode {mode.name}"
            data = self.lyapunov_data(mc)
            if data is None:
                self.add("V_p' <= -a_p V_p + gamma_p |d|^2", where, "not-checked", "none",
                         "V_p is not positive definite")
                continue
            Pc, Po, w = data
            exact_sets = exact_box_sets(self.loaded.family, self.model, mode)
            if exact_sets is not None and self.box_decrease(mc, Pc, Po, w, exact_sets):
                self.add("every member of the parameter box lies in the hull of the vertices", where, "proved",
                         "exact", "the vertex matrices recomputed in rational arithmetic from the spec's entries, "
                         "each multi-affine in the ranged parameters (a multi-affine map sends the box into the hull "
                         "of its corners' images; docs/derivations.md §11)")
                self.add("V_o', V_c' inequalities with a_o, gamma_o, a_c, gamma_c", where, "not-checked", "none",
                         _INCLUSION_CONSTANTS)
                continue
            if mode.nonlinear:
                self.vertex_decrease("V_p' <= -a_p V_p + gamma_p |d|^2 (every vertex of the enclosure)", where,
                                     mc, mode, mc.a_p, mc.gamma_p)
                self.add("V_o', V_c' inequalities with a_o, gamma_o, a_c, gamma_c", where, "not-checked", "none",
                         _INCLUSION_CONSTANTS)
                if mode.samples is not None:
                    self.add("every member of the parameter box lies in the hull of the vertices", where, "passed",
                             "float", "vertices recomputed from the spec: box vertices for entries multi-affine in "
                             "the ranged parameters, interval end points (round to nearest) for the others "
                             "(docs/derivations.md §11); not proved")
                else:
                    self.add("the true vector field lies in the enclosure", where, "passed", "float",
                             "enclosure recomputed from the spec by interval arithmetic (round to nearest, widened "
                             "by 4 ulps); not proved")
                continue
            A, B, F, G = (X.frac(m) for m in (mode.A, mode.B, mode.F, mode.G))
            self.q_claims(mc, Pc, Po, A, F)
            self.cascade_decrease("V_p' <= -a_p V_p + gamma_p |d|^2 (quadratic form in (x, e, d))", where, Pc, Po,
                                  w, _f(mc.a_p), _f(mc.gamma_p), A, B, F, G)
            self.l1_l2(mc, Pc, Po, A, B, F, G, None)
        self.cascade_jumps()
        self.rate_and_bound()

    def l1_l2(self, mc: ModeCert, Pc: X.Q, Po: X.Q, A: X.Q, B: X.Q, F: X.Q, G: X.Q, Bz: X.Q | None,
              where: str | None = None) -> None:
        """(L1)/(L4): V_o' <= -a_o V_o + gamma_o |d|^2;
        (L2)/(L5): V_c' <= -a_c V_c + gamma_c V_o (+ gamma_c_d |d_z|^2)."""
        where = where or f"mode {mc.name}"
        no, nd, nc = len(Po), len(G[0]), len(Pc)
        PoG = X.mul(Po, G)
        L1 = X.block([[X.add(X.lyapunov_form(F, Po), X.scale(_f(mc.a_o), Po)), PoG],
                      [X.tr(PoG), X.scale(-_f(mc.gamma_o), X.eye(nd))]])
        st, method, detail = _exact_psd(_neg(L1))
        self.add("(L1) V_o' <= -a_o V_o + gamma_o |d|^2", where, st, method, detail)
        PcB = X.mul(Pc, B)
        rows = [[X.add(X.lyapunov_form(A, Pc), X.scale(_f(mc.a_c), Pc)), PcB],
                [X.tr(PcB), X.scale(-_f(mc.gamma_c), Po)]]
        label = "(L2) V_c' <= -a_c V_c + gamma_c V_o"
        if Bz is not None:
            assert mc.gamma_c_d is not None
            PcBz = X.mul(Pc, Bz)
            nz = len(Bz[0])
            rows = [rows[0] + [PcBz], rows[1] + [X.zeros(no, nz)],
                    [X.tr(PcBz), X.zeros(nz, no), X.scale(-_f(mc.gamma_c_d), X.eye(nz))]]
            label = "(L5) V_c' <= -a_c V_c + gamma_c V_o + gamma_c_d |d_z|^2"
        assert len(rows[0][0]) == nc
        st, method, detail = _exact_psd(_neg(X.block(rows)))
        self.add(label, where, st, method, detail)

    def cascade_jumps(self) -> None:
        cert, model = self.cert, self.model
        if cert.chi_bar is None:
            self.add("chi_bar", "global", "failed", "none", "the certificate states no chi_bar")
            return
        chi, rho = _f(cert.chi_bar), _f(cert.rho or 0.0)
        nd = model.n_d
        pairs = {(p.source, p.target): p for p in cert.pairs}
        for (p, q), jump in sorted(model.jumps.items()):
            where = f"switch {p}->{q}"
            if p not in self.M or q not in self.M:
                self.add("chi_bar M_p - J'M_q J >= 0", where, "not-checked", "none", "V_p or V_q not positive definite")
                continue
            Mp, Mq, J = self.M[p], self.M[q], X.frac(jump.J)
            if np.any(jump.E):
                JE = X.frac(np.hstack([jump.J, jump.E]))
                n = len(Mp)
                lhs = X.block([[X.scale(chi, Mp), X.zeros(n, nd)], [X.zeros(nd, n), X.scale(rho, X.eye(nd))]])
                D = X.add(lhs, _neg(X.mul(X.tr(JE), X.mul(Mq, JE))))
                name = "V_q(Jz + Ed) <= chi_bar V_p(z) + rho |d|^2: [chi_bar M_p, 0; 0, rho I] - [J E]'M_q[J E] >= 0"
            else:
                D = X.add(X.scale(chi, Mp), _neg(X.mul(X.tr(J), X.mul(Mq, J))))
                name = "V_q(Jz) <= chi_bar V_p(z): chi_bar M_p - J'M_q J >= 0"
            st, method, detail = _exact_psd(D)
            self.add(name, where, st, method, f"chi_bar = {cert.chi_bar!r}; {detail}")
            pc = pairs.get((p, q))
            if pc is None:
                self.add("pair entry present", where, "not-checked", "none", "the certificate lists no entry for it")
                continue
            Dp = X.add(X.scale(_f(pc.chi_exact), Mp), _neg(X.mul(X.tr(J), X.mul(Mq, J))))
            st, method, detail = _exact_psd(Dp)
            self.add("pair chi_exact: chi_exact M_p - J'M_q J >= 0", where, st, method,
                     f"chi_exact = {pc.chi_exact!r}; {detail}")
            if pc.chi_defchibar is not None:
                self.le("pair chi_defchibar >= chi_exact (so it is a valid gain too)", where, _f(pc.chi_exact),
                        _f(pc.chi_defchibar), "chi_exact", "chi_defchibar")
        unknown = sorted(set(pairs) - set(model.jumps))
        if unknown:
            self.add("pairs name switches of the spec", "global", "failed", "none", f"unknown pairs {unknown}")
        if cert.chi_exact is not None and pairs:
            self.le("chi_exact >= max over pairs of chi_exact", "global", max(_f(p.chi_exact) for p in cert.pairs),
                    _f(cert.chi_exact), "max pair chi_exact", "chi_exact")

    def rate_and_bound(self) -> None:
        cert = self.cert
        a_ps = [(m.name, _f(m.a_p)) for m in cert.modes]
        if cert.a is None:
            self.add("a = min_p a_p", "global", "failed", "none", "the certificate states no a")
            return
        a = _f(cert.a)
        amin = min(v for _, v in a_ps)
        self.le("a <= min_p a_p", "global", a, amin, "a", "min_p a_p")
        self.le("a > 0", "global", Fraction(0), a, "0", "a", strict=True)
        if cert.a_mode is not None and cert.a_mode not in self.modes:
            self.add("a_mode names a mode", "global", "failed", "none", f"unknown mode {cert.a_mode!r}")
        if cert.chi_bar is None or a <= 0:
            return
        self.bound_claim("tau_a_bound >= ln(chi_bar) / a (Corollary 1 / Theorem 1, psi(s) = a s)", cert.tau_a_bound,
                         cert.chi_bar, a, "a")
        if cert.region is not None:
            self.cascade_region(a)

    def bound_claim(self, name: str, bound: float | None, chi: float, rate: Fraction, rate_text: str,
                    divide: Fraction = Fraction(1), where: str = "global") -> Status:
        """bound * rate / divide >= ln(max(chi, 1)), with ln enclosed by decimal arithmetic."""
        if bound is None:
            return self.add(name, where, "failed", "none", "the certificate states no bound")
        if chi <= 1:
            return self.le(name, where, Fraction(0), _f(bound), "0 (chi <= 1)", "bound")
        lo, hi = _ln_interval(chi)
        lhs = _f(bound) * rate / divide
        ok = lhs >= hi
        detail = (f"bound = {bound!r}, ln(chi)/{rate_text} = {float(hi / rate * divide):.17g} (chi = {chi!r}; ln by "
                  f"decimal at {LOG_DIGITS} digits, bounded outward)")
        return self.add(name, where, "proved" if ok else "failed", "decimal", detail)

    def mode_dependent(self) -> None:
        """``mode_dependent_adt`` (docs/derivations.md §3, "Mode-dependent ADT"): for every mode p, tau_p a_p >=
        ln(mu_p) with mu_p = max(1, max_q chi_exact(p -> q)) over every switch out of p, each chi_exact a gain that
        cascade_jumps proves (chi_exact M_p - J'M_q J >= 0) and a_p the rate the decrease claim proves."""
        mda = self.cert.mode_dependent_adt
        if not mda:
            return
        name = "mode-dependent ADT: tau_p a_p >= ln(max(1, max_q chi_exact(p->q)))"
        if self.cert.kind != "cascade" or self.cert.region is not None or self.model.region is not None:
            # a global claim on the unforced cascade: a sampled loop's V_p are not its, and over a region the
            # enclosures (so a_p) hold there only
            self.add(name, "global", "failed", "none", "the claim is made only for global cascade certificates")
            return
        pairs = {(p.source, p.target): p.chi_exact for p in self.cert.pairs}
        for extra in sorted(set(mda) - set(self.model.mode_names)):
            self.add(name, "global", "failed", "none", f"a bound for {extra!r}, which is not a mode of the spec")
        for mode in self.model.mode_names:
            where = f"mode {mode}"
            out = [pq for pq in self.model.jumps if pq[0] == mode]
            missing = [f"{p}->{q}" for p, q in out if (p, q) not in pairs]
            if mode not in mda or missing:
                self.add(name, where, "failed", "none", "no bound for this mode" if mode not in mda else
                         f"no proved gain for the switches {', '.join(missing)}")
                continue
            if not math.isfinite(mda[mode]):
                self.add(name, where, "failed", "none", f"tau_p = {mda[mode]!r} is not a finite bound")
                continue
            a = _f(self.modes[mode].a_p)
            if a <= 0:
                self.add(name, where, "failed", "none", f"a_p = {self.modes[mode].a_p!r} is not positive")
                continue
            self.bound_claim(name, mda[mode], max([1.0] + [pairs[pq] for pq in out]), a, "a_p", where=where)

    # -- regions ---------------------------------------------------------------------------------------

    def region_common(self) -> bool:
        cert, region = self.cert, self.model.region
        rc = cert.region
        assert rc is not None
        if region is None:
            self.add("the spec declares the certificate's region", "global", "failed", "none", "the spec has no region")
            return False
        same = ({k: tuple(v) for k, v in rc.box.items()} == {k: tuple(v) for k, v in region.box.items()}
                and rc.disturbance == region.disturbance)
        self.add("region box and disturbance are the spec's", "global", "proved" if same else "failed", "exact",
                 f"certificate box {rc.box}, disturbance {rc.disturbance!r}")
        if not cert.regional:
            self.add("regional flag", "global", "failed", "none", "a region block without regional: true")
        return same

    def containment(self, scales: dict[str, dict[str, float]] | None = None) -> None:
        from certgen.bounds.regional import containment_checks

        rc, region = self.cert.region, self.model.region
        assert rc is not None and region is not None
        n = self.model.n_c + self.model.n_o
        names = self.model.coords[:n]
        for name in self.M:
            M = _to_float(self.M[name])
            # containment_checks works on the float M; M here is exact blkdiag(P_c, w P_o) of the certificate's
            # numbers, whose float image is exact unless the product w P_o rounds: compare exactly below
            for chk in containment_checks(name, M, names, region, rc.level, (scales or {}).get(name)):
                exact_m = all(Fraction(float(v)) == v for row in self.M[name] for v in row)
                st: Status = chk.status if (exact_m or chk.status == "failed") else "passed"
                self.add(chk.name, f"mode {name}", st, "exact" if st != "passed" else "float",
                         chk.detail + ("" if exact_m else " (w P_o was rounded to float)"))

    def initial_level(self, lhs: Fraction, level: Fraction) -> None:
        """initial_level * max(chi, 1)^N0 <= level: exact, or within the rounding of the float quotient."""
        name = "initial_level * max(chi, 1)^N0 <= level (initial set inside {U <= c*})"
        detail = f"initial_level chi^N0 = {float(lhs):.17g}, level = {float(level):.17g}"
        if lhs <= level:
            self.add(name, "global", "proved", "exact", detail)
        elif lhs <= level * (1 + Fraction(1, 10**12)):
            self.add(name, "global", "passed", "float", detail + " (exceeds the level only by the rounding of the "
                     "float quotient level / chi^N0, relative < 1e-12)")
        else:
            self.add(name, "global", "failed", "exact", detail)

    def cascade_region(self, a: Fraction) -> None:
        cert = self.cert
        rc = cert.region
        assert rc is not None and cert.chi_bar is not None
        if not self.region_common():
            return
        self.containment()
        chi = max(cert.chi_bar, 1.0)
        growth = _pow_upper(chi, cert.N0)
        gamma = max(_f(m.gamma_p) for m in cert.modes)
        d2 = _f(rc.disturbance) ** 2
        level = _f(rc.level)
        self.initial_level(_f(rc.initial_level) * growth, level)
        slack = 1 - growth * gamma * d2 / (a * level)
        if slack <= 0:
            self.add("regional flow decrease at U = c*: a c* > chi^N0 gamma |d|^2", "global", "failed", "exact",
                     f"slack = {float(slack):.6g}")
            return
        self.add("regional flow decrease at U = c*: a c* > chi^N0 gamma |d|^2", "global", "proved", "exact",
                 f"slack 1 - chi^N0 gamma d^2 / (a c*) = {float(slack):.12g}")
        self.bound_claim("tau_a_bound >= (ln(chi_bar) / a) / slack (regional bound, derivations §9)",
                         cert.tau_a_bound, cert.chi_bar, a * slack, "(a slack)")
        if rc.disturbance_limit is not None:
            lhs, rhs = _f(rc.disturbance_limit) ** 2 * growth * gamma, a * level
            st: Status = ("proved" if lhs <= rhs else "passed" if lhs <= rhs * (1 + Fraction(1, 10**12))
                          else "failed")
            self.add("disturbance_limit^2 chi^N0 gamma <= a c* (informational)", "global", st,
                     "exact" if st != "passed" else "float",
                     f"d_lim^2 chi^N0 gamma = {float(lhs):.17g}, a c* = {float(rhs):.17g}"
                     + (" (within the rounding of the float square root)" if st == "passed" else ""))

    # -- sampled kind ----------------------------------------------------------------------------------

    def sampled(self) -> None:
        cert, model = self.cert, self.model
        smp = cert.sampling
        if smp is None:
            self.add("sampling block", "global", "failed", "none", "a sampled-data certificate without sampling data")
            return
        lam = _f(smp.lambda_)
        filt = {f.name: f for f in smp.modes}
        for sm in model.sampled:
            where = f"mode {sm.name}"
            mc = self.modes[sm.name]
            data = self.lyapunov_data(mc)
            f = filt.get(sm.name)
            if f is None:
                self.add("filter coefficients present", where, "failed", "none", "no sampling entry for the mode")
                continue
            if data is None:
                self.add("flow-set decrease", where, "not-checked", "none", "V_p is not positive definite")
                continue
            Pc, Po, w = data
            r = lam * _f(f.c0_p)
            name = "flow set: S' <= -lambda c0_p S, S = V_p + eta_o + eta_c (eta at its flow-set minimum)"
            pre_ok = (_f(f.beta_o) >= r and _f(f.beta_c) >= r and f.mu_o > 0 and f.mu_c > 0)
            self.add("beta_o, beta_c >= lambda c0_p and mu_o, mu_c > 0 (the reduction applies)", where,
                     "proved" if pre_ok else "failed", "exact",
                     f"lambda c0_p = {float(r):.12g}, beta_o = {f.beta_o!r}, beta_c = {f.beta_c!r}")
            if not pre_ok:
                continue
            if sm.nonlinear:
                self.sampled_vertex_flow(name, where, mc, sm, f, float(r))
                self.add("(L4)/(L5) constants a_o, gamma_o, a_c, gamma_c", where, "not-checked", "none",
                         "informational for a nonlinear mode; Theorem 2 uses the flow-set claim")
                continue
            if sm.family:
                self.sampled_box_flow(name, where, mc, sm, f, r, Pc, Po, w)
                continue
            A, B, C, L, K = (X.frac(m) for m in (sm.A, sm.B, sm.C, sm.L, sm.K))
            BK = X.mul(B, K)
            Acl, Bc = X.add(A, _neg(BK)), _neg(BK)
            F = X.add(A, _neg(X.mul(L, C)))
            self.q_claims(mc, Pc, Po, Acl, F)
            st, method, detail = _exact_psd(self.flow_matrix(Pc, Po, w, A, C, L, BK, f, r))
            self.add(name, where, st, method, f"lambda c0_p = {float(r):.12g}; {detail}")
            self.l1_l2(mc, Pc, Po, Acl, Bc, F, L, Bc)
            self.cascade_decrease("unsampled loop: V_p' <= -a_p V_p + gamma_p |d_y|^2 (for corollary1_tau_a_bound)",
                                  where, Pc, Po, w, _f(mc.a_p), _f(mc.gamma_p), Acl, Bc, F, L)
        self.sampled_jumps_and_bound(lam)

    def flow_matrix(self, Pc: X.Q, Po: X.Q, w: Fraction, A: X.Q, C: X.Q, L: X.Q, BK: X.Q, f: SamplingMode,
                    r: Fraction) -> X.Q:
        """N of derivations §5 "The flow-set matrix" from the certificate's own filter numbers, exactly."""
        return exact_flow_matrix(A, BK, C, L, Pc, Po, w, (_f(f.beta_o), _f(f.rho_o), _f(f.gamma_o), _f(f.mu_o)),
                                 (_f(f.beta_c), _f(f.rho_c), _f(f.gamma_c), _f(f.mu_c)), r)

    def sampled_box_flow(self, name: str, where: str, mc: ModeCert, sm: SampledMode, f: SamplingMode, r: Fraction,
                         Pc: X.Q, Po: X.Q, w: Fraction) -> None:
        """The flow-set matrix of a mode over a parameter box at every vertex (A, B) of the box, rebuilt from the
        spec: exactly when the family's vertices are exact (N is affine in (A, B), so the vertices cover the box,
        for parameters varying in time too), else in floating point at the float vertices; and Q_c, Q_o > 0 there."""
        lp = sm.loops()[0]
        C, L, K = (X.frac(m) for m in (lp.C, lp.L, lp.K))
        exact = sm.exact_members is not None
        members = list(sm.exact_members) if sm.exact_members is not None else [
            (X.frac(m.A), X.frac(m.B)) for m in sm.loops()]
        how = "exact vertices" if exact else "floating-point vertices (an entry is enclosed by intervals)"
        first = len(self.out)
        for k, (A, B) in enumerate(members, 1):
            at = f"{where}, vertex {k} of {len(members)} of the parameter box ({how})"
            BK = X.mul(B, K)
            st, method, detail = _exact_psd(self.flow_matrix(Pc, Po, w, A, C, L, BK, f, r))
            self.add(name, at, st, method, f"lambda c0_p = {float(r):.12g}; {detail}")
            Acl, F = X.add(A, _neg(BK)), X.add(A, _neg(X.mul(L, C)))
            for label, P, Am in (("Q_c", Pc, Acl), ("Q_o", Po, F)):
                st, method, detail = _exact_psd(_neg(X.lyapunov_form(Am, P)), strict=True)
                self.add(f"{label} = -(A'P + PA) > 0 (recomputed from P and the spec)", at, st, method, detail)
            # the ISS constants the certificate stores (informational for Theorem 2, and behind
            # corollary1_tau_a_bound) hold at every vertex, hence on the box: each inequality is affine in (A, B)
            self.l1_l2(mc, Pc, Po, Acl, _neg(BK), F, L, _neg(BK), where=at)
            self.cascade_decrease("unsampled loop: V_p' <= -a_p V_p + gamma_p |d_y|^2 (for corollary1_tau_a_bound)",
                                  at, Pc, Po, w, _f(mc.a_p), _f(mc.gamma_p), Acl, _neg(BK), F, L)
        if not exact:
            # proved at float vertices, whose hull only encloses the box: evidence, not a proof
            self.out[first:] = [c if c.status != "proved" else replace(c, status="passed", method="float")
                                for c in self.out[first:]]

    def sampled_vertex_flow(self, name: str, where: str, mc: ModeCert, sm: SampledMode, f: SamplingMode,
                            r: float) -> None:
        """The flow-set matrix at every vertex of the enclosure (|h(x)| <= h_gain |x| bounds the rho_o term)."""
        n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
        eye = np.eye(3 * n + ny)
        Xs, Es, Dy, Dz = eye[:n], eye[n:2 * n], eye[2 * n:2 * n + ny], eye[2 * n + ny:]
        Pc, Po = np.asarray(mc.P_c), np.asarray(mc.P_o)
        M = np.block([[0.5 * (Pc + Pc.T), np.zeros((n, n))], [np.zeros((n, n)), mc.weight * 0.5 * (Po + Po.T)]])
        XE, Z = np.vstack([Xs, Es]), Xs + Es
        mo2, mc2 = f.mu_o**2, f.mu_c**2
        S = XE.T @ M @ XE + Dy.T @ Dy / mo2 + Dz.T @ Dz / mc2
        c = sm.cascade
        count, worst = 0, math.inf
        for A, B, F, G in itertools.product(c.vertices("A"), c.vertices("B"), c.vertices("F"), c.vertices("G")):
            XEdot = np.vstack([A @ Xs + B @ (Es + Dz), F @ Es + G @ Dy])
            vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE
            eo = (-f.beta_o / mo2 + f.gamma_o) * (Dy.T @ Dy) + f.rho_o * sm.h_gain**2 * (Xs.T @ Xs)
            ec = (-f.beta_c / mc2 + f.gamma_c) * (Dz.T @ Dz) + (f.rho_c / 4) * (Z.T @ Z)
            N = -(vdot + eo + ec) - r * S
            ok, lm = _float_psd(0.5 * (N + N.T))
            count += 1
            worst = min(worst, lm / max(float(np.linalg.norm(N, 2)), 1e-300))
            if not ok:
                self.add(name, where, "failed", "float", f"at vertex {count}: lambda_min = {lm:.6g}")
                return
        self.add(name, where, "passed", "float",
                 f"all {count} vertices of the floating-point interval enclosure (|h(x)| <= {sm.h_gain:.6g} |x|), "
                 f"worst relative lambda_min {worst:.3g}; not proved. The true loop's grid/falsification evidence "
                 "is not re-run")

    def sampled_jumps_and_bound(self, lam: Fraction) -> None:
        cert = self.cert
        smp = cert.sampling
        assert smp is not None
        names = [m.name for m in self.model.sampled]
        values = [("sampling.chi", smp.chi)]
        if cert.chi_bar is not None and cert.chi_bar != smp.chi:
            values.append(("chi_bar", cert.chi_bar))
        for label, chi in values:
            c = max(_f(chi), Fraction(1))
            for p in names:
                for q in names:
                    if p == q:
                        continue
                    where = f"switch {p}->{q}"
                    if p not in self.M or q not in self.M:
                        self.add(f"max({label}, 1) M_p - M_q >= 0", where, "not-checked", "none", "V_p not positive")
                        continue
                    st, method, detail = _exact_psd(X.add(X.scale(c, self.M[p]), _neg(self.M[q])))
                    self.add(f"switch (G_sw): S+ <= max({label}, 1) S: max({label}, 1) M_p - M_q >= 0", where, st,
                             method, f"{label} = {chi!r}; {detail}")
        self.le("chi_chisamp >= chi (so (chiSamp) is a valid gain too)", "global", _f(smp.chi), _f(smp.chi_chisamp),
                "chi", "chi_chisamp")
        c0 = _f(smp.c0)
        c0_min = min(_f(f.c0_p) for f in smp.modes) if smp.modes else Fraction(0)
        self.le("c0 <= min_p c0_p", "global", c0, c0_min, "c0", "min_p c0_p")
        self.le("c0 > 0", "global", Fraction(0), c0, "0", "c0", strict=True)
        if c0 <= 0:
            return
        self.bound_claim("tau_a_bound >= ln(max(chi, 1)) / (lambda c0) (Theorem 2, psi(s) = c0 s)", cert.tau_a_bound,
                         smp.chi, lam * c0, "(lambda c0)")
        if smp.zeta_star is not None:
            lo, hi = _ln_interval(max(smp.chi, 1.0)) if smp.chi > 1 else (Fraction(0), Fraction(0))
            zs = _f(smp.zeta_star) * c0
            ok = lo * (1 - Fraction(1, 10**12)) <= zs <= hi * (1 + Fraction(1, 10**12)) + Fraction(1, 10**300)
            self.add("zeta_star = ln(max(chi, 1)) / c0 (informational; the bound above does not use it)", "global",
                     "passed" if ok else "failed", "float",
                     f"zeta_star = {smp.zeta_star!r}, ln(max(chi, 1))/c0 = {float(hi / c0):.17g} (relative 1e-12)")
        amin = min(_f(m.a_p) for m in cert.modes)
        if amin > 0:
            self.bound_claim("corollary1_tau_a_bound >= ln(max(chi, 1)) / min_p a_p (unsampled loop)",
                             smp.corollary1_tau_a_bound, smp.chi, amin, "min_p a_p")
        self.add("event_rule text and emitted trigger snippets", "global", "not-checked", "none",
                 "formatted from the coefficients above (re-generate them with certgen analyze)")
        if cert.region is not None and self.region_common():
            scales = {f.name: {**{f"dy{i + 1}": f.mu_o for i in range(self.model.n_d)},
                               **{f"dz{i + 1}": f.mu_c for i in range(self.model.n_c)}} for f in smp.modes}
            self.containment(scales)
            rc = cert.region
            growth = _pow_upper(max(smp.chi, 1.0), cert.N0)
            self.initial_level(_f(rc.initial_level) * growth, _f(rc.level))

    # -- global --------------------------------------------------------------------------------------

    def n0_claim(self) -> None:
        """The dwell-time claims: the stored MDT's Geromel & Colaneri inequalities and the stored ADT's rate and
        jump gain, recomputed per block from the spec's matrices and the stored P (floating point)."""
        from certgen.bounds import dwell

        cert = self.cert
        d = cert.dwell
        if d is None:
            return
        blocks = dwell.cascade_blocks(self.model)
        where = "dwell"
        if cert.tau_a_bound_n0 is not None and (cert.N0 != 1 or d.mdt is None or cert.tau_a_bound_n0 != d.mdt):
            self.add("N0 = 1 bound is the certified MDT", where, "failed", "none",
                     f"N0 = {cert.N0!r}, tau_a_bound_n0 = {cert.tau_a_bound_n0!r}, mdt = {d.mdt!r}")
        if d.common:
            self._common(d)
            return
        self._witnesses(d)
        for claim, value, stored in (("MDT", d.mdt, d.mdt_blocks), ("ADT", d.adt, d.adt_blocks)):
            if value is None:
                continue
            if blocks is None or [list(b[2]) for b in blocks] != [sb.states for sb in stored]:
                self.add(f"{claim} certificate: blocks", where, "failed", "none",
                         "the stored blocks are not the spec's diagonal blocks")
                continue
            if max(sb.bound for sb in stored) != value:
                self.add(f"{claim} certificate: the bound is the largest block bound", where, "failed", "none",
                         f"{value!r} against blocks {[sb.bound for sb in stored]!r}")
                continue
            for (As, Js, (lo, hi)), sb in zip(blocks, stored, strict=True):
                label = f"states {lo}-{hi - 1}"
                try:
                    P = [np.asarray(p, dtype=float) for p in sb.P]
                    if claim == "MDT":
                        margin = dwell.gc_margin(As, Js, P, sb.bound, sb.degree)
                        ok, detail = margin > 0, f"smallest margin {margin:.6g} (must be > 0)"
                    else:
                        mats, jumps = dwell.lift(As, Js, sb.degree)
                        if len(P) != len(mats) or any(float(np.linalg.eigvalsh(p).min()) <= 0 for p in P):
                            raise ValueError("a stored P_i is missing or not positive definite")
                        a, mu = dwell.adt_verify(mats, jumps, P)
                        T = math.log(mu) / a if mu > 1 else 0.0
                        ok = a > 0 and T <= sb.bound * (1 + 1e-9) + 1e-12
                        detail = f"rate {a:.6g}, jump gain {mu:.6g}: ln(mu)/a = {T:.6g} against stored {sb.bound:.6g}"
                except (ValueError, np.linalg.LinAlgError) as exc:
                    ok, detail = False, str(exc)
                self.add(f"{claim} certificate at the stored P ({label}, lift degree {sb.degree})", where,
                         "passed" if ok else "failed", "float", detail)

    def _witnesses(self, d: DwellBrackets) -> None:
        """The bracket's lower ends: each stored destabilising signal's monodromy recomputed from the spec's matrices
        (scipy expm, jumps included) has spectral radius > 1, and its stored bound is the signal's exact MDT or
        ADT(N0) admissibility bound (docs/dwell_time.md §D4-§D5). A wrong witness would claim a lower bound that
        is not one."""
        from certgen.bounds import dwell

        stack = dwell.cascade_stack(self.model)
        ws = [w for w in (d.mdt_lower, d.adt_lower, *d.adt_lower_n0) if w is not None]
        if not ws:
            return
        if stack is None:
            self.add("destabilising signals: a linear cascade", "dwell", "failed", "none",
                     "witnesses stored for a spec without an exact monodromy")
            return
        for w in ws:
            label = f"destabilising signal ({'MDT' if w.n0 == 1 else f'ADT, N0 = {w.n0:g}'})"
            ok, detail = _witness_check(stack, w)
            self.add(label, "dwell", "passed" if ok else "failed", "float", detail)

    def _common(self, d: DwellBrackets) -> None:
        """A common Lyapunov function (docs/dwell_time.md §D8): per diagonal block, the stored P_i are one matrix,
        positive definite, decreasing along every mode and vertex of the spec's model (its own enclosures), lifted
        to the block's stored degree, and not growing at a jump other than the identity; the claims are then 0 for
        every N0. A regional claim is quadratic (its level is a quadratic form's)."""
        from certgen.bounds import dwell

        where = "dwell"
        region = self.model.region if dwell.regional_inclusion(self.model) else None
        rb = dwell.region_block(self.model)
        vblocks = [rb] if rb is not None else dwell.vertex_blocks(self.model)
        if (region is None) != (d.common_level is None):
            self.add("common Lyapunov function: regional", where, "failed", "none",
                     f"the claim {'must' if region is not None else 'need not'} be regional (a region with an "
                     f"inclusion), common_level is {d.common_level!r}")
            return
        if vblocks is None or [list(b[2]) for b in vblocks] != [sb.states for sb in d.mdt_blocks]:
            self.add("common Lyapunov function: blocks", where, "failed", "none",
                     "the stored blocks are not the spec's diagonal blocks (or the spec declares a region)")
            return
        if d.mdt != 0.0 or d.adt != 0.0 or d.adt_blocks != d.mdt_blocks:
            self.add("common Lyapunov function: the claims are 0", where, "failed", "none",
                     f"mdt {d.mdt!r}, adt {d.adt!r}, the ADT blocks "
                     f"{'equal' if d.adt_blocks == d.mdt_blocks else 'differ from'} the MDT blocks")
            return
        exact_data = self._exact_vertices()
        for (verts, Js, (lo, hi)), sb in zip(vblocks, d.mdt_blocks, strict=True):
            label = f"states {lo}-{hi - 1}"
            try:
                Ps = [np.asarray(p, dtype=float) for p in sb.P]
                if len(Ps) != len(verts) or any(not np.array_equal(p, Ps[0]) for p in Ps):
                    raise ValueError("the stored P_i are not one matrix per mode")
                if sb.degree not in dwell.lift_degrees(hi - lo, dwell.MAX_LIFT_DIM, dwell.COMMON_LIFTS) or (
                        region is not None and sb.degree != 1):
                    raise ValueError(f"degree {sb.degree} is not a lift certgen tries on {hi - lo} states"
                                     + (" (a regional claim is quadratic)" if region is not None else ""))
                lverts, lJs = dwell.lift_vertices(verts, Js, sb.degree)
                if Ps[0].shape != lverts[0][0].shape:
                    raise ValueError(f"P is {Ps[0].shape[0]} x {Ps[0].shape[1]}, the lift of degree {sb.degree} has "
                                     f"{lverts[0][0].shape[0]} coordinates")
                if float(np.linalg.eigvalsh(0.5 * (Ps[0] + Ps[0].T)).min()) <= 0:
                    raise ValueError("P is not positive definite")
                a, mu = dwell.common_verify(lverts, lJs, Ps[0])
                # the stored rate and gain are what the guarantee's estimate and the summary state: they must be
                # no better than the spec's own vertices give
                stored_ok = (sb.rate is not None and 0 < sb.rate <= a and sb.jump_gain is not None
                             and mu <= sb.jump_gain <= 1.0)
                ok = a > 0 and mu <= 1.0 and stored_ok
                detail = (f"rate {a:.6g} (must be > 0 and >= the stored {sb.rate!r}), jump gain {mu:.6g} (must be "
                          f"<= the stored {sb.jump_gain!r} <= 1; identity jumps exactly 1)")
                method: Method = "float"
                if ok and region is None and exact_data:
                    # the float numbers above decide; the exact proof, at the stored rate, upgrades them
                    proved, how = dwell.common_proof(verts, Js, Ps[0], sb.degree, float(sb.rate or 0.0))
                    method = "exact" if proved else "float"
                    detail += f"; proved: {how}" if proved else f"; the exact proof did not go through ({how})"
                elif ok and region is None:
                    detail += ("; not proved: the vertices are a floating-point enclosure (a nonlinear mode's, or a "
                               "family entry that is not multi-affine), not exact data")
                if region is not None and d.common_level is not None:
                    from certgen.bounds.regional import level_in_box

                    coords = ([f"x{i + 1}" for i in range(self.model.n_c)]
                              + [f"e{i + 1}" for i in range(self.model.n_o)])
                    # the largest level inside the box, without certgen's back-off: the stored one may not exceed it
                    top = level_in_box(Ps[0], coords, region)
                    ok = ok and d.common_level <= top
                    detail += f"; level {d.common_level:.12g} inside the box up to {top:.12g}"
            except (ValueError, np.linalg.LinAlgError) as exc:
                ok, detail, method = False, str(exc), "float"
            kind = "quadratic" if sb.degree == 1 else f"degree-{2 * sb.degree} polynomial"
            self.add(f"common {kind} Lyapunov function ({label}): every switching signal", where,
                     ("proved" if method == "exact" else "passed") if ok else "failed", method, detail)

    def _exact_vertices(self) -> bool:
        """Every mode's vertex matrices are exact data: a linear mode's own matrices, or a family mode whose float
        vertices are exactly its rational vertices (certgen.check.proofs.exact_box_sets); not a nonlinear mode's
        enclosure (floating-point interval arithmetic)."""
        for mode in self.model.modes:
            if mode.exprs is not None:
                return False
            if not mode.nonlinear:
                continue
            sets = exact_box_sets(self.loaded.family, self.model, mode)
            if sets is None or any(sets[k] != [X.frac(m) for m in mode.vertices(k)] for k in "ABFG"):
                return False
        return True

    def gain_cap(self) -> None:
        """The ISS gain cap: gamma_p / lambda_min(M_p) recomputed from the stored matrices, within the cap of the
        stored reference (the reference design itself is not re-derived: it is another design's number)."""
        from certgen.design.min_bound import normalised_gain

        gc = self.cert.gain_cap
        if gc is None:
            return
        for m in self.cert.modes:
            if m.name not in self.M:
                continue  # its P_c, P_o or weight already failed above
            g = normalised_gain(m.gamma_p, _to_float(self.M[m.name]))
            ref = gc.reference_gain.get(m.name)
            ok = ref is not None and abs(g - gc.gain.get(m.name, math.nan)) <= 1e-9 * g and g <= gc.factor * ref
            self.add("ISS gain within the cap (gamma_p / lambda_min(M_p) <= factor x reference)", m.name,
                     "passed" if ok else "failed", "float",
                     f"gain {g:.6g}, stored {gc.gain.get(m.name)!r}, cap {gc.factor:g} x {ref!r}")

    def fixed_rate(self) -> None:
        """The fixed-rate rules: rate, tick gain, switch gain and bound recomputed from the stored X and tau."""
        from certgen.bounds import time_regularised as tr
        from certgen.bounds.petc import PetcRule, petc_modes
        from certgen.bounds.petc import verify as petc_verify

        s = self.cert.sampling
        if s is None or not s.rules:
            return
        modes = petc_modes(self.model, regional=True)
        for r in s.rules:
            where = f"rule h = {r.h:g}" if r.kind != "time_regularised" else f"rule T = {r.h:g}"
            if isinstance(modes, str) or [m.name for m in modes] != [m.name for m in r.modes]:
                self.add("fixed-rate rule matches the spec's modes", where, "failed", "none",
                         modes if isinstance(modes, str) else "mode names differ")
                continue
            so, sc = tuple(m.sigma_o for m in r.modes), tuple(m.sigma_c for m in r.modes)
            try:
                X = [[np.asarray(x, dtype=float) for x in row] for row in r.lyapunov]
                if r.kind == "time_regularised":
                    if len({len(row) for row in X}) != 1 or math.isqrt(len(X[0])) ** 2 != len(X[0]):
                        raise ValueError("the timer grid is not square and shared by the modes")
                    tau = [np.asarray(t, dtype=float).reshape(-1) for t in r.multipliers]
                    v = tr.verify(modes, tr.TrRule(r.h, so, sc), X, tau)
                else:
                    tau = [np.asarray(t, dtype=float) for t in r.multipliers]
                    v = petc_verify(modes, PetcRule(r.h, so, sc), X, tau)
            except (ValueError, IndexError, np.linalg.LinAlgError) as exc:
                self.add("fixed-rate rule: Lyapunov data", where, "failed", "float", str(exc))
                continue
            ok_rate = v.a > 0 and r.decay_rate <= v.a
            self.add("fixed-rate rule: decay rate of V (flow at the vertices, ticks)", where,
                     "passed" if ok_rate else "failed", "float", f"claimed {r.decay_rate:.12g}, recomputed {v.a:.12g}")
            if len(modes) > 1:
                self.add("fixed-rate rule: switch gain", where, "passed" if v.mu <= r.jump_gain else "failed",
                         "float", f"claimed {r.jump_gain:.12g}, recomputed {v.mu:.12g}")
            self.add("fixed-rate rule: ADT bound", where, "passed" if v.bound <= r.tau_a_bound else "failed",
                     "float", f"claimed {r.tau_a_bound:.12g}, recomputed {v.bound:.12g}")
            self.add("fixed-rate rule: minimum inter-event time = h", where,
                     "proved" if r.min_inter_event <= r.h else "failed", "exact",
                     f"claimed {r.min_inter_event!r}, h = {r.h!r}")
            self._rule_region(modes, r, X, v.mu, v.kappa, where)
            self._rule_lower(modes, r, where)

    def _rule_region(self, modes: Any, r: Any, X: Any, mu: float, kappa: float, where: str) -> None:
        """A declared region needs the rule's regional claim (the enclosures hold there only): the stored box must
        be the spec's, the containment of {v'X_p(s_i)v <= level} in the box is re-proved at every node by exact
        LDL^T, and the initial level is recomputed from the recomputed gains."""
        from certgen.bounds.regional import containment_checks, rule_initial_level, rule_names

        region = self.model.region
        if region is None:
            if r.region is not None:
                self.add("fixed-rate rule: regional claim", where, "failed", "none",
                         "a regional claim on a spec that declares no region")
            return
        if r.region is None:
            self.add("fixed-rate rule: regional claim", where, "failed", "none",
                     "the spec declares a region but the rule claims global stability")
            return
        box = {k: [lo, hi] for k, (lo, hi) in region.box.items()}
        self.add("fixed-rate rule: regional box is the spec's", where, "proved" if r.region.box == box else "failed",
                 "exact", f"stored {r.region.box}, spec {box}")
        names = rule_names(modes[0].n, modes[0].ny)
        bad = [f"{m.name} node {j}: {c.name}" for m, row in zip(modes, X, strict=True) for j, Xj in enumerate(row)
               for c in containment_checks(m.name, Xj, names, region, r.region.level) if c.status != "proved"]
        nodes = sum(len(row) for row in X)
        self.add("fixed-rate rule: {v'X_p(s)v <= level} inside the box at every clock node", where,
                 "failed" if bad else "proved", "exact",
                 (f"not proved: {bad[0]}" if bad else f"level {r.region.level!r}; {nodes} node matrices, exact "
                  "LDL^T of X - (level / r_i^2) e_i e_i' per bounded coordinate"))
        init = rule_initial_level(r.region.level, mu, kappa, self.cert.N0, len(modes))
        ok = r.region.initial_level <= init * (1 + 1e-12)
        self.add("fixed-rate rule: regional initial level <= level / (mu^N0 max(kappa, 1))", where,
                 "passed" if ok else "failed", "float",
                 f"claimed {r.region.initial_level!r}, largest {init!r} (recomputed mu, kappa)")

    def _rule_lower(self, modes: Any, r: Any, where: str) -> None:
        """Each stored lower bound of the rule: the signal destabilises the loop (spectral radius recomputed by
        scipy expm on the exact switch and tick times) and is admissible at the claimed tau_a."""
        from certgen.bounds.dwell import signal_adt
        from certgen.bounds.petc import _blocks
        from certgen.bounds.rule_lower import RHO_MARGIN, monodromy_rho

        names = [m.name for m in modes]
        if r.lower and any(len(m.flow_vertices()) != 1 for m in modes):
            # a witness is the monodromy of one loop: an inclusion's (a nonlinear enclosure, a family's members, some
            # of them pairs no parameter value gives) has none, and analyze stores none for it
            self.add("fixed-rate rule: lower bounds only for single loops", where, "failed", "none",
                     f"{len(r.lower)} stored for a mode that is an inclusion (nonlinear, or over a parameter box)")
            return
        for w in r.lower:
            try:
                idx = (names.index(w.modes[0]), names.index(w.modes[1]))
                F = [m.flow_vertices()[0] for m in modes]
                rho = monodromy_rho(F, _blocks(modes[0])["R"], r.h, idx, (w.dwells[0], w.dwells[1]), w.phase)
            except (ValueError, IndexError, np.linalg.LinAlgError) as exc:
                self.add("fixed-rate rule: lower bound's signal", where, "failed", "float", str(exc))
                continue
            period = (w.dwells[0] + w.dwells[1]) / r.h
            whole = abs(period - round(period)) <= 1e-9 * max(1.0, period)
            adm = signal_adt(w.dwells, w.n0) if w.n0 is not None else 0.5 * (w.dwells[0] + w.dwells[1])
            ok = rho > 1 + RHO_MARGIN and whole and adm >= w.bound * (1 - 1e-12)
            self.add(f"fixed-rate rule: lower bound {w.bound:.6g} ({'every N0' if w.n0 is None else f'N0 = {w.n0:g}'})"
                     " is a destabilising signal", where, "passed" if ok else "failed", "float",
                     f"spectral radius {rho:.12g}, period {period:.12g} ticks, admissible up to {adm:.12g}")

    def common(self) -> None:
        cert = self.cert
        if cert.verdict != "certified":
            self.add("verdict is certified", "global", "failed", "none",
                     f"the certificate's verdict is {cert.verdict!r}: it claims no bound")
        spec_n0 = float(self.loaded.spec.dwell.N0)
        self.add("N0 is the spec's", "global", "proved" if cert.N0 == spec_n0 else "failed", "exact",
                 f"certificate {cert.N0!r}, spec {spec_n0!r}")
        if cert.tau_a is not None:
            if cert.tau_a_bound is None:
                self.add("tau_a > tau_a_bound", "global", "failed", "none", "no bound")
            else:
                self.le("proposed tau_a > tau_a_bound", "global", _f(cert.tau_a_bound), _f(cert.tau_a), "tau_a_bound",
                        "tau_a", strict=True)
        bad = [c for c in cert.checks if c.status == "failed"]
        self.add("stored checks: none failed", "global", "failed" if bad else "proved", "exact",
                 f"{len(cert.checks)} recorded" + (f"; failed: {bad[0].name} ({bad[0].mode})" if bad else ""))
        kinds = sorted({c.method for c in cert.checks if c.method in ("grid", "falsify", "simulate")})
        if kinds:
            self.add(f"stored {', '.join(kinds)} evidence (sampled points of the true vector field)", "global",
                     "not-checked", "none", "not re-run by verify (certgen analyze re-creates it)")
        if cert.regional and cert.region is None:
            self.add("regional certificate has a region block", "global", "failed", "none", "region is null")

    def event_rule_mdt(self) -> None:
        """The event rule's minimum dwell time: its node matrices re-verified with the certificate's filters
        (certgen.bounds.sampled_mdt.verify_sampled_mdt, floating point) give a positive rate at least the stored
        one."""
        from certgen.bounds.sampled_mdt import verify_sampled_mdt

        smp = self.cert.sampling
        if smp is None or smp.mdt is None:
            return
        where = "event rule, minimum dwell time"
        try:
            by = {m.name: m for m in smp.modes}
            filt = [by[sm.name] for sm in self.model.sampled]
            X = [[np.asarray(M, dtype=float) for M in Xp] for Xp in smp.mdt.X]
            if len(X) != len(filt) or len({len(Xp) for Xp in X}) != 1:
                raise ValueError("one list of node matrices per mode, all of the same length")
            res = verify_sampled_mdt(self.model, filt, smp.mdt.T, X)
        except (KeyError, ValueError, np.linalg.LinAlgError) as exc:
            self.add("minimum dwell time: matrices", where, "failed", "float", f"malformed: {exc}")
            return
        ok = res is not None and res.rate >= smp.mdt.rate * (1 - 1e-12)
        if smp.mdt.level is not None or self.model.region is not None:
            ok = ok and self._common_region(smp.mdt, filt, X)
        what = ("one X for every mode (every switching signal): X > 0 and S' <= -rate S at every vertex map"
                if smp.mdt.T == 0 else f"minimum dwell time T = {smp.mdt.T:.6g}: X_p(tau) > 0, X_p(T) >= X_q(0) and "
                "S' <= -rate S at every node, segment end and vertex map")
        self.add(what, where, "passed" if ok else "failed", "float",
                 "a condition fails or no rate is left" if res is None else
                 f"rate {res.rate:.12g} (claimed {smp.mdt.rate:.12g})")

    def _common_region(self, mdt: Any, filt: Sequence[SamplingMode], X: Sequence[Sequence[Array]]) -> bool:
        """A regional event rule under every switching signal: T = 0, one X, and {v'Xv + eta_o + eta_c <= level}
        inside the spec's box with its sampling errors, proved exactly per mode (certgen.bounds.regional)."""
        from certgen.bounds.regional import common_forms, containment_checks

        where = "event rule, every switching signal"
        region = self.model.region
        if region is None or mdt.level is None or mdt.T != 0:
            self.add("regional event rule: the spec declares a region and T = 0", where, "failed", "none",
                     f"region {'declared' if region is not None else 'none'}, level {mdt.level!r}, T {mdt.T!r}")
            return False
        names, scales = common_forms(self.model, X[0][0], [(f.mu_o, f.mu_c) for f in filt])
        ok = True
        for mode, sc in scales:
            for chk in containment_checks(mode, X[0][0], names, region, float(mdt.level), sc):
                self.add(chk.name, f"{where} ({mode})", chk.status, "exact", chk.detail)
                ok = ok and chk.status == "proved"
        return ok

    def constant_parameters(self) -> None:
        """The family's claim for constant parameters: its matrices re-verified at the spec's box
        (certgen.bounds.family_pdl.verify_pdl, floating point) give at least the stored rate, at most the stored
        gain, and a bound no larger than the stored one; the box is the spec's."""
        from certgen.bounds.family_pdl import affine_family, verify_pdl

        cp = self.cert.constant_parameters
        if cp is None:
            return
        where = "constant parameters"
        fam = self.loaded.family
        if fam is None:
            self.add("constant-parameter claim: the spec declares a family", where, "failed", "none",
                     "the spec has no parameter ranges")
            return
        box_ok = cp.box == {k: list(v) for k, v in fam.box.items()} and sorted(cp.parameters) == sorted(fam.box)
        self.add("constant-parameter claim: its box is the spec's", where, "proved" if box_ok else "failed", "exact",
                 f"certificate {cp.box}, spec {dict(fam.box)}")
        aff = affine_family(self.loaded)
        if isinstance(aff, str) or list(aff.names) != cp.parameters or aff.states != cp.states:
            self.add("constant-parameter claim: the spec's family is affine on the stored coordinates", where,
                     "failed", "none", aff if isinstance(aff, str) else f"parameters {aff.names}, states {aff.states}")
            return
        try:
            P0 = [np.asarray(P, dtype=float) for P in cp.P0]
            Pi = [[np.asarray(cp.P[k][p], dtype=float) for k in cp.parameters] for p in range(len(P0))]
            res = verify_pdl(aff, P0, Pi)
        except (KeyError, IndexError, ValueError, np.linalg.LinAlgError) as exc:
            self.add("constant-parameter claim: matrices", where, "failed", "float", f"malformed: {exc}")
            return
        if res is None:
            self.add("constant-parameter claim: V_p(theta) > 0 and a positive rate at every vertex", where, "failed",
                     "float", "a P_p(theta) is not positive definite at a vertex, or no rate is left")
            return
        ok = res.a >= cp.a * (1 - 1e-12) and res.chi <= cp.chi * (1 + 1e-12) and res.tau_a_bound <= cp.tau_a_bound * (
            1 + 1e-12)
        self.add("constant-parameter claim: rate, jump gain and bound recomputed at the box's vertices", where,
                 "passed" if ok else "failed", "float",
                 f"a {res.a:.12g} (claimed {cp.a:.12g}), chi {res.chi:.12g} (claimed {cp.chi:.12g}), bound "
                 f"{res.tau_a_bound:.12g} (claimed {cp.tau_a_bound:.12g})")
        self._family_witnesses(cp)

    def _family_witnesses(self, cp: Any) -> None:
        """The family's lower ends: each stored witness's monodromy at its parameter value, recomputed from the spec
        validated at that value (the stacked unforced cascade, jumps included: its spectral radius is at least the x
        block's), is > 1, the value lies in the box, and the stored bound is the signal's exact MDT or ADT(N0)."""
        from certgen.bounds import dwell
        from certgen.model.core import build_model
        from certgen.spec.load import spec_at

        fam = self.loaded.family
        assert fam is not None
        nominal = {n: float(p.value) for n, p in (self.loaded.spec.parameters or {}).items()}
        for w in (cp.mdt_lower, cp.adt_lower):
            if w is None:
                continue
            label = f"family lower end ({'MDT' if w.n0 == 1 else f'ADT, N0 = {w.n0:g}'}) at " + ", ".join(
                f"{k} = {v:.6g}" for k, v in w.at.items())
            try:
                if sorted(w.at) != sorted(fam.box) or any(not lo <= w.at[k] <= hi for k, (lo, hi) in fam.box.items()):
                    raise ValueError("the parameter value is not a point of the spec's box")
                stack = dwell.cascade_stack(build_model(spec_at(self.loaded, {**nominal, **w.at}).spec))
                if stack is None:
                    raise ValueError("no linear cascade at that value")
                ok, detail = _witness_check(stack, w)
            except (ValueError, KeyError, SpecError) as exc:
                ok, detail = False, str(exc)
            self.add(label, "constant parameters", "passed" if ok else "failed", "float", detail)

    def default_rule(self) -> None:
        """``sampling.default_rule`` states what the engineer builds: it must be the rule it points to, with that
        rule's period, bound, scope and guaranteed minima (the rule itself is re-checked by :meth:`fixed_rate`)."""
        s = self.cert.sampling
        d = s.default_rule if s is not None else None
        if s is None or d is None:
            return
        if d.source == "sampling.rules[0]":
            r = s.rules[0] if s.rules else None
            ok = (r is not None and d.kind == r.kind and d.period == r.h and d.tau_a_bound == r.tau_a_bound
                  and d.regional == (r.region is not None) and [m.mode for m in d.guaranteed_minimum]
                  == [m.name for m in r.modes] and all(m.output is not None and m.input is not None
                                                       and m.output <= r.h and m.input <= r.h
                                                       for m in d.guaranteed_minimum))
            detail = ("no fixed-rate rule in sampling.rules" if r is None else
                      f"kind {d.kind} / {r.kind}, period {d.period!r} / {r.h!r}, bound {d.tau_a_bound!r} / "
                      f"{r.tau_a_bound!r}, regional {d.regional} / {r.region is not None}, minima <= h")
        else:
            ok = (not s.rules and d.kind == "event" and d.period is None and d.tau_a_bound == self.cert.tau_a_bound
                  and d.regional == self.cert.regional
                  and all(m.output is None and m.input is None for m in d.guaranteed_minimum))
            detail = (f"event rule: bound {d.tau_a_bound!r} / {self.cert.tau_a_bound!r}, no guaranteed minimum, "
                      f"{len(s.rules)} fixed-rate rules (a certified one would be the default)")
        self.add("default rule is the rule it names, with its period, bound and guaranteed minima", "default rule",
                 "proved" if ok else "failed", "exact", detail)


#: why verify leaves a_o, gamma_o, a_c, gamma_c unchecked where a mode is an inclusion
_INCLUSION_CONSTANTS = ("informational constants of a mode given by an inclusion (a nonlinear mode's enclosure, a "
                        "family's box); the bound uses a_p, gamma_p")


def _witness_check(stack: tuple[Any, Any, list[str]], w: Any) -> tuple[bool, str]:
    """A stored destabilising periodic signal against the linear cascade ``stack`` (certgen.bounds.dwell.cascade_stack):
    the spectral radius of its monodromy, recomputed with scipy expm and the jumps, exceeds 1, and its stored bound
    is the signal's exact MDT or ADT(N0) admissibility bound (docs/dwell_time.md §D4-§D5)."""
    from certgen.bounds import dwell

    As, Js, names = stack
    try:
        rho = dwell.check_signal(As, Js, [names.index(m) for m in w.modes], w.dwells)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return False, str(exc)
    b = dwell.signal_mdt(w.dwells) if w.n0 == 1 else dwell.signal_adt(w.dwells, w.n0)
    ok = rho > 1 + dwell.RHO_MARGIN and abs(b - w.bound) <= 1e-12 * max(1.0, abs(b))
    return ok, f"spectral radius {rho:.12g} (must be > 1), bound {b:.12g} (stored {w.bound:.12g})"


def verify_certificate(cert: Certificate, loaded: LoadedSpec, model: Model) -> Verification:
    """Every claim of ``cert`` re-checked against the spec's numbers (module docstring)."""
    chk = _Checker(cert, loaded, model)
    chk.common()
    if cert.kind == "cascade":
        chk.cascade()
        chk.mode_dependent()
        chk.n0_claim()
        chk.gain_cap()
        chk.constant_parameters()
    else:
        chk.mode_dependent()  # a sampled certificate makes no such claim: one stated is refused
        chk.sampled()
        chk.fixed_rate()
        chk.event_rule_mdt()
        chk.default_rule()
    return Verification(tuple(chk.out))


def load_inputs(cert_path: Path, spec_path: Path) -> tuple[Certificate, LoadedSpec, Model]:
    """Read both files; VerifyInputError (exit 2) for anything that is not a certificate of this spec."""
    from pydantic import ValidationError

    from certgen.model.core import build_model
    from certgen.spec.load import load_spec, load_spec_at

    try:
        text = cert_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VerifyInputError(f"cannot read certificate {cert_path}: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VerifyInputError(f"certificate {cert_path} is not JSON: {exc}") from None
    try:
        cert = Certificate.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first.get("loc", ()))
        raise VerifyInputError(f"certificate {cert_path} does not follow the certificate schema: {loc}: "
                               f"{first.get('msg', '')} ({exc.error_count()} errors)") from None
    try:
        # a certificate of a parameter point (certgen sweep) is checked at the values it records
        loaded = (load_spec_at(spec_path, cert.parameters) if cert.parameters and cert.parameter_box is None
                  else load_spec(spec_path))
    except SpecError as exc:
        raise VerifyInputError(f"spec error: {exc.render()}") from None
    why = provenance_mismatch(cert, loaded, str(cert_path), str(spec_path))
    if why is not None:
        raise VerifyInputError(why)
    try:
        model = build_model(loaded.spec, loaded.family)
    except SpecError as exc:
        raise VerifyInputError(f"spec error: {exc.render()}") from None
    why = shape_mismatch(cert, model)
    if why is not None:
        raise VerifyInputError(why)
    return cert, loaded, model


def provenance_mismatch(cert: Certificate, loaded: LoadedSpec, cert_name: str = "the certificate",
                        spec_name: str = "the spec") -> str | None:
    """Why ``cert`` is not a certificate of ``loaded``'s file and box, or None: its recorded spec sha256 and its
    parameter box must be the spec's (``verify`` refuses the pair with exit 2; a result-cache hit is recomputed)."""
    declared = None if loaded.family is None else {n: [lo, hi] for n, (lo, hi) in loaded.family.box.items()}
    if cert.parameter_box != declared:
        # the box is the claim's scope: a box widened by hand (or a point's certificate passed off as the
        # family's) would otherwise verify at vertices that were never its own
        return (f"certificate {cert_name} claims the parameter box {cert.parameter_box}, but the spec {spec_name} "
                f"declares {declared}: the certificate is not the spec's claim")
    if cert.spec.sha256 != loaded.sha256:
        return (f"certificate {cert_name} is for another spec: its spec sha256 is {cert.spec.sha256}, {spec_name} has "
                f"{loaded.sha256} (spec {cert.spec.name!r} at {cert.spec.path})")
    return None


def shape_mismatch(cert: Certificate, model: Model) -> str | None:
    """Why ``cert`` does not fit ``model`` (kind, mode names and order, matrix shapes), or None."""
    if cert.kind != model.kind:
        return f"certificate kind {cert.kind!r} does not match the spec's {model.kind!r}"
    names = [m.name for m in cert.modes]
    if names != model.mode_names:
        return f"certificate modes {names} are not the spec's {model.mode_names}"
    for m in cert.modes:
        shapes = (np.shape(m.P_c), np.shape(m.P_o))
        if shapes != ((model.n_c, model.n_c), (model.n_o, model.n_o)):
            return (f"mode {m.name!r}: P_c, P_o have shapes {shapes}, the spec needs "
                    f"({model.n_c}, {model.n_c}) and ({model.n_o}, {model.n_o})")
    if cert.sampling is not None and [f.name for f in cert.sampling.modes] != model.mode_names:
        return "the certificate's sampling modes are not the spec's modes"
    return None


def run_verify(cert_path: Path, spec_path: Path) -> tuple[int, str, str]:
    """(exit code, report for stdout, message for stderr). Never raises: bad input 2, internal errors 3."""
    try:
        cert, loaded, model = load_inputs(cert_path, spec_path)
    except VerifyInputError as exc:
        return int(ExitCode.SPEC), "", f"bad input: {exc}"
    except Exception as exc:  # noqa: BLE001 - every other failure is internal (exit 3)
        return int(ExitCode.FAILURE), "", f"internal error: {type(exc).__name__}: {exc}"
    try:
        result = verify_certificate(cert, loaded, model)
    except Exception as exc:  # noqa: BLE001
        return int(ExitCode.FAILURE), "", f"internal error: verify {cert_path}: {type(exc).__name__}: {exc}"
    head = f"verify {cert_path} against {spec_path} ({cert.kind}, {len(cert.modes)} modes)"
    return result.code, head + "\n" + result.render(), ""


__all__ = ["Claim", "Verification", "VerifyInputError", "load_inputs", "provenance_mismatch", "run_verify",
           "shape_mismatch", "verify_certificate"]
