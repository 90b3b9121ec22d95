"""The ``min-bound`` objective: Lyapunov matrices chosen to minimise the certified ADT bound itself.

For linear cascade modes the paper's construction V_p = w V_o + V_c is a block-diagonal quadratic form
z'M_p z, M_p = blkdiag(P_c, W_p) with W_p = w P_o. Instead of bounding its derivative through the norm
inequalities of Section 3, take the ISS gains straight from one LMI (docs/derivations.md §8): for a fixed
rate a,

    [[A'P_c + P_c A + a P_c,  P_c B],
     [B'P_c,                  F'W + W F + a W]]  <=  -delta M_p        (V_p' <= -a V_p when d = 0)

and gamma_p follows by a Schur complement. The jump condition chi M_p - J'M_q J >= 0 (or its (z, d) block
form with a free rho) is an LMI for fixed chi, with the relative scale of the M_p free, so the best
scaling (sqrt(r_12 r_21) for two modes, a max-cycle-mean in general) comes out of the solver. The
bound ln(chi)/a is minimised by bisection on chi (a cvxpy problem built once, re-solved with parameters;
an inaccurate or failed step counts as infeasible) inside a golden-section search on a. Only the final
solution is used, and it is verified by eigenvalues before any constant is computed from it.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.design.lyapunov import SOLVER_OPTS, SOLVER_THREADS
from certgen.errors import NumericalError
from certgen.model.core import CascadeMode, Model
from certgen.numeric import Array

DELTA = 1e-4  # relative strictness of the decrease LMI (keeps gamma_p finite)
KAPPA = 1e8  # M_p <= KAPPA I, keeps the solver away from unbounded directions
BISECT_STEPS = 16
#: the cascade default's ISS gain may be at most this multiple of the max-decay design's, both normalised by
#: :func:`normalised_gain` (docs/derivations.md §8, "The ISS gain cap"); imposed at GAIN_CAP_MARGIN of it so that
#: the solver's feasibility tolerance cannot carry the verified gain past the stated cap
GAIN_CAP = 1e3
GAIN_CAP_MARGIN = 0.9
GOLDEN_STEPS = 10
#: Clarabel's iteration limit on a search step (its own default is 200). A step that has not converged by then
#: counts as infeasible, as every non-optimal step does: a step is never called feasible by the cap, and whatever
#: a search then returns is verified (the searches assume feasibility switches once along a bisection, so a step
#: wrongly counted infeasible may move their answer; soundness rests on the verification, not on the oracle).
#: Measured on every shipped spec with ``--full`` (stop 34): the 1,673 steps that end optimal take 16 iterations
#: at the median, 53 at the 99th percentile and 76 at most (3 above 70), while the steps that end infeasible,
#: inaccurate or at the limit run to the cap; at 80 every search returns the same grid point as at 100 (every
#: shipped output byte-identical), and the steps stopped at the cap, the most expensive third of a search near its
#: boundary, cost a fifth less. A spec whose optimal steps need 80-100 iterations gets a larger bound than at 100
#: (docs/derivations.md §1, "Solver settings")
SEARCH_MAX_ITER = 80
#: the Clarabel settings of a search step: SOLVER_OPTS' tolerances with the iteration cap above
SEARCH_OPTS: dict[str, float] = {**SOLVER_OPTS, "max_iter": SEARCH_MAX_ITER}


@dataclass(frozen=True)
class BoundDesign:
    """Verified block-diagonal V_p per mode with its certified rate and gain."""

    P_c: tuple[Array, ...]
    W: tuple[Array, ...]
    a_p: tuple[float, ...]
    gamma_p: tuple[float, ...]
    a_target: float
    M_full: tuple[Array, ...] | None = None  # the direct construction's full V_p matrices


class _Feasibility:
    """The parametrised feasibility problem (a, chi) for all modes at once."""

    def __init__(self, model: Model, full: bool = False, gamma_cap: tuple[float, ...] | None = None) -> None:
        import cvxpy

        # cvxpy's atoms (bmat, ...) are not visible to mypy through its package exports
        cp: Any = cvxpy

        self.cp = cp
        self.model = model
        nc, no, nd = model.n_c, model.n_o, model.n_d
        self.a = cp.Parameter(nonneg=True)
        self.chi = cp.Parameter(nonneg=True)
        self.Pc = [cp.Variable((nc, nc), symmetric=True) for _ in model.modes]
        self.W = [cp.Variable((no, no), symmetric=True) for _ in model.modes]
        cons = []
        n = nc + no
        idx = {m.name: i for i, m in enumerate(model.modes)}
        self.M = []
        self.full = [cp.Variable((n, n), symmetric=True) for _ in model.modes] if full else []
        for i, mode in enumerate(model.modes):
            Pc, W = self.Pc[i], self.W[i]
            M = self.full[i] if full else cp.bmat([[Pc, np.zeros((nc, no))], [np.zeros((no, nc)), W]])
            self.M.append(M)
            cons += [M >> np.eye(n), M << KAPPA * np.eye(n)]
            # the decrease LMI is affine in (A, B, F): imposing it at every vertex covers the whole LDI
            for A, B, F in vertex_triples(mode):
                if full:
                    Acal = np.block([[A, B], [np.zeros((no, nc)), F]])
                    blk = Acal.T @ M + M @ Acal + (1 + DELTA) * self.a * M
                else:
                    top = A.T @ Pc + Pc @ A + (1 + DELTA) * self.a * Pc
                    off = Pc @ B
                    bot = F.T @ W + W @ F + (1 + DELTA) * self.a * W
                    blk = cp.bmat([[top, off], [off.T, bot]])
                cons.append(0.5 * (blk + blk.T) << 0)
            if gamma_cap is not None:
                # V_p' <= -a V_p + cap t |d|^2 at every vertex with M >= t I (t >= 1): this is exactly
                # gamma_p / lambda_min(M_p) <= cap, the scale-free gain, and stays linear in (M, t)
                # (the gain is a variable below cap t rather than the constant cap t in the block: a cap of 1e16,
                # as a poor reference design gives, would otherwise put 1e16 into the LMI and spoil the solve)
                t, g = cp.Variable(nonneg=True), cp.Variable(nonneg=True)
                cons += [t >= 1, M >> t * np.eye(n), g <= gamma_cap[i] * t]
                for A, B, F in vertex_triples(mode):
                    Acal = np.block([[A, B], [np.zeros((no, nc)), F]])
                    for G in mode.vertices("G"):
                        if not np.any(G):
                            continue
                        Gcal = np.vstack([np.zeros((nc, G.shape[1])), G])
                        dec = Acal.T @ M + M @ Acal + self.a * M
                        cap_blk = cp.bmat([[0.5 * (dec + dec.T), M @ Gcal],
                                           [Gcal.T @ M, -g * np.eye(G.shape[1])]])
                        cons.append(0.5 * (cap_blk + cap_blk.T) << 0)
        self.rho = cp.Variable(nonneg=True) if model.jumps_carry_d else None
        for (p, q), jump in sorted(model.jumps.items()):
            Mp, Mq = self.M[idx[p]], self.M[idx[q]]
            if np.any(jump.E):
                assert self.rho is not None  # a jump with E != 0 is what makes model.jumps_carry_d true
                JE = np.hstack([jump.J, jump.E])
                lhs = cp.bmat([[self.chi * Mp, np.zeros((n, nd))], [np.zeros((nd, n)), self.rho * np.eye(nd)]])
                big = lhs - JE.T @ Mq @ JE
            else:
                big = self.chi * Mp - jump.J.T @ Mq @ jump.J
            cons.append(0.5 * (big + big.T) >> 0)
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def feasible(self, a: float, chi: float, values: bool = False) -> bool:
        """Status ``optimal`` at (a, chi); the variables are loaded only with ``values`` (:meth:`hold`)."""
        self.a.value = a
        self.chi.value = chi
        return solve_optimal(self.prob, values)

    def hold(self, a: float, chi: float) -> None:
        """Solve at a pair the search found feasible, with the solution loaded into the variables. The search's
        steps read the status only; they pass cvxpy's solver cache, but these problems do not let Clarabel update a
        solver in place (``is_data_update_allowed()`` is false on every shipped spec), so each step, and this
        re-solve, is a new solver on its own data: that step's solution (where an in-place update is allowed, cvxpy
        uses it, and the numbers may then depend on what the solver solved before)."""
        if not self.feasible(a, chi, values=True):
            raise NumericalError(f"min-bound: the re-solve at a = {a:.6g}, chi = {chi:.6g} is not optimal")


#: Clarabel's own default tolerances (1e-8), which the periodic and fixed-rate certificates were tuned with (and one
#: solver thread, as everywhere)
CLARABEL_DEFAULTS: dict[str, float] = dict(SOLVER_THREADS)


def solve_status(prob: Any, opts: dict[str, float] | None = None, values: bool = True) -> str:
    """Solve with Clarabel (at ``opts``, default SEARCH_OPTS; CLARABEL_DEFAULTS is Clarabel's own tolerances; both
    carry certgen.design.lyapunov.SOLVER_THREADS, one solver thread) and classify:
    ``"optimal"``, ``"infeasible"`` (a certificate of infeasibility), or ``"failed"`` (a solver error, or any
    inaccurate or other status). Only ``"optimal"`` may be used; callers that count numerical trouble count
    ``"failed"``.

    With ``values=False`` only the status is read: the same problem data reach Clarabel through cvxpy's own
    ``get_problem_data`` and ``SolvingChain.solve_via_data`` (the two halves of ``Problem.solve``, with its
    default warm start and solver cache), and cvxpy's status map classifies the result, but the solution is not
    unpacked into the variables, which on the small feasibility SDPs of the bound searches costs as much as
    Clarabel's own solve. The variables then hold whatever an earlier full solve left in them."""
    import cvxpy as cp

    o = dict(SEARCH_OPTS if opts is None else opts)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Solution may be inaccurate" comes with a status rejected below
            if values:
                prob.solve(solver=cp.CLARABEL, **o)
                status = prob.status
            else:
                from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

                data, chain, _ = prob.get_problem_data(cp.CLARABEL, solver_opts=o)
                raw = chain.solve_via_data(prob, data, True, False, o)
                status = CLARABEL.STATUS_MAP.get(str(raw.status), cp.SOLVER_ERROR)
    except cp.error.SolverError:
        return "failed"
    if status == cp.OPTIMAL:
        return "optimal"
    return "infeasible" if status == cp.INFEASIBLE else "failed"


