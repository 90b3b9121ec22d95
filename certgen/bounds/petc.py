"""Periodic event-triggered sampling (PETC) and periodic sampling on a fixed-rate loop.

Both channels are examined only at the ticks ``t_k = k h`` of one fixed-rate clock (docs/petc.md):

* sensor, at a tick: send ``y`` (``y_d := y``) iff ``|y - y_d|^2 > sigma_o^2 |y|^2``;
* controller, at a tick: send (``z_d := z``) iff ``|z - z_d|^2 > sigma_c^2 |z|^2``;
* a switch of mode forces both transmissions (the paper's ``G_sw``); the clock is *not* restarted.

``sigma = 0`` on both channels is periodic sampling at ``h`` (a transmission with nothing new is the same
as none). Triggered transmissions are therefore at least ``h`` apart by construction: ``h`` is the
guaranteed minimum inter-event time of each channel, in every mode; forced transmissions at switches are
counted apart.

The certificate is a clock-dependent quadratic Lyapunov function ``V_p(v, s) = v' X_p(s) v`` on
``v = (x, e, d_y, d_z)`` (``e = z - x``, ``d_y = y_d - y``, ``d_z = z_d - z``), with ``X_p(s)`` piecewise
linear in the clock ``s in [0, h]`` on nodes shared by all modes. Every condition is affine in the flow
matrix and in ``s`` on a segment, so it holds on the whole segment and on the convex hull of the flow
vertices when it holds at the segment's ends and at the vertices (docs/petc.md §2). That covers
nonlinear modes through their polytopic enclosures (certgen.model.nonlinear), with no matrix exponential.

Solver: cvxpy with Clarabel; a status other than ``optimal`` counts as infeasible. Every reported number is
recomputed from the returned matrices and multipliers (generalised eigenvalues, inflated by ``1e-9``
relative to the matrix norm), never taken from the solver.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

import numpy as np
import scipy.linalg as sla

from certgen.design.min_bound import CLARABEL_DEFAULTS, solve_status
from certgen.model.core import Model
from certgen.numeric import Array

_INFLATE = 1e-9  # relative rounding allowance of a verified eigenvalue (as in docs/derivations.md §1)


@dataclass(frozen=True)
class PetcMode:
    """One mode in the coordinates of the PETC analysis.

    Attributes
    ----------
    name : str
        Mode name.
    A_c, B_w, A_o, G : tuple of ndarray
        Vertex sets of ``x' = A_c x + B_w (e + d_z)`` and ``e' = A_o e + G d_y`` (singletons for a linear
        mode: ``A - BK``, ``-BK``, ``A - LC``, ``L``).
    C : ndarray
        The output matrix ``y = C x`` (the trigger needs a linear output map).
    """

    name: str
    A_c: tuple[Array, ...]
    B_w: tuple[Array, ...]
    A_o: tuple[Array, ...]
    G: tuple[Array, ...]
    C: Array
    #: correlated vertices (a sampled family's members: each one's A - BK, -BK, A - LC, L), used instead of the
    #: product of the four sets, which would pair one member's A - BK with another's BK (sound, and looser)
    joint: tuple[tuple[Array, Array, Array, Array], ...] | None = None

    @property
    def n(self) -> int:
        return int(self.C.shape[1])

    @property
    def ny(self) -> int:
        return int(self.C.shape[0])

    @property
    def dim(self) -> int:
        return 3 * self.n + self.ny

    def flow_vertices(self) -> list[Array]:
        """Vertices ``F`` of ``v' = F v`` between ticks (held values constant), docs/petc.md eq. (P1)."""
        n, ny = self.n, self.ny
        out = []
        combos = self.joint if self.joint is not None else itertools.product(self.A_c, self.B_w, self.A_o, self.G)
        for Ac, Bw, Ao, G in combos:
            xdot = np.hstack([Ac, Bw, np.zeros((n, ny)), Bw])      # x' = A_c x + B_w e + B_w d_z
            edot = np.hstack([np.zeros((n, n)), Ao, G, np.zeros((n, n))])
            F = np.vstack([xdot, edot, -self.C @ xdot, -(xdot + edot)])  # d_y' = -C x', d_z' = -(x' + e')
            out.append(np.asarray(F, dtype=float))
        return out


