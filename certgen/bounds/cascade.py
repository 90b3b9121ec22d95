"""Bounds stage: ISS constants per mode (Prop. 2), the jump gain chi_bar, and the ADT bound.

Every formula is derived in docs/derivations.md (sections 1-3); the paper's Linear Case has errata
(gamma_c misses 1/lambda_min(P_o); eq. (defchibar) ranges over p != q only). Norms are Euclidean for
vectors and spectral for matrices. Floating-point constants carry a relative safety factor SAFETY:
rates are multiplied by (1 - SAFETY), gains and chi_bar by (1 + SAFETY).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from certgen.design.lyapunov import LyapunovSolution
from certgen.errors import NumericalError
from certgen.model.core import CascadeMode, Model
from certgen.numeric import SAFETY, Array, exact_chi, round_up
from certgen.numeric import lmax as _lmax
from certgen.numeric import lmin as _lmin
from certgen.numeric import norm2 as _norm2


@dataclass(frozen=True)
class ModeGains:
    """Per-mode constants, named as in the paper (Section 3, Linear Case, corrected).

    V_o' <= -a_o V_o + gamma_o |d|^2,  V_c' <= -a_c V_c + gamma_c V_o (+ gamma_c_d |d_z|^2),
    V_p = weight V_o + V_c,  V_p' <= -a_p V_p + gamma_p |d|^2.
    """

    name: str
    lyap_o: LyapunovSolution
    lyap_c: LyapunovSolution
    a_o: float
    gamma_o: float
    a_c: float
    gamma_c: float
    gamma_c_d: float | None
    nu_bar: float
    weight: float
    a_p: float
    gamma_p: float

    @property
    def P_o(self) -> Array:
        return self.lyap_o.P

    @property
    def P_c(self) -> Array:
        return self.lyap_c.P

    def M(self) -> Array:
        """The matrix of V_p on z = (x, e): blkdiag(P_c, weight P_o)."""
        return np.asarray(sla.block_diag(self.P_c, self.weight * self.P_o))


#: The LaTeX of what :func:`mode_gains` computes: key -> (symbol, cascade formula, sampled-kind formula, or ""
#: when it is the same). The reports typeset these, so that each formula and its code live in one module
#: (docs/derivations.md §2 and §4 derive them).
PROP2_LATEX: dict[str, tuple[str, str, str]] = {
    "a_o": (r"a_{o,p}", r"\lambda_{\min}(Q_{o,p}) / (2 \lambda_{\max}(P_{o,p}))", ""),
    "gamma_o": (r"\gamma_{o,p}", r"2 \lVert P_{o,p} G_p \rVert^2 / \lambda_{\min}(Q_{o,p})",
                r"2 \lVert P_{o,p} L_p \rVert^2 / \lambda_{\min}(Q_{o,p})"),
    "a_c": (r"a_{c,p}", r"\lambda_{\min}(Q_{c,p}) / (2 \lambda_{\max}(P_{c,p}))", ""),
    "gamma_c": (r"\gamma_{c,p}",
                r"2 \lVert P_{c,p} B_p \rVert^2 / (\lambda_{\min}(Q_{c,p}) \lambda_{\min}(P_{o,p}))",
                r"4 \lVert P_{c,p} B_p K_p \rVert^2 / (\lambda_{\min}(Q_{c,p}) \lambda_{\min}(P_{o,p}))"),
    "gamma_c_d": (r"\gamma_{c,d,p}", r"4 \lVert P_{c,p} B_{z,p} \rVert^2 / \lambda_{\min}(Q_{c,p})",
                  r"4 \lVert P_{c,p} B_p K_p \rVert^2 / \lambda_{\min}(Q_{c,p})"),
    "nu_bar": (r"\bar\nu_p", r"\gamma_{c,p} / a_{o,p}", ""),
    "weight": (r"\nu_p", r"4 \bar\nu_p \text{ (Prop. 2), unless given}", ""),
    "a_p": (r"a_p", r"\min\lbrace a_{c,p},\ a_{o,p} (1 - \bar\nu_p / \nu_p)\rbrace", ""),
    "gamma_p": (r"\gamma_p", r"\nu_p \gamma_{o,p}", ""),
}


def mode_gains(
    mode: CascadeMode,
    lyap_o: LyapunovSolution,
    lyap_c: LyapunovSolution,
    weight: float | None = None,
    B_z: Array | None = None,
    B_z_set: tuple[Array, ...] | None = None,
) -> ModeGains:
    """ISS constants of one mode from verified Lyapunov matrices.

    Parameters
    ----------
    mode:
        x' = A x + B e, e' = F e + G d.
    lyap_o, lyap_c:
        Verified P_o (for F) and P_c (for A).
    weight:
        The weight of V_o in V_p; default 4 nu_bar (Prop. 2, nu_p = 4 nu_bar_p). Any weight > nu_bar
        gives a_p = min(a_c, a_o (1 - nu_bar / weight)).
    B_z:
        Sampled-data only: the gain of d_z in x' (hypothesis (L5), label spvcp). The Young split then
        has three terms and gives gamma_c (on V_o) and gamma_c_d (on |d_z|^2) separately.

    Notes
    -----
    a_o = lambda_min(Q_o) / (2 lambda_max(P_o)), gamma_o = 2 ||P_o G||^2 / lambda_min(Q_o);
    a_c = lambda_min(Q_c) / (2 lambda_max(P_c)), gamma_c = 2 ||P_c B||^2 / (lambda_min(Q_c) lambda_min(P_o))
    (with B_z: 4 instead of 2 in both gains); nu_bar = gamma_c / a_o (eq. defbarnu).
    """
    qo, qc = _lmin(lyap_o.Q), _lmin(lyap_c.Q)
    po_min, po_max, pc_max = _lmin(lyap_o.P), _lmax(lyap_o.P), _lmax(lyap_c.P)
    k = 2.0 if B_z is None else 4.0
    # the spectral norm is convex, so over a polytope of gains its maximum sits at a vertex
    g_norm = max(_norm2(lyap_o.P @ G) for G in mode.vertices("G"))
    b_norm = max(_norm2(lyap_c.P @ B) for B in mode.vertices("B"))
    a_o = qo / (2 * po_max) * (1 - SAFETY)
    with np.errstate(over="ignore"):  # an overflow is caught by the finiteness test below
        gamma_o = float(2 * np.float64(g_norm) ** 2 / qo * (1 + SAFETY))
        gamma_c = float(k * np.float64(b_norm) ** 2 / (qc * po_min) * (1 + SAFETY))
        bz2 = None if B_z is None else float(k * np.float64(
            max(_norm2(lyap_c.P @ Bz) for Bz in (B_z_set or (B_z,)))) ** 2 / qc * (1 + SAFETY))
    a_c = qc / (2 * pc_max) * (1 - SAFETY)
    gamma_c_d = bz2
    bz_norm = 0.0 if bz2 is None else bz2
    if not all(math.isfinite(v) and v >= 0 for v in (a_o, gamma_o, a_c, gamma_c, bz_norm)) or a_o <= 0:
        raise NumericalError(f"mode '{mode.name}': ISS constants are not finite positive numbers "
                             f"(a_o = {a_o!r}, gamma_o = {gamma_o!r}, a_c = {a_c!r}, gamma_c = {gamma_c!r}); "
                             "the matrices are too badly scaled")
    nu_bar = gamma_c / a_o
    if weight is None:
        weight = 4 * nu_bar if nu_bar > 0 else 1.0
    if weight <= nu_bar:
        a_p = -math.inf
    else:
        a_p = min(a_c, a_o * (1 - nu_bar / weight)) * (1 - SAFETY)
    gamma_p = weight * gamma_o * (1 + SAFETY)
    return ModeGains(mode.name, lyap_o, lyap_c, a_o, gamma_o, a_c, gamma_c, gamma_c_d, nu_bar, float(weight),
                     a_p, gamma_p)


@dataclass(frozen=True)
class PairGain:
    """Jump gain for one ordered switch p -> q: V_q(z+) <= chi V_p(z) + rho |d|^2."""

    source: str
    target: str
    chi_exact: float
    chi_ratio: float | None
    rho: float


@dataclass(frozen=True)
class SwitchBound:
    """The hybrid-level constants of Theorem 1 / Corollary 1.

    Attributes
    ----------
    chi_bar:
        The jump gain the bound uses: per switch the smaller valid one of exact and (defchibar), times
        (1 + eps) where that switch's jump carries d (Young's split of the d term), maximised over p != q.
    chi_exact, chi_defchibar:
        Largest generalised eigenvalue of J'M_q J against M_p over p != q, and eq. (defchibar)
        (identity jumps only, else None).
    a, a_mode:
        min_p a_p and the mode that attains it.
    chi_pair:
        The ordered pair (p, q) that sets chi_bar.
    tau_a_bound:
        The certified ADT lower bound (strict: tau_a > tau_a_bound), or None when there is none.
    """

    pairs: tuple[PairGain, ...]
    chi_exact: float
    chi_defchibar: float | None
    chi_bar: float
    chi_pair: tuple[str, str] | None
    rho: float
    epsilon: float | None
    a: float
    a_mode: str
    tau_a_bound: float | None


def jump_gain(M_from: Array, M_to: Array, J: Array | None = None) -> float:
    """The exact jump gain of one switch: the smallest verified chi with V_q(J z) <= chi V_p(z).

    With V_p = z'M_p z this is the top generalised eigenvalue of (J'M_q J, M_p), rounded up
    (docs/derivations.md §3, "Exact jump gain"; J = I for the sampled loop's switches, §5 "Jumps").
    """
    N = M_to if J is None else J.T @ M_to @ J
    return exact_chi(0.5 * (N + N.T), M_from)


def worst_pair(gains: Sequence[tuple[tuple[str, str], float]]) -> tuple[float, tuple[str, str] | None]:
    """The largest gain over ordered mode pairs and the pair that sets it (the first one on a tie).

    Without pairs (one mode, no switch) the gain is 1 and the pair None: chi enters every bound as
    ln(max(chi, 1)).
    """
    best, pair = 1.0, None
    for pq, c in gains:
        if pair is None or c > best:
            best, pair = c, pq
    return best, pair


def identity_switch_gains(Ms: Sequence[tuple[str, Array]]) -> list[tuple[tuple[str, str], float]]:
    """jump_gain over every ordered pair p != q, in mode order, for switches that keep the state (J = I)."""
    return [((p, q), jump_gain(Mp, Mq)) for p, Mp in Ms for q, Mq in Ms if p != q]


def switch_bound(model: Model, gains: list[ModeGains], epsilon: float | None) -> SwitchBound:
    """chi_bar, a and the ADT bound of Corollary 1 (identity-type jumps) or Theorem 1 (jumps with d).

    With V_p = z'M_p z and z+ = J z + E d:
    V_q(z+) <= (1 + eps) z'J'M_q J z + (1 + 1/eps) d'E'M_q E d, so chi = (1 + eps) chi_exact and
    rho = (1 + 1/eps) lambda_max(E'M_q E). Theorem 1 with psi(s) = a s (phi(s) = s^2) then gives
    tau_a > ln(chi_bar) / a: its own (1 + eps') split of phi may take any eps' > 0 because the condition
    is strict (docs/derivations.md §3). Without d this is Corollary 1.
    """
    by_name = {g.name: g for g in gains}
    a_mode = min(gains, key=lambda g: g.a_p).name
    a = by_name[a_mode].a_p
    carry_d = model.jumps_carry_d
    if carry_d and epsilon is None:
        raise NumericalError("jumps carry d but no epsilon was given")  # the pipeline checks first
    eps = epsilon if carry_d else None
    pairs: list[PairGain] = []
    for (p, q), jump in sorted(model.jumps.items()):
        chi_e = jump_gain(by_name[p].M(), by_name[q].M(), jump.J)
        ratio = None
        if jump.identity:
            gp, gq = by_name[p], by_name[q]
            ratio = max(
                gq.weight * _lmax(gq.P_o) / (gp.weight * _lmin(gp.P_o)),
                _lmax(gq.P_c) / _lmin(gp.P_c),
            ) * (1 + SAFETY)
        rho = 0.0
        if eps is not None and np.any(jump.E):
            rho = (1 + 1 / eps) * _lmax(jump.E.T @ by_name[q].M() @ jump.E) * (1 + SAFETY)
        pairs.append(PairGain(p, q, chi_e, ratio, rho))
    if not pairs:
        return SwitchBound((), 1.0, None, 1.0, None, 0.0, eps, a, a_mode, 0.0 if a > 0 else None)
    chi_exact_max = max(pg.chi_exact for pg in pairs)
    chi_def = (max(pg.chi_ratio for pg in pairs if pg.chi_ratio is not None)
               if all(pg.chi_ratio is not None for pg in pairs) else None)

    def used(pg: PairGain) -> float:
        # the Young split costs (1 + eps) only on the switches whose jump carries d
        c = pg.chi_exact if pg.chi_ratio is None else min(pg.chi_exact, pg.chi_ratio)
        return c * (1 + eps) if (eps is not None and pg.rho > 0) else c

    setter = max(pairs, key=used)
    chi_bar = used(setter)
    rho = max(pg.rho for pg in pairs)
    tau: float | None
    if a <= 0 or not math.isfinite(a):
        tau = None
    else:
        # phi(s) = s^2: the split of phi(chi V + rho |d|^2) in Theorem 1's proof may use any eps' > 0,
        # so the strict condition tau_a > ln(chi_bar) / a suffices
        tau = round_up(math.log(chi_bar) / a) if chi_bar > 1 else 0.0
    return SwitchBound(tuple(pairs), chi_exact_max, chi_def, chi_bar, (setter.source, setter.target), rho, eps,
                       a, a_mode, tau)


def iss_estimate(gains: Sequence[ModeGains], chi_bar: float, a: float, n0: float,
                 tau_a: float) -> tuple[float, float, float]:
    """Constants (c, r, g) of |z(t)| <= c e^{-r t} |z(0)| + g sup|d| for every ADT(tau_a, N0) signal, z = (x, e).

    Between switches V' <= -a V + gamma |d|^2; at a switch V_q <= chi V_p. With N(t, s) <= N0 + (t - s)/tau_a,
    V(t) <= chi^N0 e^{-lam t} V(0) + chi^N0 gamma sup|d|^2 / lam with lam = a - ln(max(chi, 1))/tau_a, and
    lambda_min(M) |z|^2 <= V <= lambda_max(M) |z|^2 give c = sqrt(chi^N0 lmax/lmin), r = lam/2,
    g = sqrt(chi^N0 gamma/(lam lmin)) (docs/derivations.md §3, "The ISS estimate"). Identity-type jumps only
    (no d in the jumps); needs lam > 0.
    """
    chi = max(chi_bar, 1.0)
    lam = a - math.log(chi) / tau_a
    if not lam > 0:
        raise ValueError(f"tau_a = {tau_a:g} is not above ln(chi)/a = {math.log(chi) / a:g}")
    lo = min(_lmin(g.M()) for g in gains)
    hi = max(_lmax(g.M()) for g in gains)
    gamma = max(g.gamma_p for g in gains)
    grow = chi**n0
    return (math.sqrt(grow * hi / lo) * (1 + SAFETY), lam / 2 * (1 - SAFETY),
            math.sqrt(grow * gamma / (lam * lo)) * (1 + SAFETY))


def mode_dependent_adt(sb: SwitchBound, gains: Sequence[ModeGains]) -> dict[str, float]:
    """Mode-dependent ADT bounds (as in Zhao, Zhang, Shi & Liu, IEEE TAC 57(7), 2012) for the unforced cascade.

    With mu_p = max(1, max_q chi_pq) over the switches out of p (the jump gains of the certificate, d = 0, so no
    Young split) and a_p the decay rate of V_p, every switching signal with N_p(s, t) <= N0 + T_p(s, t) / tau_p
    for all s < t and every mode p (N_p: switches out of p in (s, t]; T_p: time spent in p there), with
    tau_p > ln(mu_p) / a_p, makes the unforced cascade GUES (docs/derivations.md §3, "Mode-dependent ADT"):
    ln V(t) - ln V(s) <= sum_p [N0 ln mu_p - T_p (a_p - ln(mu_p) / tau_p)].

    Returns
    -------
    dict
        ``{mode: bound on tau_p}``, each at most the uniform Corollary 1 bound ln(chi_bar)/a.
    """
    out: dict[str, float] = {}
    for g in gains:
        chis = [pg.chi_exact if pg.chi_ratio is None else min(pg.chi_exact, pg.chi_ratio)
                for pg in sb.pairs if pg.source == g.name]
        mu = max([1.0] + chis)
        out[g.name] = round_up(math.log(mu) / g.a_p) if mu > 1 and g.a_p > 0 else (0.0 if g.a_p > 0 else math.inf)
    return out
