"""``min-bound`` for sampled-data loops: filters and V_p from one LMI per mode, bound minimised.

Theorem 2's proof needs exactly two facts about S = V_p + eta_o + eta_c (docs/derivations.md §5):
S' <= -r S on the flow set, and S+ <= max(chi, 1) S at switches (sampling events leave S unchanged).
D1-D3 are one sufficient way to get the first. In the quadratic case it is equivalent to a matrix
inequality (the exact reduction of ``sampling.flow_matrix``, valid when beta >= r): with the
thresholds fixed at mu_o = mu_c = 1 (the scale of eta is free, so this loses nothing) the form

    N = -r (V_p + |d_y|^2 + |d_z|^2) - (V_p' + eta_o' + eta_c')   at eta = |d|^2,    N >= 0

is affine in (M, beta_o, beta_c, rho_o, rho_c, gamma_o, gamma_c) for fixed r, with V_p = (x, e)' M (x, e)
and M = blkdiag(P_c, W) (the paper's cascade form) or, for the direct comparison, one full M; and affine
in the vertex matrices of a nonlinear mode's enclosure (|h(x)|^2 <= h_gain^2 |x|^2 bounds the rho_o
term there; a linear mode's |y|^2 = x'C'Cx is used exactly). So for fixed (r, chi) the design is an LMI
feasibility problem; chi is bisected and r searched
outside (the cvxpy problem is built once and re-solved with parameters; an inaccurate or failed step
counts as infeasible).

Threshold floor. Near the filters' steady state eta_o ~ rho_o |y|^2 / beta_o, an output event fires when
|d_y|^2 >= theta_o |y|^2 with the relative threshold theta_o = mu_o^2 rho_o / beta_o (input channel:
theta_c = mu_c^2 rho_c / (4 beta_c)). Without a floor the LMI drives theta towards zero (a rule that
samples >10^4 times per second). At mu = 1 the floor theta >= theta* is linear: rho_o >= theta_o* beta_o,
rho_c >= 4 theta_c* beta_c. The rescale below keeps N but not theta (docs/derivations.md §8), so its
target is chosen so that the floor also holds for the final numbers.

Largest thresholds within a bound (``search_sampled_max_threshold``, the default ``threshold_floor: max``):
the same problem with the floors max(theta, theta*) and chi = exp(r T) for a target bound T; feasibility is
monotone in theta, so theta is bisected at each r and r searched outside (docs/derivations.md §8,
"Communication against the bound").

The final solution is verified: the certified rate is the smallest generalised eigenvalue of (N_0, S)
over the vertices, backed off by 1e-6, and chi the exact generalised eigenvalue (by the caller).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.design.min_bound import (
    BisectionGrid,
    first_feasible_index,
    golden_section,
    minimise_bound,
    predict_index,
    solve_optimal,
)
from certgen.errors import NumericalError
from certgen.model.core import Model, SampledMode
from certgen.numeric import Array

KAPPA = 1e8
DELTA = 1e-3
RHO_MIN = 1e-6  # D3 wants rho positive definite; keeps the thresholds from collapsing to zero
FLOOR_SLACK = 1e-3  # the LMI asks theta >= (1 + FLOOR_SLACK) theta*, so solver tolerance cannot break the floor
BISECT_STEPS = 12
GOLDEN_STEPS = 7
# Upper ends of the chi bisection, tried in turn: at chi = 1e8 (against M <= KAPPA I) Clarabel often stops
# early or errs, and since a failed solve counts as infeasible, the whole rate then looks infeasible
# (measured on the shipped specs: the no-floor and direct searches lost most rates to this)
CHI_HIS = (1e4, 1e8)

Floors = tuple[tuple[float, float], ...]  # (theta_o*, theta_c*) per mode


@dataclass(frozen=True)
class SampledDesign:
    """Verified per-mode V_p matrices and filter gains, the certified rates and the LMI's chi.

    ``M`` is the (x, e) block of S per mode: blkdiag(P_c, W) for the cascade construction, one full
    matrix for the direct one (then ``P_c`` and ``W`` are its diagonal blocks, for information only).
    """

    P_c: tuple[Array, ...]
    W: tuple[Array, ...]
    gains: tuple[dict[str, float], ...]
    rates: tuple[float, ...]
    chi: float
    M: tuple[Array, ...] = ()
    floors: Floors | None = None
    full: bool = False


def threshold_ratios(g: Mapping[str, float]) -> tuple[float, float]:
    """The relative thresholds (theta_o, theta_c) = (mu_o^2 rho_o / beta_o, mu_c^2 rho_c / (4 beta_c)) of one
    mode's filter gains (module docstring): at the filters' steady state an event fires when
    |d_y|^2 >= theta_o |y|^2, resp. |d_z|^2 >= theta_c |z|^2."""
    return (g["mu_o"] ** 2 * g["rho_o"] / g["beta_o"], g["mu_c"] ** 2 * g["rho_c"] / (4 * g["beta_c"]))


def _selectors(n: int, ny: int) -> tuple[Array, Array, Array, Array]:
    dim = 3 * n + ny
    eye = np.eye(dim)
    return eye[:n], eye[n : 2 * n], eye[2 * n : 2 * n + ny], eye[2 * n + ny :]


def _vertex_maps(sm: SampledMode) -> list[tuple[Array, Array, Array, Array]]:
    """(Xdot, Edot) maps of v = (x, e, d_y, d_z) at every vertex, plus the X, E selectors."""
    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    X, E, Dy, Dz = _selectors(n, ny)
    out = []
    # a family's members' own (A - B K, -B K, A - L C, L), not the product of the sets, which would pair one
    # member's A - B K with another's B K (sound, and looser)
    for A, B, F, G in sm.cascade.combinations():
        # u_d = k(x + e + d_z): the input sampling error enters x' through the same gain as e (model.py)
        Xdot = A @ X + B @ (E + Dz)
        Edot = F @ E + G @ Dy
        out.append((Xdot, Edot, X, E))
    return out


def _output_form(sm: SampledMode, X: Array) -> Array:
    """|y|^2 as a form in v: exactly X'C'CX for a linear mode; h_gain^2 X'X for a nonlinear one, whose output
    is bounded by |h(x)| <= h_gain |x| only."""
    if sm.nonlinear:
        return float(sm.h_gain**2) * (X.T @ X)
    CX = sm.C @ X
    return np.asarray(CX.T @ CX, dtype=float)


def rescale_target(r_lmi: float, r_max: float) -> float:
    """The beta the solver's filters are rescaled to: the modes' own time scale, and at least 2 r."""
    return max(r_max, 2 * r_lmi)


class _Feasibility:
    def __init__(self, model: Model, r_max: float, floors: Floors | None = None, full: bool = False) -> None:
        import cvxpy

        cp: Any = cvxpy
        self.cp = cp
        self.r_max = r_max
        self.r = cp.Parameter(nonneg=True)
        self.chi = cp.Parameter(nonneg=True)
        self.keep = cp.Parameter(nonneg=True)  # 1 - r_lmi / t: the share of theta the rescale to t keeps
        n, ny = model.n_c, model.n_d
        dim = 3 * n + ny
        X, E, Dy, Dz = _selectors(n, ny)
        XE = np.vstack([X, E])
        cons: list[Any] = []
        self.Pc, self.W, self.M, self.g = [], [], [], []
        self.theta: list[tuple[tuple[Any, Any], tuple[Any, Any]]] = []
        self.floors = floors
        for sm in model.sampled:
            if full:
                M = cp.Variable((2 * n, 2 * n), symmetric=True)
                self.Pc.append(M[:n, :n])
                self.W.append(M[n:, n:])
            else:
                Pc = cp.Variable((n, n), symmetric=True)
                W = cp.Variable((n, n), symmetric=True)
                self.Pc.append(Pc)
                self.W.append(W)
                M = cp.bmat([[Pc, np.zeros((n, n))], [np.zeros((n, n)), W]])
            g = {k: cp.Variable(nonneg=True) for k in ("beta_o", "beta_c", "rho_o", "rho_c", "gamma_o", "gamma_c")}
            self.M.append(M)
            self.g.append(g)
            cons += [M >> np.eye(2 * n), M << KAPPA * np.eye(2 * n), g["beta_o"] >= self.r,
                     g["beta_c"] >= self.r, g["rho_o"] >= RHO_MIN, g["rho_c"] >= RHO_MIN]
            if floors is not None:
                # theta >= theta* both as solved (mu = 1: rho >= theta* beta, what holds when no rescale is
                # needed) and after the rescale to t (rho (1 - r/t) >= theta* (beta - r), see rescale_gains);
                # theta* and theta* r_lmi are parameters, so that the max-threshold search re-solves one problem
                pair = []
                for ch, q in (("o", 1.0), ("c", 4.0)):
                    rho, beta = g[f"rho_{ch}"], g[f"beta_{ch}"]
                    th, th_r = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
                    pair.append((th, th_r))
                    cons += [rho >= q * (1 + FLOOR_SLACK) * th * beta,
                             self.keep * rho >= q * (1 + FLOOR_SLACK) * (th * beta - th_r)]
                self.theta.append((pair[0], pair[1]))
            Y2 = _output_form(sm, X)
            Z = X + E
            for Xdot, Edot, _, _ in _vertex_maps(sm):
                XEdot = np.vstack([Xdot, Edot])
                vp = XE.T @ M @ XE
                vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE
                eo = -g["beta_o"] * (Dy.T @ Dy) + g["rho_o"] * Y2 + g["gamma_o"] * (Dy.T @ Dy)
                ec = -g["beta_c"] * (Dz.T @ Dz) + (g["rho_c"] / 4) * (Z.T @ Z) + g["gamma_c"] * (Dz.T @ Dz)
                # (1 + DELTA) r: strict slack, so that the verified rate of the rounded solution stays >= r
                N = -(1 + DELTA) * self.r * (vp + Dy.T @ Dy + Dz.T @ Dz) - (vdot + eo + ec)
                cons.append(0.5 * (N + N.T) >> 0)
            assert N.shape == (dim, dim)
        for i in range(len(model.sampled)):
            for j in range(len(model.sampled)):
                if i != j:
                    D = self.chi * self.M[i] - self.M[j]
                    cons.append(0.5 * (D + D.T) >> 0)
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def feasible(self, r: float, chi: float, values: bool = False) -> bool:
        """Status ``optimal`` at (r, chi) and the current floors; the variables are loaded only with ``values``
        (:meth:`hold`)."""
        self.r.value = r
        self.chi.value = chi
        r_lmi = (1 + DELTA) * r
        self.keep.value = 1 - r_lmi / rescale_target(r_lmi, self.r_max)
        if self.floors is not None:
            for (o, c), (th_o, th_c) in zip(self.theta, self.floors, strict=True):
                for (th, th_r), v in ((o, th_o), (c, th_c)):
                    th.value = v
                    th_r.value = v * r_lmi
        return solve_optimal(self.prob, values)

    def hold(self, r: float, chi: float) -> None:
        """Solve where the search found a feasible step, with the solution loaded into the variables (a new
        Clarabel solver on that step's data, as :meth:`certgen.design.min_bound._Feasibility.hold` explains: that
        step's solution)."""
        if not self.feasible(r, chi, values=True):
            raise NumericalError(f"min-bound (sampled): the re-solve at r = {r:.6g}, chi = {chi:.6g} is not optimal")


def rescale_gains(g: dict[str, float], r_lmi: float, target: float, floor: tuple[float, float] | None) -> None:
    """Trade the solver's large beta for a smaller threshold, in place (mu = 1 on entry).

    N depends on beta and mu only through K = (beta - r) / mu^2, so beta -> t, mu^2 = (t - r) / K keeps N.
    It does not keep theta: theta(t) = mu^2 rho / t = (rho / K) (1 - r / t) grows with t, so the floor
    theta(t) >= theta* holds iff t >= r / (1 - theta* K / rho) (docs/derivations.md §8). The LMI's floor
    makes that bound <= beta, so a target in [t, beta] always exists (at worst no rescale at all)."""
    for ch, quarter in (("o", 1.0), ("c", 0.25)):
        beta, rho = g[f"beta_{ch}"], g[f"rho_{ch}"]
        t = min(beta, target)
        if floor is not None and beta > r_lmi:
            # half the LMI's slack is kept for the final numbers (rounding to 15 digits comes after this)
            theta_star = (1 + FLOOR_SLACK / 2) * (floor[0] if ch == "o" else floor[1])
            need = theta_star * (beta - r_lmi) / (quarter * rho)
            t = max(t, min(beta, r_lmi / (1 - need))) if need < 1 else beta
        g[f"mu_{ch}"] = math.sqrt((t - r_lmi) / (beta - r_lmi)) if beta > t else 1.0
        g[f"beta_{ch}"] = t if beta > t else beta


def _model_key(model: Model) -> str:
    """sha256 of every number the LMIs of :class:`_Feasibility` read: per mode the output gain, whether it is
    nonlinear, C (a linear mode's |y|^2 = x'C'Cx) and the vertex matrices."""
    h = hashlib.sha256()
    for sm in model.sampled:
        h.update(repr(sm.h_gain).encode())
        h.update(b"nonlinear" if sm.nonlinear else b"linear")
        h.update(np.ascontiguousarray(sm.C, dtype=float).tobytes())
        h.update(str(sm.C.shape).encode())
        # a family's LMIs are imposed on its members' own combinations (_vertex_maps), not on the sets' product
        h.update(b"members" if sm.members is not None else b"sets")
        for k in "ABFG":
            for V in sm.cascade.vertices(k):
                h.update(np.ascontiguousarray(V, dtype=float).tobytes())
                h.update(str(V.shape).encode())
    return h.hexdigest()


DESIGN_MEMO: dict[tuple[str, Floors | None, bool, tuple[float, ...]], SampledDesign] = {}

#: the compiled problems of the last few models: the largest-threshold search re-solves the problem the floored
#: min-bound search compiled (floors, rates and chi are its Parameters), one cvxpy compile fewer per analysis
#: (about 0.4 s on the paper's example)
_PROBLEMS: dict[tuple[str, float, bool, bool, int], _Feasibility] = {}
_PROBLEMS_KEPT = 4


def _problem(model: Model, r_max: float, floors: Floors | None, full: bool) -> _Feasibility:
    """The :class:`_Feasibility` of ``model`` (compiled once per structure: floored or not, full or not) set to
    ``floors``, with no Clarabel solver kept from earlier solves: cvxpy updates a cached solver in place when Clarabel
    allows it, and a step's numbers could then depend on what the problem solved before, so each search starts
    as it would on a newly built problem (a new solver on its first step's data)."""
    import threading

    # per thread: a search sets the problem's Parameters before each step, so two threads must not share one
    key = (_model_key(model), r_max, floors is not None, full, threading.get_ident())
    fz = _PROBLEMS.get(key)
    if fz is None:
        while len(_PROBLEMS) >= _PROBLEMS_KEPT:
            _PROBLEMS.pop(next(iter(_PROBLEMS)))
        fz = _PROBLEMS[key] = _Feasibility(model, r_max, floors, full)
    cache = getattr(fz.prob, "_solver_cache", None)
    if isinstance(cache, dict):
        cache.clear()
    fz.floors = floors
    return fz


def design_sampled_min_bound(model: Model, floors: Floors | None = None, full: bool = False,
                             chi_his: tuple[float, ...] = CHI_HIS) -> SampledDesign:
    """Cached :func:`search_sampled_min_bound`, with each upper end of the chi bisection in ``chi_his`` tried
    in turn until one succeeds. Memoised (deterministic in the model's numbers; results are frozen):
    one analysis asks for each design once (tests/test_single_pass.py counts it); the memo serves repeated
    analyses of the same numbers in one process (``validate`` over specs that share modes, the test suite).

    Raises
    ------
    NumericalError
        The last search's error when none succeeds.
    """
    key = (_model_key(model), floors, full, chi_his)
    if key not in DESIGN_MEMO:
        err: NumericalError | None = None
        for chi_hi in chi_his:
            try:
                DESIGN_MEMO[key] = search_sampled_min_bound(model, floors, full, chi_hi)
                break
            except NumericalError as exc:
                err = exc
        else:
            assert err is not None
            raise err
    return DESIGN_MEMO[key]


def search_sampled_min_bound(model: Model, floors: Floors | None = None, full: bool = False,
                             chi_hi: float = CHI_HIS[0]) -> SampledDesign:
    """Search r, bisect chi, re-solve near the best pair, rescale, verify (module docstring).

    Parameters
    ----------
    model:
        The sampled-data model.
    floors:
        Per mode (theta_o*, theta_c*): the final relative thresholds are at least these; None for no floor.
    full:
        One full quadratic form on (x, e) per mode (direct comparison) instead of blkdiag(P_c, W).
    chi_hi:
        Upper end of the chi bisection.

    Raises
    ------
    NumericalError
        When a mode is not Hurwitz, no (r, chi) pair is feasible, or the final numbers fail verification.
    """
    if floors is not None and len(floors) != len(model.sampled):
        raise ValueError("one (theta_o, theta_c) floor per mode")
    r_max = _r_max(model)
    fz = _problem(model, r_max, floors, full)
    best_r, chi = minimise_bound(fz.feasible, 0.01 * r_max, 0.95 * r_max, chi_hi, "min-bound (sampled)",
                                 GOLDEN_STEPS, BISECT_STEPS)
    fz.hold(best_r, chi)
    return _extract(model, fz, best_r, chi, floors, full)


#: V_p's ISS pair (a_p, gamma_p) along the unsampled cascade is reported 1 % below V_p's exact rate: at the exact
#: rate backed off by 1e-6 the gain was ~1e7 per unit of lambda_min(M_p) on every shipped sampled loop, up to
#: 9467 x the max-decay design's; 1 % below it, at most 0.98 x on the shipped specs and 43 x on the test loops
#: (docs/derivations.md §4). Theorem 2's bound does not use the pair, so no Theorem-2 bound moves; Corollary 1's
#: comparison bound ln(chi_bar) / min_p a_p grows by 1 / 0.99
ISS_BACKOFF = 1e-2

THETA_STEPS = 10  # bisection steps on ln(theta) over [ln(min theta*), 0]: about 1.5 % resolution in theta
THETA_MAX = 1.0  # |d|^2 >= |y|^2: a threshold as large as the signal itself is the end of the search


def _uniform(base: Floors, theta: float) -> Floors:
    return tuple((max(theta, o), max(theta, c)) for o, c in base)


def search_sampled_max_threshold(model: Model, base: Floors, target: float, full: bool = False,
                                 rate: float | None = None) -> SampledDesign:
    """The largest uniform relative threshold whose certified bound is at most ``target`` (docs/derivations.md
    §8, "Communication against the bound").

    Per mode and channel the floor is max(theta, theta*) with theta* from ``base``, so the rule is never finer
    than the base's. For each rate r the bound ln(chi) / r <= target is chi = exp(r target); at fixed (r, chi)
    feasibility is monotone in theta (a larger floor only removes solutions), so theta*(r) is found by bisection
    on ln(theta), and r by golden section on theta*(r). An inaccurate or failed solve counts as infeasible.

    Parameters
    ----------
    model:
        The sampled-data model.
    base:
        Per mode (theta_o*, theta_c*), the smallest floors (the D1-D3 design's thresholds).
    target:
        The largest certified ADT bound accepted; the verified bound is at most this (the verified rate is at
        least r and the exact chi at most the LMI's).
    full:
        One full quadratic form on (x, e) per mode instead of blkdiag(P_c, W).
    rate:
        One mode only (no switch, so no bound to trade): the rate r itself, fixed; ``target`` is then unused.

    Raises
    ------
    NumericalError
        When no rate admits even the base floors within the target, or the final numbers fail verification.
    """
    if len(base) != len(model.sampled):
        raise ValueError("one (theta_o, theta_c) floor per mode")
    if rate is not None:
        if len(model.sampled) != 1 or not rate > 0:
            raise ValueError("a fixed rate is for one-mode loops, and must be positive")
        target = 0.0
    elif not (target > 0 and math.isfinite(target)):
        raise ValueError(f"the target bound must be positive and finite, not {target!r}")
    r_max = _r_max(model)
    fz = _problem(model, r_max, base, full)
    # ln(theta) on the grid of a THETA_STEPS-step bisection, largest theta at index 0 (never solved: the
    # bisection's upper end is not a candidate) and the base floors at the top, so that feasibility rises with
    # the index and each rate after the first two gallops from the answer interpolated at its neighbours
    # (certgen.design.min_bound.first_feasible_index): the bisection's answer, in fewer solves
    grid = BisectionGrid(math.log(THETA_MAX), math.log(min(min(pair) for pair in base)), THETA_STEPS)
    found: dict[float, float] = {}
    index: dict[float, int] = {}

    def feasible(r: float, theta: float) -> bool:
        fz.floors = _uniform(base, theta)
        return fz.feasible(r, math.exp(r * target))

    def best_theta(r: float) -> float:
        if r not in found:
            j = first_feasible_index(lambda k: feasible(r, math.exp(grid.value(k))), grid.top,
                                     predict_index(index, r, grid.top), lowest=1)
            if j is None:
                found[r] = -math.inf
            else:
                index[r], found[r] = j, grid.value(j)
        return found[r]

    if rate is not None:
        best_theta(rate)
    else:
        golden_section(lambda r: -best_theta(r), 0.01 * r_max, 0.95 * r_max, GOLDEN_STEPS)
    r = max(found, key=lambda k: (found[k], -k))
    if not math.isfinite(found[r]):
        raise NumericalError("max-threshold (sampled): " + (f"the rate {rate:.6g} is not certified" if rate else
                             f"no rate certifies a bound <= {target:.6g}") + " even at the base thresholds")
    # the problem must hold the chosen solution: re-solve there, a little inside the boundary when the re-solve
    # fails or its rounded, rescaled numbers do not verify (at the boundary of a wide parameter box the rounding
    # alone can leave a vertex without a positive certified rate; a smaller theta leaves room)
    last: NumericalError | None = None
    for back in (0.0, 1e-3, 1e-2, 5e-2):
        theta = math.exp(found[r]) * (1 - back)
        fz.floors = _uniform(base, theta)
        chi = math.exp(r * target) if rate is not None else _smallest_chi(fz, r, r * target)
        if fz.feasible(r, chi, values=True):
            try:
                return _extract(model, fz, r, chi, fz.floors, full)
            except NumericalError as exc:
                last = exc
    raise NumericalError("max-threshold (sampled): the final re-solve at the best (rate, theta) is not optimal"
                         + (f" or does not verify ({last})" if last is not None else ""))


#: bisection steps on ln(chi) at the max-threshold design's (r, theta): the bound is then within 1/2^8 of the
#: target above the smallest at that rate and threshold
CHI_STEPS = 8


def _smallest_chi(fz: _Feasibility, r: float, ln_hi: float) -> float:
    """The smallest chi in (1, exp(ln_hi)] feasible at rate r and the current floors, to CHI_STEPS bisection steps.

    The threshold search fixes chi = exp(r T) at the target T, so where theta stops growing before the target
    binds, the design at the chosen (r, theta) is feasible with a smaller chi, and the certificate states the
    rule's own bound, not the target (docs/derivations.md §8). Feasibility is monotone in chi (a larger chi only
    relaxes the switch condition); an inaccurate or failed step counts as infeasible, which keeps the answer at
    a feasible chi. (A plain bisection rather than certgen.design.min_bound.first_feasible_index: that one solves the
    top of the grid first, and here the top, exp(r T), is the search's own feasible answer.)"""
    lo, hi = 0.0, ln_hi
    for _ in range(CHI_STEPS):
        mid = 0.5 * (lo + hi)
        if fz.feasible(r, math.exp(mid)):
            hi = mid
        else:
            lo = mid
    return math.exp(hi)


MAX_MEMO: dict[tuple[str, Floors, float, bool, float | None], SampledDesign] = {}


def design_sampled_max_threshold(model: Model, base: Floors, target: float, full: bool = False,
                                 rate: float | None = None) -> SampledDesign:
    """Memoised :func:`search_sampled_max_threshold` (as :func:`design_sampled_min_bound`)."""
    key = (_model_key(model), base, target, full, rate)
    if key not in MAX_MEMO:
        MAX_MEMO[key] = search_sampled_max_threshold(model, base, target, full, rate)
    return MAX_MEMO[key]


def _r_max(model: Model) -> float:
    """Twice the slowest decay rate of the modes' A - BK and A - LC (the search's upper end of r)."""
    r_max = min(2 * min(-float(np.max(np.linalg.eigvals(A).real)), -float(np.max(np.linalg.eigvals(F).real)))
                for sm in model.sampled for A in sm.cascade.vertices("A") for F in sm.cascade.vertices("F"))
    if not r_max > 0:
        raise NumericalError("min-bound (sampled): a mode is not Hurwitz")
    return r_max


def _extract(model: Model, fz: _Feasibility, best_r: float, chi: float, floors: Floors | None,
             full: bool) -> SampledDesign:
    """The verified design from the solution ``fz`` holds (solved last at ``best_r``, ``chi``): rounded M,
    filters rescaled to the modes' time scale with the floor kept, certified rates."""
    from certgen.design.lyapunov import round_symmetric

    r_max = fz.r_max
    n = model.n_c
    Pcs, Ws, Ms, gains, rates = [], [], [], [], []
    raw = [np.asarray(fz.M[i].value, dtype=float) for i in range(len(model.sampled))]
    # S = V_p + eta_o + eta_c may be scaled by any common 1/s (M, rho, gamma / s, mu * sqrt(s)): rates, chi and
    # the thresholds theta = mu^2 rho / beta are unchanged. The solver's M sits anywhere in [I, KAPPA I]
    # (~1e7 for the largest-threshold designs); scaled to min lambda_min(M_p) = 1, V_p's ISS gain gamma_p is
    # stated per unit of |(x, e)|^2 instead of in the solver's arbitrary units
    scale = max(min(float(np.linalg.eigvalsh(0.5 * (Mr + Mr.T))[0]) for Mr in raw), 1.0)
    for i, sm in enumerate(model.sampled):
        M = round_symmetric(raw[i] / scale)
        if not full:
            M[:n, n:] = 0.0
            M[n:, :n] = 0.0
        g = {k: max(float(v.value), 0.0) for k, v in fz.g[i].items()}
        g["rho_o"] = max(g["rho_o"], RHO_MIN)
        g["rho_c"] = max(g["rho_c"], RHO_MIN)
        r_lmi = (1 + DELTA) * best_r
        target = rescale_target(r_lmi, r_max)
        if floors is not None:
            # the solver meets the floor only up to its feasibility tolerance, which is not small against a
            # theta* of 1e-8; raising rho to it exactly costs nothing measurable, and the rate is re-verified
            for ch, th, q in (("o", floors[i][0], 1.0), ("c", floors[i][1], 4.0)):
                beta = g[f"beta_{ch}"]
                need = q * (1 + FLOOR_SLACK) * th * max(beta, (beta - r_lmi) / (1 - r_lmi / target))
                g[f"rho_{ch}"] = max(g[f"rho_{ch}"], need)
        # the solver's large beta becomes a smaller threshold at the modes' own time scale, which keeps the
        # filters non-stiff; the verification below recomputes the rate from the final numbers anyway
        rescale_gains(g, r_lmi, target, None if floors is None else floors[i])
        for k in ("rho_o", "rho_c", "gamma_o", "gamma_c"):
            g[k] /= scale
        for k in ("mu_o", "mu_c"):
            g[k] *= math.sqrt(scale)
        g = {k: float(f"{v:.15e}") for k, v in g.items()}
        if floors is not None:
            thetas = threshold_ratios(g)
            if thetas[0] < floors[i][0] or thetas[1] < floors[i][1]:
                raise NumericalError(f"min-bound (sampled): mode '{sm.name}': relative thresholds {thetas} below "
                                     f"the floor {floors[i]}")
        rates.append(certified_flow_rate(sm, M, g))
        Pc, W = M[:n, :n].copy(), M[n:, n:].copy()
        for arr in (Pc, W, M):
            arr.setflags(write=False)
        Pcs.append(Pc)
        Ws.append(W)
        Ms.append(M)
        gains.append(g)
    return SampledDesign(tuple(Pcs), tuple(Ws), tuple(gains), tuple(rates), chi, tuple(Ms), floors, full)


def direct_bound(model: Model, floors: Floors | None = None) -> tuple[float, SampledDesign]:
    """The comparison construction: one full quadratic form on (x, e) per mode (not the paper's cascade
    construction), same flow-set LMI and floor; rate verified by generalised eigenvalues and chi exact
    (switches leave (x, e) and eta unchanged). Returns (bound, design)."""
    from certgen.numeric import exact_chi, round_up

    d = design_sampled_min_bound(model, floors, full=True)
    chi = 1.0
    for i, Mp in enumerate(d.M):
        for j, Mq in enumerate(d.M):
            if i != j:
                chi = max(chi, exact_chi(Mq, Mp))
    rate = min(d.rates)
    return (round_up(math.log(chi) / rate) if chi > 1 else 0.0), d


def direct_max_threshold(model: Model, base: Floors, target: float, rate: float | None = None
                         ) -> tuple[float, float, SampledDesign]:
    """The largest-threshold design with one full quadratic form on (x, e) per mode (comparison, not the paper's
    construction), at the same target: (bound with the exact chi, smallest theta, design)."""
    from certgen.numeric import exact_chi, round_up

    d = design_sampled_max_threshold(model, base, target, full=True, rate=rate)
    chi = max([1.0] + [exact_chi(Mq, Mp) for i, Mp in enumerate(d.M) for j, Mq in enumerate(d.M) if i != j])
    bound = round_up(math.log(chi) / min(d.rates)) if chi > 1 else 0.0
    return bound, min(min(threshold_ratios(g)) for g in d.gains), d


def flow_forms(sm: SampledMode, M: Array, g: Mapping[str, float]) -> tuple[list[Array], Array]:
    """The forms N_0 (per vertex, N = N_0 - r S) and S of the module docstring (eta at |d|^2 / mu^2), with
    V_p = (x, e)' M (x, e)."""
    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    X, E, Dy, Dz = _selectors(n, ny)
    XE = np.vstack([X, E])
    Z = X + E
    mo2, mc2 = g.get("mu_o", 1.0) ** 2, g.get("mu_c", 1.0) ** 2
    S = XE.T @ M @ XE + Dy.T @ Dy / mo2 + Dz.T @ Dz / mc2
    N0s = []
    for Xdot, Edot, _, _ in _vertex_maps(sm):
        XEdot = np.vstack([Xdot, Edot])
        vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE
        eo = (-g["beta_o"] / mo2 + g["gamma_o"]) * (Dy.T @ Dy) + g["rho_o"] * _output_form(sm, X)
        ec = (-g["beta_c"] / mc2 + g["gamma_c"]) * (Dz.T @ Dz) + (g["rho_c"] / 4) * (Z.T @ Z)
        N0 = -(vdot + eo + ec)
        N0s.append(0.5 * (N0 + N0.T))
    return N0s, 0.5 * (S + S.T)


def certified_flow_rate(sm: SampledMode, M: Array, g: Mapping[str, float]) -> float:
    """The largest r with N_0 - r S >= 0 at every vertex (generalised eigenvalue), backed off by 1e-6,
    and capped by beta (the reduction needs beta >= r). Raises NumericalError when it is not positive."""
    N0s, S = flow_forms(sm, M, g)
    if float(np.linalg.eigvalsh(S).min()) <= 0:
        raise NumericalError("min-bound (sampled): S is not positive definite")
    r = min(float(sla.eigh(N0, S, eigvals_only=True).min()) for N0 in N0s) * (1 - 1e-6)
    r = min(r, g["beta_o"], g["beta_c"])
    if not r > 0:
        raise NumericalError("min-bound (sampled): certified flow rate is not positive")
    return r


def floors_of(filters: Sequence[Any]) -> Floors:
    """(theta_o, theta_c) per mode of designed filters (objects with beta_*, rho_*, mu_* attributes)."""
    return tuple(threshold_ratios({k: float(getattr(f, k)) for k in ("beta_o", "rho_o", "mu_o", "beta_c", "rho_c",
                                                                         "mu_c")}) for f in filters)