def linear_petc_mode(name: str, A: Array, B: Array, C: Array, K: Array, L: Array) -> PetcMode:
    """The :class:`PetcMode` of a linear mode (``u = -K z``, observer gain ``L``)."""
    BK = B @ K
    return PetcMode(name, (A - BK,), (-BK,), (A - L @ C,), (L,), C)


def petc_modes(model: Model, regional: bool = False) -> list[PetcMode] | str:
    """The modes in the coordinates of the fixed-rate analysis, or why there are none.

    With a declared region the enclosures hold on the region only, so the certificate needs the containment
    of a sublevel set (:func:`certgen.bounds.regional.rule_region`); ``regional`` says the caller adds it.
    """
    if model.region is not None and not regional:
        return "a region is declared: this certificate is global only"
    out: list[PetcMode] = []
    for sm in model.sampled:
        if sm.family:
            # a linear mode over a parameter box: every condition is affine in the flow matrix, which is affine in
            # (A, B), so the members' flow matrices cover the box (docs/petc.md §2; derivations §11)
            c = sm.cascade
            out.append(PetcMode(sm.name, c.vertices("A"), c.vertices("B"), c.vertices("F"), c.vertices("G"), sm.C,
                                joint=c.joint))
            continue
        if sm.linear is not None:
            out.append(linear_petc_mode(sm.name, sm.A, sm.B, sm.C, sm.K, sm.L))
            continue
        enc = sm.enclosure
        if enc is None or sm.reasons:
            return f"mode '{sm.name}' has no cascade enclosure (L4)"
        if len(enc.H) != 1:
            return f"mode '{sm.name}' has a nonlinear output map: the tick rule compares |y - y_d| with |y|"
        out.append(PetcMode(sm.name, enc.A_c, enc.B, enc.A_o, enc.G, enc.H[0]))
    return out


@dataclass(frozen=True)
class PetcRule:
    """The rule: tick period and relative thresholds per mode (all zero: periodic sampling)."""

    h: float
    sigma_o: tuple[float, ...]
    sigma_c: tuple[float, ...]

    @property
    def periodic(self) -> bool:
        return all(s == 0.0 for s in self.sigma_o + self.sigma_c)


RuleT = TypeVar("RuleT")


@dataclass(frozen=True)
class RuleCertificate(Generic[RuleT]):
    """Result of a rule's certification (:func:`certify_petc`, ``certify_time_regularised``); every number is
    verified from ``X`` and ``tau`` alone.

    Attributes
    ----------
    ok : bool
        The verification passed (rate ``a > 0``; ``tau_a_bound`` finite).
    rule :
        The rule certified.
    tau_a_bound : float
        GUES for every switching signal with ADT ``tau_a > tau_a_bound`` (any ``N0``); 0 for one mode.
    a : float
        Verified decay rate of ``V`` between switches, transmissions included.
    kappa : float
        Verified ``V(after) / V(before)`` bound at a transmission (<= 1 up to rounding).
    mu : float
        Verified ``V_q / V_p`` bound at a switch, at every clock value.
    X : tuple of tuple of ndarray
        Node matrices per mode (their layout: the subclass).
    tau : tuple of ndarray
        S-procedure multipliers per mode (their layout: the subclass).
    nodes : int
        Number of clock segments ``M``.
    solves, failed : int
        SDP solves and non-optimal statuses.
    seconds : float
        Wall time.
    reason : str
        Why ``ok`` is False, or "".
    """

    ok: bool
    rule: RuleT
    tau_a_bound: float = math.inf
    a: float = 0.0
    kappa: float = math.inf
    mu: float = math.inf
    X: tuple[tuple[Array, ...], ...] = ()
    tau: tuple[Array, ...] = ()
    nodes: int = 0
    solves: int = 0
    failed: int = 0
    seconds: float = 0.0
    reason: str = ""


@dataclass(frozen=True)
class PetcCertificate(RuleCertificate[PetcRule]):
    """:class:`RuleCertificate` of a fixed-rate rule: ``X[p][i] = X_p(s_i)``, ``i = 0..M``, on the tick clock;
    ``tau[p]`` of shape (4, 2): rows (hold,hold), (send,hold), (hold,send), (send,send) of (output, input),
    columns (output, input)."""


# the four tick outcomes: (output sent, input sent)
CASES: tuple[tuple[bool, bool], ...] = ((False, False), (True, False), (False, True), (True, True))