def solve_optimal(prob: Any, values: bool = True) -> bool:
    """Solve a parametrised feasibility problem at SEARCH_OPTS; only status ``optimal`` counts as feasible (an
    inaccurate or failed step is infeasible, so cvxpy's warning about it adds nothing). ``values=False``: the
    status only (:func:`solve_status`), for the steps of a search whose solution nobody reads."""
    return solve_status(prob, values=values) == "optimal"


Feasible = Callable[[float, float], bool]


class BisectionGrid:
    """The values a bisection of ``steps`` steps between ``v0`` (index 0) and ``v_top`` (index 2**steps) can
    return, each computed exactly as that bisection computes it (0.5 (lo + hi) along the unique path to it), so
    that a search over grid indices returns the very float the plain bisection would."""

    def __init__(self, v0: float, v_top: float, steps: int) -> None:
        self.top = 1 << steps
        self._val: dict[int, float] = {0: v0, self.top: v_top}

    def value(self, k: int) -> float:
        if k not in self._val:
            low = k & -k  # k sits at the bisection node halfway between k - low and k + low
            self._val[k] = 0.5 * (self.value(k - low) + self.value(k + low))
        return self._val[k]


class _ChiGrid(BisectionGrid):
    """The ln(chi) grid of a bisection on [0, ln(hi)]."""

    def __init__(self, hi: float, steps: int) -> None:
        super().__init__(0.0, math.log(hi), steps)