def _blocks(m: PetcMode) -> dict[str, Array]:
    """Selectors on ``v = (x, e, d_y, d_z)`` and the reset and trigger matrices (docs/petc.md §1)."""
    n, ny, N = m.n, m.ny, m.dim
    eye = np.eye(N)
    Sx, Se = eye[0:n], eye[n:2 * n]
    Ey, Ez = eye[2 * n:2 * n + ny], eye[2 * n + ny:N]
    Ry = eye.copy()
    Ry[2 * n:2 * n + ny, 2 * n:2 * n + ny] = 0.0
    Rz = eye.copy()
    Rz[2 * n + ny:, 2 * n + ny:] = 0.0
    return {"Sx": Sx, "Se": Se, "Ey": Ey, "Ez": Ez, "Ry": Ry, "Rz": Rz, "R": Ry @ Rz, "I": eye}


def trigger_forms(m: PetcMode, sigma_o: float, sigma_c: float) -> tuple[Array, Array]:
    """``Q_o, Q_c`` with ``v' Q_o v = |d_y|^2 - sigma_o^2 |C x|^2`` and ``v' Q_c v = |d_z|^2 - sigma_c^2 |x + e|^2``:
    a channel sends at a tick iff its form is positive."""
    b = _blocks(m)
    Cy = m.C @ b["Sx"]
    Zs = b["Sx"] + b["Se"]
    return (b["Ey"].T @ b["Ey"] - sigma_o ** 2 * Cy.T @ Cy, b["Ez"].T @ b["Ez"] - sigma_c ** 2 * Zs.T @ Zs)


def reset_of(m: PetcMode, case: tuple[bool, bool]) -> Array:
    """The tick's reset ``v+ = J v`` for ``case = (output sent, input sent)``."""
    b = _blocks(m)
    J = b["I"]
    if case[0]:
        J = b["Ry"] @ J
    if case[1]:
        J = b["Rz"] @ J
    return J


def _sym(M: Any) -> Any:
    return 0.5 * (M + M.T)