def _min_chi_index(feasible: Feasible, a: float, grid: _ChiGrid, guess: int | None) -> int | None:
    """Smallest grid index k whose chi = exp(grid.value(k)) is feasible at rate a (feasibility is monotone
    in chi), or None when the top of the grid is infeasible (:func:`first_feasible_index`)."""
    return first_feasible_index(lambda k: feasible(a, math.exp(grid.value(k))), grid.top, guess)


def first_feasible_index(oracle: Callable[[int], bool], top: int, guess: int | None,
                         lowest: int = 0) -> int | None:
    """Smallest index k in [lowest, top] with ``oracle(k)``, for an oracle monotone in k (False, then True); None
    when ``oracle(top)`` is False. Indices below ``lowest`` count as infeasible and are never solved.

    Without a guess this is the plain bisection: k = 0 first (when ``lowest`` is 0), then the top, then
    halving. With a guess (the answer at a nearby rate) it probes the guess and gallops away from it by doubling
    steps until the answer is bracketed, then bisects the bracket: the same index under monotone feasibility, in
    about 2 log2|k - guess| + 2 solves instead of the bisection's steps + 2. An infeasible guess is followed by
    the top of the grid, as in the plain bisection, so that a rate with nothing feasible costs two solves, not
    a gallop; no index is solved twice."""
    seen: dict[int, bool] = {}

    def ok(k: int) -> bool:
        if k not in seen:
            seen[k] = oracle(k)
        return seen[k]

    if guess is None or guess <= lowest:
        if lowest == 0 and ok(0):
            return 0
        if not ok(top):
            return None
        lo, hi = max(lowest - 1, 0), top
    elif ok(guess):
        hi, step, lo = guess, 1, lowest - 1
        while True:
            k = max(hi - step, lowest)
            if ok(k):
                hi = k
                if k == lowest:
                    return lowest
                step *= 2
            else:
                lo = k
                break
    else:
        if not ok(top):
            return None
        lo, step, hi = guess, 1, top
        while lo + step < top:
            k = lo + step
            if ok(k):
                hi = k
                break
            lo, step = k, 2 * step
    while hi - lo > 1:
        # the bisection node between lo and hi: the grid index with the most trailing zeros in (lo, hi)
        mid = _node_between(lo, hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _node_between(lo: int, hi: int) -> int:
    """The index in (lo, hi) with the most trailing zero bits (a mid of the bisection tree; any index in
    between would do for correctness, this one keeps the probes on values the plain bisection also uses)."""
    bit = 1 << (hi - 1).bit_length()
    while bit > 1:
        k = (lo // bit + 1) * bit
        if k < hi:
            return k
        bit >>= 1
    return lo + 1


def predict_index(found: dict[float, int], a: float, top: int) -> int | None:
    """The grid index at rate a interpolated through the (up to) three nearest rates already searched:
    chi*(a) is smooth in a, so a quadratic through close neighbours lands within a few cells, where the
    gallop of :func:`first_feasible_index` is short. Only a guess: the search's answer does not depend on it. None
    (the plain bisection) before two rates are known: one neighbour alone is usually farther off than the
    bisection is long."""
    if len(found) < 2:
        return None
    near = sorted(found, key=lambda b: abs(b - a))[:3]
    est = 0.0
    for i, bi in enumerate(near):
        w = 1.0
        for j, bj in enumerate(near):
            if j != i:
                w *= (a - bj) / (bi - bj)
        est += w * found[bi]
    return int(min(max(round(est), 0), top)) if math.isfinite(est) else found[near[0]]


def golden_section(cost: Callable[[float], float], lo: float, hi: float, steps: int) -> None:
    """``steps`` golden-section steps on [lo, hi] towards a minimum of ``cost`` (ties keep the left point); the
    caller reads the best point from its own record of the evaluations (``cost`` is usually memoised)."""
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    for _ in range(steps):
        if cost(x1) <= cost(x2):
            hi, x2 = x2, x1
            x1 = hi - g * (hi - lo)
        else:
            lo, x1 = x1, x2
            x2 = lo + g * (hi - lo)


def minimise_bound(feasible: Feasible, lo: float, hi: float, chi_hi: float, what: str,
                   golden_steps: int = GOLDEN_STEPS, bisect_steps: int = BISECT_STEPS) -> tuple[float, float]:
    """Golden-section search of ln(chi*(a)) / a over a in [lo, hi], chi*(a) by bisection on ln(chi) (each
    rate after the first starts from the answer at the nearest rate already searched: the same grid, the same
    answer, fewer solves); then a re-solve slightly inside the boundary (where solves turn inaccurate). Returns
    the (a, chi) re-solved last; a caller whose ``feasible`` reads the status only re-solves there for the values.

    Raises NumericalError when no pair is feasible or the final re-solve fails."""
    cache: dict[float, float] = {}
    grid = _ChiGrid(chi_hi, bisect_steps)
    found: dict[float, int] = {}

    def cost(a: float) -> float:
        if a not in cache:
            guess = predict_index(found, a, grid.top)
            k = _min_chi_index(feasible, a, grid, guess)
            if k is not None:
                found[a] = k
            # log(exp(v)) as the chi the solver saw, so that chi below is exactly the one solved at
            cache[a] = math.inf if k is None else math.log(math.exp(grid.value(k))) / a
        return cache[a]

    golden_section(cost, lo, hi, golden_steps)
    best = min(cache, key=lambda k: (cache[k], -k))
    if not math.isfinite(cache[best]):
        raise NumericalError(f"{what}: no feasible (rate, chi) pair found")
    chi = math.exp(cache[best] * best)
    for back in (1e-4, 1e-3, 1e-2, 5e-2):
        if feasible(best * (1 - back), chi * (1 + back)):
            return best * (1 - back), chi * (1 + back)
    raise NumericalError(f"{what}: the final re-solve near the best (rate, chi) is not optimal")


DESIGN_MEMO: dict[tuple[str, float, bool, tuple[float, ...] | None], BoundDesign] = {}


def model_key(model: Model) -> str:
    """sha256 of a model's vertex matrices and jump maps: the numbers every search depends on."""
    import hashlib

    h = hashlib.sha256()
    for m in model.modes:
        for k in "ABFG":
            for V in m.vertices(k):
                h.update(np.ascontiguousarray(V, dtype=float).tobytes())
                h.update(str(V.shape).encode())
    for key, jump in sorted(model.jumps.items()):
        h.update(repr(key).encode())
        h.update(jump.J.tobytes())
        h.update(jump.E.tobytes())
    return h.hexdigest()


def design_min_bound(model: Model, chi_hi: float = 1e8, full: bool = False,
                     gamma_cap: tuple[float, ...] | None = None) -> BoundDesign:
    """Memoised :func:`search_min_bound` (deterministic in the model's numbers; results are frozen):
    one analysis asks for each design once (tests/test_single_pass.py counts it); the memo serves repeated
    analyses of the same numbers in one process (``validate`` over specs that share modes, the test suite)."""
    key = (model_key(model), chi_hi, full, gamma_cap)
    if key not in DESIGN_MEMO:
        DESIGN_MEMO[key] = search_min_bound(model, chi_hi, full, gamma_cap)
    return DESIGN_MEMO[key]


def search_min_bound(model: Model, chi_hi: float = 1e8, full: bool = False,
                     gamma_cap: tuple[float, ...] | None = None) -> BoundDesign:
    """Search a, bisect chi, re-solve at the best pair and verify (module docstring).

    With ``gamma_cap`` (one number per mode) the LMI also imposes V_p' <= -a V_p + cap_p |d|^2 at the search's
    rate a, and the certified (a_p, gamma_p) are taken at that rate (docs/derivations.md §8, "The ISS gain cap"): at
    the exact rate of M_p the gain is unbounded, which is what a bound-minimising design without the cap reports.

    Raises
    ------
    NumericalError
        When no (a, chi) pair is feasible or the final solution fails verification.
    """
    a_max = min(2 * min(-float(np.max(np.linalg.eigvals(A).real)), -float(np.max(np.linalg.eigvals(F).real)))
                for m in model.modes for A, _, F in vertex_triples(m))
    if not a_max > 0:
        raise NumericalError("min-bound: a mode is not Hurwitz")
    fz = _Feasibility(model, full, gamma_cap)
    best_a, best_chi = minimise_bound(fz.feasible, 0.02 * a_max, 0.98 * a_max, chi_hi, "min-bound")
    fz.hold(best_a, best_chi)
    rate = best_a if gamma_cap is not None else None
    Pcs, Ws, aps, gps, fulls = [], [], [], [], []
    for i, mode in enumerate(model.modes):
        if full:
            M = np.array(fz.full[i].value, dtype=float)
            M = 0.5 * (M + M.T)
            nc = model.n_c
            Pc, W = M[:nc, :nc].copy(), M[nc:, nc:].copy()
            a_p, gamma_p = certified_rate(mode, Pc, W, M, rate)
            fulls.append(M)
        else:
            Pc = np.array(fz.Pc[i].value, dtype=float)
            W = np.array(fz.W[i].value, dtype=float)
            Pc, W = 0.5 * (Pc + Pc.T), 0.5 * (W + W.T)
            a_p, gamma_p = certified_rate(mode, Pc, W, rate=rate)
        for arr in (Pc, W):
            arr.setflags(write=False)
        Pcs.append(Pc)
        Ws.append(W)
        aps.append(a_p)
        gps.append(gamma_p)
    return BoundDesign(tuple(Pcs), tuple(Ws), tuple(aps), tuple(gps), best_a, tuple(fulls) if full else None)


def normalised_gain(gamma_p: float, M: Array) -> float:
    """gamma_p / lambda_min(M_p): the gain of V_p' <= -a_p V_p + gamma_p |d|^2 measured in |z|^2 <= V_p / lambda_min.

    Invariant under rescaling V_p (raw gamma_p is not: c V_p has gain c gamma_p), so it is the number that
    compares two designs; the asymptotic gain of the ISS estimate is sqrt(normalised gain / a_p)."""
    return float(gamma_p / np.linalg.eigvalsh(M).min())


def vertex_triples(mode: CascadeMode) -> list[tuple[Array, Array, Array]]:
    """The (A, B, F) vertex combinations of a mode (one triple for a linear mode; a sampled family's members' own,
    :meth:`certgen.model.core.CascadeMode.combinations`)."""
    if mode.joint is not None:
        return [(A, B, F) for A, B, F, _ in mode.joint]
    return list(itertools.product(mode.vertices("A"), mode.vertices("B"), mode.vertices("F")))


def certified_rate(mode: CascadeMode, Pc: Array, W: Array, M_full: Array | None = None,
                   rate: float | None = None, backoff: float = 1e-6) -> tuple[float, float]:
    """The exact decay rate of V = z'Mz along z' = [[A, B], [0, F]] z (d = 0), minimised over the
    vertices and backed off by a relative ``backoff`` (or ``rate`` when that is smaller), and the smallest gamma
    with V' <= -a V + gamma |d|^2 at that rate over all vertices (Schur complement). The gain grows without
    bound as the back-off goes to 0 (docs/derivations.md §8, "The ISS gain cap").

    Raises NumericalError when M is not positive definite or the rate is not positive."""
    nc, no = mode.A.shape[0], mode.F.shape[0]
    M = sla.block_diag(Pc, W) if M_full is None else M_full
    if float(np.linalg.eigvalsh(M).min()) <= 0:
        raise NumericalError("min-bound: a V_p matrix is not positive definite")
    Ss = []
    for A, B, F in vertex_triples(mode):
        Acal = np.block([[A, B], [np.zeros((no, nc)), F]])
        S = -(Acal.T @ M + M @ Acal)
        Ss.append(0.5 * (S + S.T))
    a = min(float(sla.eigh(S, M, eigvals_only=True).min()) for S in Ss) * (1 - backoff)
    if rate is not None:
        a = min(a, rate)
    if not a > 0:
        raise NumericalError("min-bound: certified rate is not positive")
    gamma = 0.0
    for S in Ss:
        N = -(S - a * M)  # the decrease form at rate a: negative definite at every vertex
        for G in mode.vertices("G"):
            if not np.any(G):
                continue
            Ecal = M @ np.vstack([np.zeros((nc, G.shape[1])), G])
            gamma = max(gamma, float(np.linalg.eigvalsh(Ecal.T @ np.linalg.solve(-N, Ecal)).max()))
    return a, gamma * (1 + 1e-9)