class _Lmi:
    """The feasibility SDP of docs/petc.md §2 for one structure (modes, nodes, switch conditions, periodic or not),
    compiled once: the period enters through ``1 / delta`` (delta = h / nodes), the thresholds through ``sigma^2``
    and the search through ``a`` and ``mu``, all cvxpy Parameters, so that the periods a rule search tries re-solve
    one problem instead of compiling one each (issue #16: on the paper's example a compile cost more than the
    solve)."""

    def __init__(self, modes: Sequence[PetcMode], nodes: int, periodic: bool, switches: bool = True) -> None:
        import cvxpy

        cp: Any = cvxpy
        self.cp = cp
        self.P = len(modes)
        self.nodes = nodes
        self.periodic = periodic
        N = modes[0].dim
        self.inv_delta = cp.Parameter(nonneg=True)
        self.a = cp.Parameter(nonneg=True)
        self.mu = cp.Parameter(nonneg=True)
        self.s2o = [cp.Parameter(nonneg=True) for _ in modes]
        self.s2c = [cp.Parameter(nonneg=True) for _ in modes]
        self.X = [[cp.Variable((N, N), symmetric=True) for _ in range(nodes + 1)] for _ in modes]
        self.tau = [cp.Variable((4, 2), nonneg=True) for _ in modes]
        eye = np.eye(N)
        cons: list[Any] = []
        for p, m in enumerate(modes):
            Xs = self.X[p]
            cons += [X >> eye for X in Xs]
            Fs = m.flow_vertices()
            for i in range(nodes):
                D = self.inv_delta * (Xs[i + 1] - Xs[i])
                for X in (Xs[i], Xs[i + 1]):
                    for F in Fs:
                        cons.append(-_sym(D + F.T @ X + X @ F + self.a * X) >> 0)
            # trigger_forms with sigma^2 a parameter: Q = E'E - sigma^2 W'W, so tau Q = tau E'E - (sigma^2 tau) W'W
            b = _blocks(m)
            Cy = m.C @ b["Sx"]
            Zs = b["Sx"] + b["Se"]
            Ey2, Wo2 = b["Ey"].T @ b["Ey"], Cy.T @ Cy
            Ez2, Wc2 = b["Ez"].T @ b["Ez"], Zs.T @ Zs
            for k, case in enumerate(CASES if not periodic else ((True, True),)):
                J = reset_of(m, case)
                lhs = J.T @ Xs[0] @ J - Xs[nodes]
                if not periodic:
                    to, tc = self.tau[p][k, 0], self.tau[p][k, 1]
                    lhs = lhs + (1 if case[0] else -1) * (to * Ey2 - (self.s2o[p] * to) * Wo2)
                    lhs = lhs + (1 if case[1] else -1) * (tc * Ez2 - (self.s2c[p] * tc) * Wc2)
                cons.append(-_sym(lhs) >> 0)
        if self.P > 1 and switches:
            for p, m in enumerate(modes):
                Jsw = reset_of(m, (True, True))
                for q in range(self.P):
                    if q != p:
                        for i in range(nodes + 1):
                            cons.append(_sym(self.mu * self.X[p][i] - Jsw.T @ self.X[q][i] @ Jsw) >> 0)
        self.prob = cp.Problem(cp.Minimize(0), cons)
        self.solves = 0
        self.failed = 0

    def at(self, rule: PetcRule) -> _Lmi:
        """Set the rule's period and thresholds (``rule.periodic`` must match the compiled structure); the solve
        counters restart, so that each certification counts its own."""
        if rule.periodic != self.periodic or len(rule.sigma_o) != self.P:
            raise ValueError("the rule does not match the compiled LMI")
        self.inv_delta.value = 1.0 / (rule.h / self.nodes)
        for p in range(self.P):
            self.s2o[p].value = rule.sigma_o[p] ** 2
            self.s2c[p].value = rule.sigma_c[p] ** 2
        self.solves = self.failed = 0
        return self

    def solve(self, a: float, mu: float) -> tuple[tuple[tuple[Array, ...], ...], tuple[Array, ...]] | None:
        """Solve at ``(a, mu)``; the matrices and multipliers on status ``optimal`` only."""
        self.a.value = a
        self.mu.value = mu
        self.solves += 1
        status = solve_status(self.prob, CLARABEL_DEFAULTS)
        if status != "optimal":
            self.failed += status == "failed"
            return None
        Xs = tuple(tuple(np.asarray(_sym(X.value), dtype=float) for X in row) for row in self.X)
        # a periodic rule has no multipliers in its problem (their values stay unset): zeros
        taus = tuple(np.zeros((4, 2)) if self.periodic or t.value is None
                     else np.maximum(np.asarray(t.value, dtype=float), 0.0) for t in self.tau)
        return Xs, taus


class PetcLmis:
    """The compiled SDPs of one list of modes and one node count, shared by the :func:`certify_petc` calls that
    pass it (the periods of a rule search): one problem per (mode subset, switch conditions, periodic or not)."""

    def __init__(self, modes: Sequence[PetcMode], nodes: int) -> None:
        self.modes = tuple(modes)
        self.nodes = nodes
        self._lmis: dict[tuple[tuple[int, ...], bool, bool], _Lmi] = {}

    def get(self, idx: Sequence[int], switches: bool, rule: PetcRule) -> _Lmi:
        """The SDP of modes ``idx`` (with or without the switch conditions) set to ``rule``'s numbers (``rule``
        holds the thresholds of those modes only)."""
        key = (tuple(idx), switches, rule.periodic)
        if key not in self._lmis:
            self._lmis[key] = _Lmi([self.modes[p] for p in idx], self.nodes, rule.periodic, switches=switches)
        return self._lmis[key].at(rule)


def _gen_lmax(M: Array, X: Array) -> float:
    """Upper bound of ``lambda_max(M, X)`` (``v'Mv <= lambda v'Xv``) for ``X`` positive definite, inflated by
    ``1e-9`` of the scaled matrix norm; ``inf`` when ``X`` is not positive definite."""
    try:
        Lc = np.linalg.cholesky(X)
    except np.linalg.LinAlgError:
        return math.inf
    Li = sla.solve_triangular(Lc, np.eye(X.shape[0]), lower=True)
    S = Li @ _sym(M) @ Li.T
    ev = np.linalg.eigvalsh(_sym(S))
    return float(ev[-1] + _INFLATE * max(1.0, float(np.max(np.abs(ev)))))


@dataclass(frozen=True)
class Verified:
    """Numbers recomputed from a candidate's matrices (docs/petc.md §3)."""

    flow_rate: float   # -max generalised eigenvalue of the flow conditions
    kappa: float
    mu: float
    a: float           # flow_rate - ln(max(kappa, 1)) / h
    bound: float


def verify(modes: Sequence[PetcMode], rule: PetcRule, X: Sequence[Sequence[Array]],
           tau: Sequence[Array]) -> Verified:
    """Recompute the rate, the tick gain, the switch gain and the ADT bound from ``X`` and ``tau``.

    Parameters
    ----------
    modes, rule : as in :func:`certify_petc`.
    X : node matrices per mode (``M + 1`` each, the same ``M`` for every mode).
    tau : multipliers per mode, shape (4, 2), clipped at 0 by the caller or here.

    Returns
    -------
    Verified
    """
    nodes = len(X[0]) - 1
    delta = rule.h / nodes
    lam = -math.inf
    kappa = 0.0
    for p, m in enumerate(modes):
        Xs = X[p]
        for i in range(nodes):
            D = (Xs[i + 1] - Xs[i]) / delta
            for Xj in (Xs[i], Xs[i + 1]):
                for F in m.flow_vertices():
                    lam = max(lam, _gen_lmax(D + F.T @ Xj + Xj @ F, Xj))
        Qo, Qc = trigger_forms(m, rule.sigma_o[p], rule.sigma_c[p])
        t = np.maximum(np.asarray(tau[p], dtype=float), 0.0) if len(tau) else np.zeros((4, 2))
        for k, case in enumerate(CASES if not rule.periodic else ((True, True),)):
            J = reset_of(m, case)
            M = J.T @ Xs[0] @ J
            if not rule.periodic:
                # on the case's region each multiplier term is >= 0, so v'J'X_0Jv <= v'Mv <= kappa V(v, h)
                M = M + (1 if case[0] else -1) * t[k, 0] * Qo + (1 if case[1] else -1) * t[k, 1] * Qc
            kappa = max(kappa, _gen_lmax(M, Xs[nodes]))
    mu = 0.0
    if len(modes) > 1:
        for p, m in enumerate(modes):
            Jsw = reset_of(m, (True, True))
            for q in range(len(modes)):
                if q != p:
                    for i in range(nodes + 1):
                        mu = max(mu, _gen_lmax(Jsw.T @ X[q][i] @ Jsw, X[p][i]))
    flow_rate = -lam
    a = flow_rate - max(0.0, math.log(kappa)) / rule.h if kappa > 0 else flow_rate
    if not (a > 0 and math.isfinite(a)):
        return Verified(flow_rate, kappa, mu, a, math.inf)
    bound = 0.0 if len(modes) == 1 else max(0.0, math.log(mu)) / a if mu > 0 else 0.0
    return Verified(flow_rate, kappa, mu, a, bound)


@dataclass(frozen=True)
class Search:
    """Outcome of :func:`search`: the verified numbers and the solution they come from, or the reason."""

    ok: bool
    verified: Verified | None
    solution: Any
    reason: str
    solves: int
    failed: int

    def fields(self, n_modes: int) -> dict[str, Any]:
        """The certificate fields of the outcome (verified numbers, matrices, multipliers, counts)."""
        kw: dict[str, Any] = {"solves": self.solves, "failed": self.failed, "reason": self.reason}
        if self.verified is not None and self.solution is not None:
            v = self.verified
            kw.update(tau_a_bound=v.bound, a=v.a, kappa=v.kappa, mu=v.mu if n_modes > 1 else 1.0,
                      X=self.solution[0], tau=self.solution[1])
        return kw


class RuleLmi(Protocol):
    """A feasibility SDP of a clock-dependent certificate with the rate ``a`` and switch gain ``mu`` as parameters."""

    solves: int
    failed: int

    def solve(self, a: float, mu: float) -> Any:
        """The solution (matrices, multipliers) on status ``optimal``, else None."""


def _joint_ceiling(lms: Sequence[RuleLmi], rate_steps: int) -> float:
    """min_p of each mode's rate ceiling (the largest ``a`` feasible at ``mu = 1`` without the switch conditions,
    on the grid of a doubling from 0.5 and ``rate_steps`` bisection steps), every mode already feasible at a = 0.

    One search on the conjunction instead of one per mode: the conjunction's doubling stops at the first level
    where some mode fails, and its bisection then finds the grid point of the smallest ceiling, the very number
    the per-mode searches' minimum is, because each mode's feasible rates form an interval from 0 (a smaller
    rate only relaxes the decrease). A rate is decided by the mode that failed last first, and a mode already
    feasible at a larger rate (or infeasible at a smaller one) is not solved again. Only the ceiling is used past
    this point when there are two modes or more (the switched problem is solved at fractions of it), so no
    per-mode solution is kept. On the paper's example this saves 7 of the 21 ceiling solves of its rule search."""
    n = len(lms)
    ok_at = [0.0] * n  # the largest rate each mode is known feasible at
    bad_at = [math.inf] * n  # the smallest rate each mode is known infeasible at
    order = list(range(n))

    def joint(a: float) -> bool:
        if any(b <= a for b in bad_at):
            return False
        for p in list(order):
            if ok_at[p] >= a:
                continue
            if lms[p].solve(a, 1.0) is None:
                bad_at[p] = a
                order.remove(p)
                order.insert(0, p)
                return False
            ok_at[p] = a
        return True

    lo, hi = 0.0, 0.5
    while hi < 1e3:
        if not joint(hi):
            break
        lo, hi = hi, 2 * hi
    for _ in range(rate_steps):
        mid = 0.5 * (lo + hi)
        if joint(mid):
            lo = mid
        else:
            hi = mid
    return lo


def search(n_modes: int, make_lmi: Callable[[list[int], bool], RuleLmi], check: Callable[[Any], Verified],
           first_reason: Callable[[int], str], *, rate_steps: int = 3, fractions: Sequence[float] = (0.4, 0.7),
           ln_mu_tol: float = 0.1, tau_a_max: float | None = None) -> Search:
    """The bound search shared by the fixed-rate certificates (docs/petc.md §3).

    First the largest flow rate ``a_max`` feasible without the switch conditions, mode by mode (bisection), then
    for ``a = f a_max``, ``f`` in ``fractions``, the smallest switch gain ``mu`` (bisection on ``ln mu``). The
    candidate with the smallest verified bound is kept (for one mode: the largest verified rate).

    Parameters
    ----------
    n_modes : int
        Number of modes.
    make_lmi : callable
        ``make_lmi(mode_indices, switches)`` compiles the SDP of those modes, with or without (S).
    check : callable
        Verifies a full solution (the per-mode solutions stacked) and returns its :class:`Verified` numbers.
    first_reason : callable
        The message when mode ``p`` is infeasible already at rate 0.
    rate_steps, fractions, ln_mu_tol, tau_a_max :
        As in :func:`certify_petc`.
    """
    solves = failed = 0
    # 1. the rate ceiling, mode by mode: without the switch conditions the modes decouple. Every mode's
    # feasibility at a = 0 comes first, so that a period too long for one mode costs one solve per mode.
    lms: list[RuleLmi] = []
    firsts: list[Any] = []
    for p in range(n_modes):
        lm = make_lmi([p], False)
        s0 = lm.solve(0.0, 1.0)
        lms.append(lm)
        firsts.append(s0)
        if s0 is None:
            return Search(False, None, None, first_reason(p), sum(x.solves for x in lms),
                          sum(x.failed for x in lms))
    if n_modes == 1:
        lm, best = lms[0], firsts[0]
        lo, hi = 0.0, 0.5
        while hi < 1e3:
            s = lm.solve(hi, 1.0)
            if s is None:
                break
            lo, best, hi = hi, s, 2 * hi
        for _ in range(rate_steps):
            mid = 0.5 * (lo + hi)
            s = lm.solve(mid, 1.0)
            if s is None:
                hi = mid
            else:
                lo, best = mid, s
        sol1 = ((best[0][0],), (best[1][0],))
        v1 = check(sol1)
        ok1 = math.isfinite(v1.bound)
        return Search(ok1, v1, sol1, "" if ok1 else "verification failed", lm.solves, lm.failed)
    a_max = _joint_ceiling(lms, rate_steps)
    solves, failed = sum(x.solves for x in lms), sum(x.failed for x in lms)
    if not a_max > 0:
        # every fraction of a zero ceiling is rate 0, where no switch gain gives a bound: nothing to solve
        return Search(False, None, None, "no switch gain verified at any rate tried", solves, failed)
    # 2. the switch gain at fractions of the ceiling (bisection on ln mu). With a target bound, one solve at
    # the largest admissible mu decides a fraction, and a short bisection below it tightens the bound.
    lmi = make_lmi(list(range(n_modes)), True)
    cands: list[tuple[Verified, Any]] = []
    for f in fractions:
        a = f * a_max
        if tau_a_max is not None and math.isfinite(tau_a_max):
            hi_m = min(0.98 * tau_a_max * a, 24.0)
            s_hi = lmi.solve(a, math.exp(hi_m))
            if s_hi is None:
                continue
            lo_m, steps = 0.0, 5
        else:
            hi_m = 2.0
            s_hi = lmi.solve(a, math.exp(hi_m))
            while s_hi is None and hi_m < 24.0:
                hi_m *= 2.0
                s_hi = lmi.solve(a, math.exp(hi_m))
            if s_hi is None:
                continue
            lo_m, steps = 0.0, 64
        s1 = lmi.solve(a, 1.0)
        if s1 is not None:
            hi_m, s_hi = 0.0, s1
        while hi_m - lo_m > ln_mu_tol and steps > 0:
            steps -= 1
            mid = 0.5 * (lo_m + hi_m)
            s = lmi.solve(a, math.exp(mid))
            if s is None:
                lo_m = mid
            else:
                hi_m, s_hi = mid, s
        vv = check(s_hi)
        if math.isfinite(vv.bound):
            cands.append((vv, s_hi))
            if tau_a_max is not None and vv.bound <= tau_a_max:
                break
    solves, failed = solves + lmi.solves, failed + lmi.failed
    if not cands:
        return Search(False, None, None, "no switch gain verified at any rate tried", solves, failed)
    vbest, sbest = min(cands, key=lambda c: c[0].bound)
    return Search(True, vbest, sbest, "", solves, failed)


def certify_petc(modes: Sequence[PetcMode], rule: PetcRule, *, nodes: int = 8, rate_steps: int = 3,
                 fractions: Sequence[float] = (0.4, 0.7), ln_mu_tol: float = 0.05,
                 tau_a_max: float | None = None, lmis: PetcLmis | None = None) -> PetcCertificate:
    """Certify the rule on the switched loop, with the smallest ADT bound the search finds (:func:`search`).

    Parameters
    ----------
    modes : sequence of PetcMode
        Modes of equal dimensions.
    rule : PetcRule
        Tick period and thresholds.
    nodes : int
        Clock segments of ``X_p(s)``.
    rate_steps : int
        Bisection steps on the rate.
    fractions : sequence of float
        Rate fractions tried for the switch gain.
    ln_mu_tol : float
        Bisection tolerance on ``ln mu``.
    tau_a_max : float, optional
        Stop as soon as a verified bound at or below this value is found.
    lmis : PetcLmis, optional
        Compiled SDPs of the same ``modes`` and ``nodes`` to re-solve (a search over periods passes one); a fresh
        set otherwise.

    Returns
    -------
    PetcCertificate
    """
    t0 = time.perf_counter()
    if len({m.dim for m in modes}) != 1:
        raise ValueError("PETC modes must share dimensions")

    if lmis is None:
        lmis = PetcLmis(modes, nodes)
    elif lmis.modes != tuple(modes) or lmis.nodes != nodes:
        raise ValueError("the compiled LMIs belong to other modes or another node count")
    cache = lmis

    def make(idx: list[int], switches: bool) -> RuleLmi:
        sub = PetcRule(rule.h, tuple(rule.sigma_o[p] for p in idx), tuple(rule.sigma_c[p] for p in idx))
        return cache.get(idx, switches, sub)

    def why(p: int) -> str:
        return (f"mode {modes[p].name}: no clock-dependent quadratic Lyapunov function at h = {rule.h:.4g} s "
                f"(sigma_o = {rule.sigma_o[p]:.3g}, sigma_c = {rule.sigma_c[p]:.3g})")

    res = search(len(modes), make, lambda sol: verify(modes, rule, *sol), why, rate_steps=rate_steps,
                 fractions=fractions, ln_mu_tol=ln_mu_tol, tau_a_max=tau_a_max)
    return PetcCertificate(res.ok, rule, nodes=nodes, seconds=time.perf_counter() - t0, **res.fields(len(modes)))
