"""Dwell-time brackets (minimum and average dwell time) for linear switched systems with jumps.

Systems are ``xi' = A_i xi`` between switches and ``xi+ = J_ij xi`` at a switch from mode ``i`` to mode
``j`` (identity when no jump is given). The module brackets the smallest certifiable dwell time from both
sides.

Upper bounds (certificates), every returned ``T`` re-verified in floating point:

* :func:`mdt_certificate`: the minimum dwell-time (MDT) condition of Geromel & Colaneri (2006);
* :func:`mdt_certificate_clock`: a clock-dependent condition with piecewise-linear ``P_i(s)``;
* :func:`mdt_refined`: the better of G&C and G&C on the lifted system (:func:`lift`), i.e. homogeneous
  polynomial Lyapunov functions.

Lower bounds (witnesses): periodic switching signals whose monodromy matrix has spectral radius ``> 1``
(:func:`mdt_lower_bound`, :func:`adt_lower_bound`); the bound is the signal's exact MDT or the exact
largest ``tau_a`` for which the signal satisfies ADT(``tau_a``, ``N0``) (:func:`signal_adt`);
:func:`check_signal` recomputes a witness independently.

Solver: cvxpy with Clarabel; any status other than ``optimal`` counts as infeasible.

Notes
-----
Every formula is derived in docs/dwell_time.md (sections cited as §D1-§D6), which also lists which
statements are proved and which are only verified numerically.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
from numpy.typing import ArrayLike, NDArray

Mat = NDArray[np.float64]
JumpSpec = Mapping[tuple[int, int], ArrayLike] | Sequence[Sequence[ArrayLike | None]] | None

#: Relative margin (with the normalisation P_i <= I) below which an SDP counts as infeasible.
SDP_EPS = 1e-7
#: A signal is destabilising when its monodromy spectral radius exceeds 1 + RHO_MARGIN.
RHO_MARGIN = 1e-9


# ---------------------------------------------------------------------------------------------------------
# input handling
# ---------------------------------------------------------------------------------------------------------


def _as_systems(As: Sequence[ArrayLike], Js: JumpSpec) -> tuple[list[Mat], dict[tuple[int, int], Mat]]:
    """Validate the modes and return the jump map for every ordered pair ``i != j``.

    ``Js`` is ``None`` (all identity), a mapping ``(i, j) -> J_ij`` (missing pairs are identity) or a
    nested sequence ``Js[i][j]`` (``None`` entries are identity).
    """
    mats = [np.array(A, dtype=float) for A in As]
    if len(mats) < 2:
        raise ValueError("need at least two modes")
    n = mats[0].shape[0]
    for A in mats:
        if A.shape != (n, n):
            raise ValueError("all A_i must be square of the same size")
    jumps: dict[tuple[int, int], Mat] = {}
    for i, j in itertools.permutations(range(len(mats)), 2):
        J: ArrayLike | None = None
        if isinstance(Js, Mapping):
            J = Js.get((i, j))
        elif Js is not None:
            J = Js[i][j]
        Jm = np.eye(n) if J is None else np.array(J, dtype=float)
        if Jm.shape != (n, n):
            raise ValueError(f"J_{i}{j} must be {n}x{n}")
        jumps[(i, j)] = Jm
    return mats, jumps


def _sym(X: Mat) -> Mat:
    return 0.5 * (X + X.T)


def _lmax(X: Mat) -> float:
    """Largest eigenvalue of the symmetric part (floating point)."""
    return float(np.linalg.eigvalsh(_sym(X))[-1])


def _lmin(X: Mat) -> float:
    return float(np.linalg.eigvalsh(_sym(X))[0])


# ---------------------------------------------------------------------------------------------------------
# certificates (upper bounds)
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MdtCertificate:
    """A verified minimum dwell-time certificate.

    Attributes
    ----------
    T:
        Certified MDT: every signal with all dwells ``>= T`` is GUES.  ``math.inf`` when nothing was
        certified (``status != "verified"``).
    P:
        ``P[i]`` is a tuple of the vertex matrices of mode ``i``: one matrix for Geromel-Colaneri, ``K + 1``
        matrices ``P_i(s_0), ..., P_i(s_K)`` for the clock-dependent condition.
    infeasible_T:
        Largest ``T`` at which the SDP (for this method and its parameters) was found infeasible, the
        other end of the bisection bracket.
    width:
        ``T - infeasible_T``.
    n_solves:
        Number of SDP solves.
    status:
        ``"verified"`` or a reason why nothing was certified.
    method:
        ``"gc"`` or ``"clock(K=..., lyap=...)"``.
    margin:
        Smallest verified eigenvalue margin of the returned certificate (relative to ``P_i <= I``).
    seconds:
        Wall time.
    """

    T: float
    P: tuple[tuple[Mat, ...], ...]
    infeasible_T: float
    width: float
    n_solves: int
    status: str
    method: str
    margin: float = 0.0
    seconds: float = 0.0


@dataclass
class _Counter:
    n: int = 0


def _cvxpy() -> Any:
    """cvxpy, imported on first use (heavy) and typed ``Any`` (its atoms are not visible to mypy)."""
    import cvxpy

    return cvxpy


def _solve(prob: Any, counter: _Counter) -> bool:
    """Solve with Clarabel at its default tolerances; anything but status ``optimal`` (including inaccurate)
    counts as infeasible."""
    from certgen.design.min_bound import CLARABEL_DEFAULTS, solve_status

    counter.n += 1
    return solve_status(prob, CLARABEL_DEFAULTS) == "optimal"


def _bisect(
    check: Callable[[float], tuple[tuple[Mat, ...], ...] | None],
    counter: _Counter,
    *,
    tol: float,
    t_start: float,
    t_max: float,
    try_zero: bool = True,
) -> tuple[float, float, tuple[tuple[Mat, ...], ...] | None, str]:
    """Bisection on ``T`` for a verified-feasibility oracle ``check``.

    Returns ``(T_feasible, T_infeasible, P, status)``; ``T_feasible`` is always a point at which ``check``
    returned (verified) matrices, or ``inf``.  The stopping rule is ``hi - lo <= tol * hi``.
    """
    sol0 = check(0.0) if try_zero else None
    if sol0 is not None:  # a common Lyapunov function (with jumps): arbitrary switching is fine
        return 0.0, 0.0, sol0, "verified"
    lo, hi = 0.0, t_start
    sol = check(hi)
    while sol is None:
        lo, hi = hi, 2.0 * hi
        if hi > t_max:
            return math.inf, lo, None, f"infeasible up to T = {lo:g}"
        sol = check(hi)
    best = sol
    # Shrink downwards when the start was already feasible, so the bracket is tight from both sides.
    while lo == 0.0 and hi > 1e-6:
        s = check(hi / 2.0)
        if s is None:
            lo = hi / 2.0
            break
        hi, best = hi / 2.0, s
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        s = check(mid)
        if s is None:
            lo = mid
        else:
            hi, best = mid, s
    return hi, lo, best, "verified"


def _transfer(As: list[Mat], jumps: dict[tuple[int, int], Mat], i: int, j: int, T: float,
              alpha: Sequence[float]) -> Mat:
    """State map from the waiting point of mode i to that of mode j (§D2): flow (1-alpha_i)T, jump, flow alpha_j T."""
    out = sla.expm(As[j] * (alpha[j] * T)) @ jumps[(i, j)] @ sla.expm(As[i] * ((1.0 - alpha[i]) * T))
    return np.asarray(out, dtype=np.float64)


def _gc_verify(
    As: list[Mat], jumps: dict[tuple[int, int], Mat], P: list[Mat], T: float, alpha: Sequence[float]
) -> float:
    """Smallest margin of the (shifted) Geromel-Colaneri inequalities, in floating point (scipy expm)."""
    m = math.inf
    for i, A in enumerate(As):
        m = min(m, _lmin(P[i]), -_lmax(A.T @ P[i] + P[i] @ A))
        for j in range(len(As)):
            if j != i:
                M = _transfer(As, jumps, i, j, T, alpha)
                m = min(m, -_lmax(M.T @ P[j] @ M - P[i]))
    return m


def mdt_certificate(
    As: Sequence[ArrayLike],
    Js: JumpSpec = None,
    *,
    tol: float = 1e-4,
    eps: float = SDP_EPS,
    t_start: float = 1.0,
    t_max: float = 1e3,
    shift: Sequence[float] | None = None,
) -> MdtCertificate:
    """Geromel & Colaneri (2006) minimum dwell time by bisection on ``T`` (§D1).

    Finds ``P_i`` with ``tI <= P_i <= I``, ``A_i'P_i + P_iA_i <= -tI`` and
    ``expm(A_i'T) J_ij' P_j J_ij expm(A_iT) - P_i <= -tI`` for all ``i != j``, maximising ``t``; ``T`` is
    feasible when the solver reports ``optimal`` with ``t >= eps`` and the inequalities re-checked in
    floating point (scipy ``expm`` at that ``T``) hold strictly.

    Parameters
    ----------
    As, Js:
        Mode matrices and jumps (see module docstring).
    tol:
        Relative bracket width at which bisection stops.
    eps:
        Smallest accepted relative margin ``t``.
    t_start, t_max:
        First ``T`` tried; give up above ``t_max``.
    shift:
        Optional fraction ``alpha_i`` in [0, 1] per mode: the inequalities are written at the point
        ``alpha_i T`` into the dwell of mode ``i`` (§D2); ``None`` is the plain G&C condition.

    Returns
    -------
    MdtCertificate
        ``T`` is the verified (feasible) end of the final bracket.
    """
    t0 = time.perf_counter()
    mats, jumps = _as_systems(As, Js)
    n, M = mats[0].shape[0], len(mats)
    alpha = [0.0] * M if shift is None else [float(a) for a in shift]
    if len(alpha) != M or any(not 0.0 <= a <= 1.0 for a in alpha):
        raise ValueError("shift must hold one fraction in [0, 1] per mode")
    cp = _cvxpy()
    Ps = [cp.Variable((n, n), symmetric=True) for _ in range(M)]
    t = cp.Variable()
    eye = np.eye(n)
    # The products M'PM with M = J expm(A T) are written as kron parameters acting on vec(P), so the
    # problem is DPP and cvxpy compiles it only once for the whole bisection.
    pars: dict[tuple[int, int], Any] = {}
    cons: list[Any] = []
    for i in range(M):
        cons += [Ps[i] >> t * eye, Ps[i] << eye, mats[i].T @ Ps[i] + Ps[i] @ mats[i] << -t * eye]
        for j in range(M):
            if j != i:
                K = cp.Parameter((n * n, n * n))
                pars[(i, j)] = K
                X = cp.reshape(K @ cp.vec(Ps[j], order="F"), (n, n), order="F")
                cons.append(0.5 * (X + X.T) - Ps[i] << -t * eye)
    prob = cp.Problem(cp.Maximize(t), cons + [t <= 1.0])
    counter = _Counter()

    def check(T: float) -> tuple[tuple[Mat, ...], ...] | None:
        for (i, j), K in pars.items():
            Mij = _transfer(mats, jumps, i, j, T, alpha)
            K.value = np.kron(Mij.T, Mij.T)
        if not _solve(prob, counter) or t.value is None or float(t.value) < eps:
            return None
        P = [_sym(np.asarray(p.value, dtype=float)) for p in Ps]
        if _gc_verify(mats, jumps, P, T, alpha) <= 0.0:
            return None
        return tuple((p,) for p in P)

    T, lo, P, status = _bisect(check, counter, tol=tol, t_start=t_start, t_max=t_max)
    margin = _gc_verify(mats, jumps, [p[0] for p in P], T, alpha) if P is not None else 0.0
    method = "gc" if not any(alpha) else f"gc(shift={','.join(f'{a:.3g}' for a in alpha)})"
    return MdtCertificate(
        T=T, P=P if P is not None else (), infeasible_T=lo, width=T - lo, n_solves=counter.n,
        status=status, method=method, margin=margin, seconds=time.perf_counter() - t0,
    )


LyapAt = Literal["start", "end"]


def _clock_verify(
    As: list[Mat],
    jumps: dict[tuple[int, int], Mat],
    P: list[list[Mat]],
    T: float,
    lyap: Sequence[int],
) -> float:
    """Smallest margin of the clock-dependent inequalities (§D2) in floating point."""
    K = len(P[0]) - 1
    h = T / K
    m = math.inf
    for i, A in enumerate(As):
        Pi = P[i]
        m = min(m, min(_lmin(p) for p in Pi))
        m = min(m, -_lmax(A.T @ Pi[lyap[i]] + Pi[lyap[i]] @ A))
        if h > 0.0:
            for k in range(K):
                D = (Pi[k + 1] - Pi[k]) / h
                for p in (Pi[k], Pi[k + 1]):
                    m = min(m, -_lmax(D + A.T @ p + p @ A))
        else:
            raise ValueError("the clock-dependent condition needs T > 0")
        for j in range(len(As)):
            if j != i:
                Jm = jumps[(i, j)]
                m = min(m, -_lmax(Jm.T @ P[j][0] @ Jm - Pi[K]))
    return m


def mdt_certificate_clock(
    As: Sequence[ArrayLike],
    Js: JumpSpec = None,
    *,
    segments: int = 8,
    lyap: Sequence[LyapAt] | LyapAt = "end",
    tol: float = 1e-4,
    eps: float = SDP_EPS,
    t_start: float = 1.0,
    t_max: float = 1e3,
) -> MdtCertificate:
    """Clock-dependent MDT condition with ``P_i(s)`` piecewise linear on ``[0, T]`` (§D2).

    Variables: vertices ``P_i^k = P_i(kT/K)``, ``k = 0..K``.  Conditions (all ``<= -tI`` with ``t``
    maximised and ``tI <= P_i^k <= I``):

    * flow on segment ``k`` at both ends: ``(P_i^{k+1}-P_i^k)/h + A_i'P + PA_i`` for ``P`` in
      ``{P_i^k, P_i^{k+1}}``, ``h = T/K`` (multiplied by ``h`` so that ``T`` enters affinely);
    * jump: ``J_ij' P_j^0 J_ij - P_i^K``;
    * waiting: ``A_i'P_i^* + P_i^*A_i`` at ``P_i^* = P_i^K`` (``lyap="end"``, dwell beyond ``T`` at the end
      of the clock) or ``P_i^* = P_i^0`` (``"start"``, the extra dwell inserted before the clock runs).

    Feasibility is not guaranteed monotone in ``T`` for fixed ``K`` (the grid scales with ``T``); the
    bisection still only returns verified points.

    Parameters
    ----------
    segments:
        ``K``.
    lyap:
        Per-mode (or common) choice of the waiting vertex.
    Other parameters as in :func:`mdt_certificate`.
    """
    t0 = time.perf_counter()
    mats, jumps = _as_systems(As, Js)
    n, M, K = mats[0].shape[0], len(mats), int(segments)
    if K < 1:
        raise ValueError("segments must be >= 1")
    choice = [lyap] * M if isinstance(lyap, str) else list(lyap)
    if len(choice) != M or any(c not in ("start", "end") for c in choice):
        raise ValueError("lyap must be 'start', 'end' or one of them per mode")
    lyap_idx = [0 if c == "start" else K for c in choice]
    cp = _cvxpy()
    eye = np.eye(n)
    P = [[cp.Variable((n, n), symmetric=True) for _ in range(K + 1)] for _ in range(M)]
    t = cp.Variable()
    h = cp.Parameter(nonneg=True)
    cons: list[Any] = [t <= 1.0]
    for i, A in enumerate(mats):
        for p in P[i]:
            cons += [p >> t * eye, p << eye]
        q = P[i][lyap_idx[i]]
        cons.append(A.T @ q + q @ A << -t * eye)
        for k in range(K):
            dP = P[i][k + 1] - P[i][k]
            for p in (P[i][k], P[i][k + 1]):
                # h * (flow LMI): T enters affinely through the parameter h = T/K (DPP).
                cons.append(dP + h * (A.T @ p + p @ A) + h * t * eye << 0)
        for j in range(M):
            if j != i:
                Jm = jumps[(i, j)]
                cons.append(Jm.T @ P[j][0] @ Jm - P[i][K] << -t * eye)
    prob = cp.Problem(cp.Maximize(t), cons)
    counter = _Counter()

    def check(T: float) -> tuple[tuple[Mat, ...], ...] | None:
        h.value = T / K
        if not _solve(prob, counter) or t.value is None or float(t.value) < eps:
            return None
        vals = [[_sym(np.asarray(p.value, dtype=float)) for p in Pi] for Pi in P]
        if _clock_verify(mats, jumps, vals, T, lyap_idx) <= 0.0:
            return None
        return tuple(tuple(v) for v in vals)

    T, lo, sol, status = _bisect(check, counter, tol=tol, t_start=t_start, t_max=t_max, try_zero=False)
    margin = (
        _clock_verify(mats, jumps, [list(s) for s in sol], T, lyap_idx) if sol is not None else 0.0
    )
    return MdtCertificate(
        T=T, P=sol if sol is not None else (), infeasible_T=lo, width=T - lo, n_solves=counter.n,
        status=status, method=f"clock(K={K}, lyap={','.join(choice)})", margin=margin,
        seconds=time.perf_counter() - t0,
    )


# ---------------------------------------------------------------------------------------------------------
# homogeneous-polynomial lifting (§D3)
# ---------------------------------------------------------------------------------------------------------


def _kron_power(M: Mat, d: int) -> Mat:
    out: Mat = np.ones((1, 1))
    for _ in range(d):
        out = np.asarray(np.kron(out, M), dtype=np.float64)
    return out


def sym_basis(n: int, d: int) -> Mat:
    """Orthonormal basis (columns) of the symmetric tensors in ``(R^n)^{⊗d}``.

    One column per multiset of indices (a monomial): the normalised sum of the unit tensors of all its
    orderings.  ``x^{⊗d}`` lies in this subspace, and it is invariant under ``M^{⊗d}`` and under the
    Kronecker sum of ``A``, which is why the lifted system can be restricted to it.
    """
    cols = []
    for combo in itertools.combinations_with_replacement(range(n), d):
        v = np.zeros(n**d)
        for perm in set(itertools.permutations(combo)):
            idx = 0
            for p in perm:
                idx = idx * n + p
            v[idx] = 1.0
        cols.append(v / np.linalg.norm(v))
    return np.array(cols).T


def lift(As: Sequence[ArrayLike], Js: JumpSpec = None, degree: int = 2) -> tuple[list[Mat], dict[tuple[int, int], Mat]]:
    """Lift ``(A_i, J_ij)`` to the symmetric ``degree``-th tensor power (§D3).

    With ``U = sym_basis(n, d)`` and ``z = U' x^{⊗d}``: ``z' = A_d z`` with
    ``A_d = U' (sum_k I⊗..⊗A⊗..⊗I) U`` and ``z+ = U' J^{⊗d} U z``, and ``expm(A_d t) = U' expm(A t)^{⊗d} U``.
    A quadratic certificate ``z'P_i z`` of the lifted system is a homogeneous polynomial Lyapunov function of
    degree ``2d`` of the original one.

    Returns
    -------
    (lifted As, lifted jumps):
        Lifted jumps keyed by ``(i, j)``; pass them to the certificate functions as ``Js``.
    """
    mats, jumps = _as_systems(As, Js)
    n, d = mats[0].shape[0], int(degree)
    if d < 1:
        raise ValueError("degree must be >= 1")
    if d == 1:
        return mats, jumps
    U = sym_basis(n, d)
    return [_lift_flow(A, U, d) for A in mats], {key: U.T @ _kron_power(J, d) @ U for key, J in jumps.items()}


def _lift_flow(A: Mat, U: Mat, d: int) -> Mat:
    """``U' (sum_k I⊗..⊗A⊗..⊗I) U``: the flow of ``z = U' x^{⊗d}`` (:func:`lift`)."""
    n = A.shape[0]
    eye = np.eye(n)
    S = np.zeros((n**d, n**d))
    for k in range(d):
        S += np.kron(np.kron(_kron_power(eye, k), A), _kron_power(eye, d - 1 - k))
    return np.asarray(U.T @ S @ U, dtype=np.float64)


def lift_vertices(vertices: Sequence[Sequence[ArrayLike]], jumps: Mapping[tuple[int, int], ArrayLike],
                  degree: int) -> tuple[list[list[Mat]], dict[tuple[int, int], Mat]]:
    """Every vertex matrix and jump lifted to the ``degree``-th symmetric power (as :func:`lift`).

    The lift is linear in ``A``, so the lifted vertices span the lift of the convex hull: a quadratic form in
    ``z`` that decreases at every lifted vertex decreases along every matrix of the hull, and along
    ``x' = A(t) x`` with ``A(t)`` in it (§D8). A jump that is exactly the identity stays exactly the identity
    (the rounding of ``U'U`` would otherwise make it a jump to check).
    """
    d = int(degree)
    mats = [[np.asarray(A, dtype=float) for A in vs] for vs in vertices]
    n = mats[0][0].shape[0]
    if d == 1:
        return mats, {k: np.asarray(J, dtype=float) for k, J in jumps.items()}
    U = sym_basis(n, d)
    m = U.shape[1]
    lj = {k: (np.eye(m) if np.array_equal(np.asarray(J, dtype=float), np.eye(n))
              else np.asarray(U.T @ _kron_power(np.asarray(J, dtype=float), d) @ U, dtype=np.float64))
          for k, J in jumps.items()}
    return [[_lift_flow(A, U, d) for A in vs] for vs in mats], lj


def mdt_refined(
    As: Sequence[ArrayLike], Js: JumpSpec = None, *, degree: int = 4, tol: float = 1e-4,
    t_start: float = 1.0, t_max: float = 1e3,
) -> MdtCertificate:
    """The better of G&C and G&C on the degree-``degree`` lifted system (homogeneous polynomial V_i, §D3).

    In exact arithmetic the lifted condition is feasible whenever G&C is (``(x'P_ix)^d`` belongs to the
    lifted class, §D3), but its SDP is worse conditioned (margins shrink roughly like the G&C margin to the
    power ``d``), so both are solved and the smaller verified ``T`` is returned; ``n_solves`` and
    ``seconds`` add up both runs.
    """
    base = mdt_certificate(As, Js, tol=tol, t_start=t_start, t_max=t_max)
    LA, LJ = lift(As, Js, degree)
    c = mdt_certificate(LA, LJ, tol=tol, t_start=t_start, t_max=t_max)
    win = c if c.T < base.T else base
    return MdtCertificate(
        T=win.T, P=win.P, infeasible_T=win.infeasible_T, width=win.width, n_solves=base.n_solves + c.n_solves,
        status=win.status, method=f"gc-lifted(degree={degree})" if win is c else "gc",
        margin=win.margin, seconds=base.seconds + c.seconds,
    )


@dataclass(frozen=True)
class AdtCertificate:
    """A verified N0-uniform average dwell-time certificate of the unforced switched system (§D7).

    Attributes
    ----------
    T:
        ``ln(mu) / a`` (0 when ``mu <= 1``); every signal with average dwell time ``> T``, for every N0, is
        GUES. ``math.inf`` when nothing was certified.
    a, mu:
        The verified rate (``V_i' <= -a V_i`` in every mode) and jump gain (``V_j(J_ij x) <= mu V_i(x)``).
    P:
        ``P[i]``: the matrix of ``V_i(z) = z'P_i z`` on the degree-``degree`` lift ``z = U'x^{(x)degree}``.
    degree, n_solves, status, seconds:
        The lift, SDP solves, ``"verified"`` or why not, wall time.
    """

    T: float
    a: float
    mu: float
    P: tuple[Mat, ...]
    degree: int
    n_solves: int
    status: str
    seconds: float = 0.0


def adt_verify(mats: Sequence[Mat], jumps: Mapping[tuple[int, int], Mat], P: Sequence[Mat]) -> tuple[float, float]:
    """The exact rate and jump gain of given ``P_i`` (generalised eigenvalues, floating point):
    ``a = min_i lambda_min(-(A_i'P_i + P_iA_i), P_i)``, ``mu = max_{i != j} lambda_max(J_ij'P_jJ_ij, P_i)``."""
    a = min(float(sla.eigh(_sym(-(A.T @ Pi + Pi @ A)), _sym(Pi), eigvals_only=True).min())
            for A, Pi in zip(mats, P, strict=True))
    mu = max(float(sla.eigh(_sym(J.T @ P[j] @ J), _sym(P[i]), eigvals_only=True).max())
             for (i, j), J in jumps.items())
    return a, mu


def adt_certificate(As: Sequence[ArrayLike], Js: JumpSpec = None, *, degree: int = 1) -> AdtCertificate:
    """Hespanha & Morse's ADT bound ``ln(mu)/a`` with quadratic ``V_i`` on the degree-``degree`` lift (§D7).

    For fixed ``(a, mu)`` the conditions ``I <= P_i <= 1e8 I``, ``A_i'P_i + P_iA_i + (1 + 1e-4) a P_i <= 0`` and
    ``J_ij'P_jJ_ij <= mu P_i`` are an LMI; ``mu`` is bisected and ``a`` golden-sectioned
    (:func:`certgen.design.min_bound.minimise_bound`, an inaccurate solve counting as infeasible). The final
    ``P_i`` are verified by :func:`adt_verify`, and ``T`` is computed from the verified numbers only.
    """
    from certgen.design.min_bound import minimise_bound
    from certgen.errors import NumericalError

    t0 = time.perf_counter()
    mats, jumps = lift(As, Js, degree)
    n = mats[0].shape[0]
    a_max = 2 * min(-float(np.max(np.linalg.eigvals(A).real)) for A in mats)
    if not a_max > 0:
        return AdtCertificate(math.inf, 0.0, math.inf, (), degree, 0, "a mode is not Hurwitz")
    cp = _cvxpy()
    a_par, mu_par = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
    Ps = [cp.Variable((n, n), symmetric=True) for _ in mats]
    eye = np.eye(n)
    cons: list[Any] = []
    for A, P in zip(mats, Ps, strict=True):
        dec = A.T @ P + P @ A + (1 + 1e-4) * a_par * P
        cons += [P >> eye, P << 1e8 * eye, 0.5 * (dec + dec.T) << 0]
    for (i, j), J in jumps.items():
        big = mu_par * Ps[i] - J.T @ Ps[j] @ J
        cons.append(0.5 * (big + big.T) >> 0)
    prob = cp.Problem(cp.Minimize(0), cons)
    counter = _Counter()

    def feasible(a: float, mu: float) -> bool:
        a_par.value, mu_par.value = a, mu
        return _solve(prob, counter)

    try:
        minimise_bound(feasible, 0.02 * a_max, 0.98 * a_max, 1e8, "ADT", golden_steps=7, bisect_steps=11)
    except NumericalError as exc:
        return AdtCertificate(math.inf, 0.0, math.inf, (), degree, counter.n, str(exc),
                              time.perf_counter() - t0)
    P = tuple(_sym(np.asarray(p.value, dtype=float)) for p in Ps)
    if min(_lmin(p) for p in P) <= 0:
        return AdtCertificate(math.inf, 0.0, math.inf, (), degree, counter.n, "a P_i is not positive definite",
                              time.perf_counter() - t0)
    a, mu = adt_verify(mats, jumps, P)
    if not a > 0:
        return AdtCertificate(math.inf, 0.0, math.inf, (), degree, counter.n, "verified rate is not positive",
                              time.perf_counter() - t0)
    T = math.log(mu) / a if mu > 1 else 0.0
    return AdtCertificate(T, a, mu, P, degree, counter.n, "verified", time.perf_counter() - t0)


#: the LMI's margin on a jump that is not the identity: J'PJ <= (1 - COMMON_JUMP_MARGIN) P, so that the verified
#: gain stays below 1 through the solver's tolerance (an identity jump keeps V = z'Pz exactly, with no margin)
COMMON_JUMP_MARGIN = 1e-6
RATE_BACKOFF = 1e-9  # relative, on the verified common rate
COMMON_STEPS = 10  # bisection steps on the common rate over (0, the slowest vertex's rate]


@dataclass(frozen=True)
class CommonCertificate:
    """One quadratic Lyapunov function for every mode (and every vertex of an inclusion) of the unforced system
    (§D8): ``V(z) = z'Pz`` decreases at rate ``a`` along every mode and does not grow at any switch, so every
    switching signal is GUES: the MDT and the ADT bound are 0, for every N0, and no destabilising signal exists.

    Attributes
    ----------
    a:
        The verified rate, ``min lambda_min(-(A'P + PA), P)`` over every mode and vertex, times ``1 - RATE_BACKOFF``.
    mu:
        The verified largest ``lambda_max(J'PJ, P)`` over the jumps that are not exactly the identity (an identity
        jump gives exactly 1); 1 when every jump is the identity. Always ``<= 1``.
    P:
        The common matrix, on the lifted coordinates ``z = U' x^{⊗degree}`` (:func:`lift`) when ``degree > 1``.
    n_solves:
        SDP solves.
    degree:
        The lift: ``V = z'Pz`` is a homogeneous polynomial of degree ``2 degree`` in the block's state (1: a
        quadratic form); ``a`` is then the rate of that polynomial, ``2 degree`` times the rate of ``|x|``'s
        bound.
    """

    a: float
    mu: float
    P: Mat
    n_solves: int
    degree: int = 1


def common_verify(vertices: Sequence[Sequence[Mat]], jumps: Mapping[tuple[int, int], Mat],
                  P: Mat) -> tuple[float, float]:
    """The rate and jump gain of ``V = z'Pz`` (floating point, as :func:`adt_verify`): ``vertices[i]`` are mode
    i's matrices (one for a linear mode); a jump that is exactly the identity is skipped (it keeps V exactly)."""
    Ps = _sym(np.asarray(P, dtype=float))
    a = min(float(sla.eigh(_sym(-(A.T @ Ps + Ps @ A)), Ps, eigvals_only=True).min())
            for vs in vertices for A in vs)
    n = Ps.shape[0]
    gains = [float(sla.eigh(_sym(J.T @ Ps @ J), Ps, eigvals_only=True).max())
             for J in jumps.values() if not np.array_equal(J, np.eye(n))]
    return a, max(gains, default=1.0)


def common_certificate(vertices: Sequence[Sequence[ArrayLike]],
                       jumps: Mapping[tuple[int, int], ArrayLike] | None = None,
                       degree: int = 1) -> CommonCertificate | None:
    """A common quadratic Lyapunov function of the modes (§D8), or None when the LMI finds none.

    The LMI: ``I <= P <= 1e8 I``, ``A'P + PA + a P <= 0`` at every mode's every vertex and
    ``J'PJ <= (1 - COMMON_JUMP_MARGIN) P`` at every jump that is not the identity, for fixed ``a``; ``a`` is
    bisected over (0, the slowest vertex's rate] (only status ``optimal`` counts). The result is verified by
    :func:`common_verify` (rate > 0, gain <= 1) before it is returned. With ``degree > 1`` the LMI is posed on
    the lifted vertices and jumps (:func:`lift_vertices`): ``V`` is then a homogeneous polynomial of degree
    ``2 degree`` (§D8, the lifted form).
    """
    mats, jm = lift_vertices(vertices, jumps or {}, degree)
    n = mats[0][0].shape[0]
    a_max = 2 * min(-float(np.max(np.linalg.eigvals(A).real)) for vs in mats for A in vs)
    if not a_max > 0:
        return None
    cp = _cvxpy()
    a_par = cp.Parameter(nonneg=True)
    P = cp.Variable((n, n), symmetric=True)
    eye = np.eye(n)
    cons: list[Any] = [P >> eye, P << 1e8 * eye]
    for vs in mats:
        for A in vs:
            dec = A.T @ P + P @ A + a_par * P
            cons.append(0.5 * (dec + dec.T) << 0)
    for J in jm.values():
        if not np.array_equal(J, eye):
            big = (1 - COMMON_JUMP_MARGIN) * P - J.T @ P @ J
            cons.append(0.5 * (big + big.T) >> 0)
    prob = cp.Problem(cp.Minimize(0), cons)
    counter = _Counter()
    # feasibility is monotone in a (a smaller rate is easier): one solve at the bisection's smallest rate
    # decides whether there is anything to bisect, so a system without a common V costs one SDP
    a_par.value = a_max * 2.0 ** -COMMON_STEPS
    if not _solve(prob, counter):
        return None
    lo, hi, best = a_par.value, a_max, _sym(np.asarray(P.value, dtype=float))
    for _ in range(COMMON_STEPS):
        mid = 0.5 * (lo + hi)
        a_par.value = mid
        if _solve(prob, counter):
            lo, best = mid, _sym(np.asarray(P.value, dtype=float))
        else:
            hi = mid
    if _lmin(best) <= 0:
        return None
    a, mu = common_verify(mats, jm, best)
    if not (a > 0 and mu <= 1.0):
        return None
    # the rate is an active constraint at the worst vertex, so its float can land above the true one by a rounding
    # hair (2.0000000000000004 for e' = -e): backed off as the other verified rates are
    return CommonCertificate(a * (1 - RATE_BACKOFF), mu, best, counter.n, int(degree))


VertexBlock = tuple[list[list[Mat]], dict[tuple[int, int], Mat], tuple[int, int]]


def _stacked_vertices(model: Any) -> tuple[list[list[Mat]], dict[tuple[int, int], Mat]]:
    """Every mode's stacked unforced matrices [[A, B], [0, F]] over the products of its vertex sets, and the jump
    maps keyed by mode indices."""
    nc, no = model.n_c, model.n_o
    names = [m.name for m in model.modes]
    stacked = [[np.block([[A, B], [np.zeros((no, nc)), F]]) for A in m.vertices("A") for B in m.vertices("B")
                for F in m.vertices("F")] for m in model.modes]
    Js = {(names.index(p), names.index(q)): np.asarray(j.J, dtype=float) for (p, q), j in model.jumps.items()}
    return stacked, Js


def regional_inclusion(model: Any) -> bool:
    """A declared region and a mode given by an inclusion (enclosure, parameter box): the inclusion then bounds the
    dynamics on the region only, so a claim from its vertices is regional. Linear modes are global whatever the
    region."""
    return model.region is not None and any(m.nonlinear or m.exprs is not None for m in model.modes)


def vertex_blocks(model: Any) -> list[VertexBlock] | None:
    """The diagonal blocks of the unforced cascade with every mode's vertex matrices (one per linear mode; the
    products of the A, B, F vertex sets of an inclusion: a nonlinear mode's enclosure, a parameter box), split as
    :func:`cascade_blocks` splits but only when every jump is block diagonal (for a claim under every switching
    signal); None for one mode or a :func:`regional_inclusion` (then :func:`region_block`)."""
    if len(model.modes) < 2 or regional_inclusion(model):
        return None
    nc, no = model.n_c, model.n_o
    stacked, Js = _stacked_vertices(model)
    n = nc + no
    # under every switching signal the split needs block-diagonal jumps: a jump that feeds e into x (J_xe != 0)
    # adds J_xe e at each of arbitrarily many switches (x+ = x + e grows without bound as switches pile up in a
    # second, as a review showed), which §D6's count of switches per window bounds only for a dwell-time class
    if nc == n or any(np.any(J[nc:, :nc]) or np.any(J[:nc, nc:]) for J in Js.values()):
        return [(stacked, Js, (0, n))]
    xs = [[np.asarray(A, dtype=float) for A in m.vertices("A")] for m in model.modes]
    es = [[np.asarray(F, dtype=float) for F in m.vertices("F")] for m in model.modes]
    return [(xs, {k: J[:nc, :nc] for k, J in Js.items()}, (0, nc)),
            (es, {k: J[nc:, nc:] for k, J in Js.items()}, (nc, n))]


def region_block(model: Any) -> VertexBlock | None:
    """The stacked unforced cascade of a spec with a declared region, every vertex of every mode's enclosure over
    the region (one block: the triangular split's argument would need the x block's invariance too); None for one
    mode or when the claim need not be regional (:func:`regional_inclusion`)."""
    if len(model.modes) < 2 or not regional_inclusion(model):
        return None
    stacked, Js = _stacked_vertices(model)
    return (stacked, Js, (0, model.n_c + model.n_o))


def _exponents(n: int, d: int) -> list[tuple[int, ...]]:
    """The exponents of the degree-d monomials in n variables, in :func:`sym_basis`'s column order."""
    out = []
    for combo in itertools.combinations_with_replacement(range(n), d):
        e = [0] * n
        for i in combo:
            e[i] += 1
        out.append(tuple(e))
    return out


def _monomial_flow(A: Any, exps: Sequence[tuple[int, ...]]) -> Any:
    """The exact matrix of d/dt m(x) along x' = Ax, m the monomials ``exps`` (rational A): d/dt x^c is
    sum_i sum_j c_i A_ij x^(c - e_i + e_j), again of degree d."""
    from fractions import Fraction

    index = {e: k for k, e in enumerate(exps)}
    n, m = len(A), len(exps)
    out = [[Fraction(0)] * m for _ in range(m)]
    for row, c in enumerate(exps):
        for i in range(n):
            if c[i] == 0:
                continue
            for j in range(n):
                if A[i][j] != 0:
                    e = list(c)
                    e[i] -= 1
                    e[j] += 1
                    out[row][index[tuple(e)]] += c[i] * A[i][j]
    return out


def _monomial_jump(J: Any, exps: Sequence[tuple[int, ...]]) -> Any:
    """The exact matrix of m(Jx) in terms of m(x): each x^c at Jx is prod_i (J_i x)^(c_i), expanded."""
    from fractions import Fraction

    index = {e: k for k, e in enumerate(exps)}
    n = len(J)
    out = [[Fraction(0)] * len(exps) for _ in exps]
    for row, c in enumerate(exps):
        poly: dict[tuple[int, ...], Fraction] = {(0,) * n: Fraction(1)}
        for i in range(n):
            for _ in range(c[i]):
                nxt: dict[tuple[int, ...], Fraction] = {}
                for e, v in poly.items():
                    for j in range(n):
                        if J[i][j] != 0:
                            f = list(e)
                            f[j] += 1
                            nxt[tuple(f)] = nxt.get(tuple(f), Fraction(0)) + v * J[i][j]
                poly = nxt
        for e, v in poly.items():
            out[row][index[e]] += v
    return out


#: the rate proved exactly is the stored one times this: the rate is an active constraint of the LMI (its worst
#: vertex sits on it to rounding), so the exact test needs room below it
COMMON_PROOF_BACKOFF = 1e-3


def common_proof(vertices: Sequence[Sequence[ArrayLike]], jumps: Mapping[tuple[int, int], ArrayLike], P: ArrayLike,
                 degree: int, rate: float) -> tuple[bool, str]:
    """Prove in rational arithmetic that a common Lyapunov function of the modes exists (§D8, verify's proof).

    On the raw monomials m(x) of degree ``degree`` (z = D m with D the square roots of the multinomial
    counts, so V = z'Pz = m'(DPD)m), Q = DPD is rounded to 15 digits and made exactly symmetric; then, with the
    vertices and jumps as the rationals their floats denote and the exact monomial flow and jump maps,
    Q > 0, -(A_m'Q + QA_m) - a Q >= 0 at every vertex for a = rate (1 - COMMON_PROOF_BACKOFF), and Q - J_m'QJ_m >= 0
    at every jump that is not exactly the identity, by exact LDL^T. A pass proves that V_Q(x) = m(x)'Qm(x)
    decreases at rate a along every mode and vertex and does not grow at any switch (a proof for the rounded
    data, as certgen.numeric.exact says); a fail only means the proof did not go through. Returns the verdict
    and a one-line account.
    """
    from fractions import Fraction

    from certgen.numeric import exact as X

    Pm = np.asarray(P, dtype=float)
    first = np.asarray(vertices[0][0], dtype=float)
    n, d = first.shape[0], int(degree)
    exps = _exponents(n, d)
    if Pm.shape != (len(exps), len(exps)):
        return False, f"P is {Pm.shape}, the degree-{d} monomials of {n} states are {len(exps)}"
    if len(exps) > X.MAX_DIM:
        return False, f"{len(exps)} monomials: above the exact test's size"
    scale = np.sqrt([math.factorial(d) / math.prod(math.factorial(k) for k in e) for e in exps])
    Q = X.sym_round(scale[:, None] * (0.5 * (Pm + Pm.T)) * scale[None, :])
    if not X.pd(Q):
        return False, "Q = DPD is not positive definite in exact arithmetic"
    a = Fraction(rate) * (1 - Fraction(COMMON_PROOF_BACKOFF))
    if not a > 0:
        return False, f"rate {rate!r} is not positive"
    for k, vs in enumerate(vertices):
        for v, Av in enumerate(vs):
            Am = _monomial_flow(X.frac(np.asarray(Av, dtype=float)), exps)
            N = X.add(X.scale(Fraction(-1), X.lyapunov_form(Am, Q)), X.scale(-a, Q))
            if not X.psd(N):
                return False, f"the decrease at rate {float(a):.6g} is not proved at mode {k}, vertex {v}"
    eye = np.eye(n)
    checked = 0
    for key, J in jumps.items():
        Jm = np.asarray(J, dtype=float)
        if np.array_equal(Jm, eye):
            continue
        Jl = _monomial_jump(X.frac(Jm), exps)
        if not X.psd(X.add(Q, X.scale(Fraction(-1), X.mul(X.tr(Jl), X.mul(Q, Jl))))):
            return False, f"V not growing at the jump {key} is not proved"
        checked += 1
    n_v = sum(len(vs) for vs in vertices)
    on = "P itself" if d == 1 else f"Q on the {len(exps)} monomials of degree {d}"
    return True, (f"exact LDL^T of {on}: positive definite, decreasing at rate {float(a):.6g} at all {n_v} vertex "
                  f"matrices, " + (f"not growing at the {checked} jumps other than the identity" if checked else
                                   "every jump the identity"))


#: the lifts tried for a common Lyapunov function, in this order, those with at most MAX_LIFT_DIM coordinates (on
#: two states up to degree 12 in x). Without a common V each costs one SDP (infeasible at the bisection's smallest
#: rate). Measured on msd_family's x block over its box: no quadratic, quartic, sextic or octic V; degree 10 (lift
#: 5, 6 coordinates) has one (11 solves, 0.5 s); lift 8 would take 9 s.
COMMON_LIFTS = (1, 2, 3, 4, 5, 6)


def common_blocks(blocks: Sequence[VertexBlock], lifts: Sequence[int] = COMMON_LIFTS,
                  tried: dict[tuple[int, int], CommonCertificate | None] | None = None
                  ) -> list[CommonCertificate] | None:
    """:func:`common_certificate` per diagonal block, or None unless every block has one (§D6, §D8: the
    triangular cascade is GUES under arbitrary switching when both diagonal blocks are). Each block takes the
    first of ``lifts`` (within :data:`MAX_LIFT_DIM` coordinates) that gives one; the blocks after a block without
    any are not tried. ``tried``: the results by (block index, lift) of earlier calls on the same blocks, read
    and filled, so that a call with more lifts does not solve the first call's SDPs again."""
    memo: dict[tuple[int, int], CommonCertificate | None] = {} if tried is None else tried
    out = []
    for i, (verts, Js, _) in enumerate(blocks):
        n = np.asarray(verts[0][0]).shape[0]
        c = None
        for d in lift_degrees(n, MAX_LIFT_DIM, lifts):
            if (i, d) not in memo:
                memo[(i, d)] = common_certificate(verts, Js, d)
            c = memo[(i, d)]
            if c is not None:
                break
        if c is None:
            return None
        out.append(c)
    return out


# ---------------------------------------------------------------------------------------------------------
# periodic signals: admissibility (§D4) and instability (§D5)
# ---------------------------------------------------------------------------------------------------------


def signal_mdt(dwells: Sequence[float]) -> float:
    """MDT of the periodic signal with these dwells: its smallest dwell."""
    return float(min(dwells))


def _adt_pieces(m: int, n0: float) -> tuple[Mat, Mat]:
    """Linear pieces ``tau_a*(d) = min_k (C d)_k / w_k`` of the exact ADT of a periodic signal (§D4).

    Returns ``(C, w)``: ``C`` has one row per (window length r, start index k) at the smallest admissible
    number of whole periods, plus the all-ones row with ``w = m`` (the limit of infinitely many periods).
    """
    rows, ws = [], []
    for r in range(m):
        q = 0
        while q * m + r + 1 - n0 <= 0:
            q += 1
        for k in range(m):
            c = np.full(m, float(q))
            for s in range(r):
                c[(k + s) % m] += 1.0
            rows.append(c)
            ws.append(q * m + r + 1 - n0)
    rows.append(np.ones(m))
    ws.append(float(m))
    return np.array(rows), np.array(ws, dtype=float)


def signal_adt(dwells: Sequence[float] | Mat, n0: float) -> float:
    """Largest ``tau_a`` such that the periodic signal with these dwells is in ADT(``tau_a``, ``n0``).

    The dwells ``d_0, .., d_{m-1}`` repeat forever (switch times ``t_k = d_0 + .. + d_{k-1}``).  A window
    holding the ``n`` switches ``t_k .. t_{k+n-1}`` has length at least (infimum, not attained)
    ``t_{k+n-1} - t_k``, so the signal is admissible iff ``n - N0 <= (t_{k+n-1} - t_k)/tau_a`` for all
    ``k`` and all ``n > N0``, i.e. ``tau_a <= inf (t_{k+n-1}-t_k)/(n-N0)``; with ``n - 1 = qm + r`` the
    ratio is monotone in ``q`` so the infimum is at the smallest admissible ``q`` or the limit
    ``sum(d)/m`` (§D4).  With ``N0 = 1`` this is ``min(d)``.
    """
    d = np.asarray(dwells, dtype=float)
    C, w = _adt_pieces(d.size, n0)
    return float(np.min(C @ d / w))


def _expm_factory(A: Mat) -> Callable[[float], Mat]:
    """Fast ``t -> expm(A t)`` through an eigendecomposition when it is well conditioned (else scipy)."""
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e6:
        Vi = np.linalg.inv(V)

        def f(t: float) -> Mat:
            return np.asarray(np.real((V * np.exp(lam * t)) @ Vi), dtype=np.float64)

        return f
    return lambda t: np.asarray(sla.expm(A * t), dtype=float)


def _monodromy(
    ex: list[Callable[[float], Mat]], jumps: dict[tuple[int, int], Mat], modes: Sequence[int],
    dwells: Sequence[float] | Mat,
) -> Mat:
    """``prod_k J_{m_k m_{k+1}} expm(A_{m_k} d_k)`` over one period (the last jump closes the cycle)."""
    n = ex[0](0.0).shape[0]
    Phi = np.eye(n)
    m = len(modes)
    for k in range(m):
        i, j = modes[k], modes[(k + 1) % m]
        Phi = jumps[(i, j)] @ ex[i](float(dwells[k])) @ Phi
    return Phi


def check_signal(
    As: Sequence[ArrayLike], Js: JumpSpec, modes: Sequence[int], dwells: Sequence[float]
) -> float:
    """Spectral radius of the monodromy matrix of the periodic signal (scipy ``expm``, independent path).

    Mode ``modes[k]`` is held for ``dwells[k]``, then the jump ``J_{modes[k], modes[k+1]}`` (cyclically).
    Consecutive modes must differ.
    """
    mats, jumps = _as_systems(As, Js)
    m = len(modes)
    if m < 2 or len(dwells) != m or any(modes[k] == modes[(k + 1) % m] for k in range(m)):
        raise ValueError("need >= 2 modes per cycle, one dwell each, consecutive modes different")
    Phi = np.eye(mats[0].shape[0])
    for k in range(m):
        Phi = jumps[(modes[k], modes[(k + 1) % m])] @ sla.expm(mats[modes[k]] * float(dwells[k])) @ Phi
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


@dataclass(frozen=True)
class Witness:
    """A destabilising periodic switching signal.

    Attributes
    ----------
    bound:
        Its MDT (``min(dwells)``) or its exact largest admissible ``tau_a`` for ``n0``: every certified
        MDT / ADT must exceed this value.
    modes, dwells:
        One period of the signal.
    rho:
        Spectral radius of the monodromy matrix (``> 1 + RHO_MARGIN``).
    n0:
        ``1`` for MDT.
    seconds:
        Wall time of the search.
    """

    bound: float
    modes: tuple[int, ...]
    dwells: tuple[float, ...]
    rho: float
    n0: float
    seconds: float = 0.0


def mode_cycles(n_modes: int, length: int) -> list[tuple[int, ...]]:
    """Cyclic mode sequences of a given length with consecutive (and last/first) modes different.

    Rotations are removed (a rotation is the same periodic signal shifted in time) and so are relabelled
    copies only when ``n_modes == 2`` (where the cycle is forced).
    """
    out: list[tuple[int, ...]] = []
    seen: set[tuple[int, ...]] = set()
    for seq in itertools.product(range(n_modes), repeat=length):
        if seq[0] != 0 or any(seq[k] == seq[(k + 1) % length] for k in range(length)):
            continue
        canon = min(seq[k:] + seq[:k] for k in range(length))
        if canon in seen:
            continue
        seen.add(canon)
        out.append(canon)
    return out


def _search(
    As: Sequence[ArrayLike], Js: JumpSpec, n0: float, *, lengths: Sequence[int], grid: int, d_max: float,
    starts: int, seed: int, n_local: int = 4,
) -> Witness | None:
    """Maximise the exact admissibility bound of a periodic signal subject to rho(monodromy) > 1 (§D5)."""
    t0 = time.perf_counter()
    mats, jumps = _as_systems(As, Js)
    ex = [_expm_factory(A) for A in mats]
    rng = np.random.default_rng(seed)
    best: Witness | None = None
    log_margin = math.log1p(10 * RHO_MARGIN)  # optimise with a little more than the reported margin

    def logrho(modes: tuple[int, ...], d: Mat) -> float:
        r = float(np.max(np.abs(np.linalg.eigvals(_monodromy(ex, jumps, modes, d)))))
        return math.log(r) if r > 0 else -math.inf

    def consider(modes: tuple[int, ...], d: Mat) -> None:
        nonlocal best
        d = np.maximum(np.asarray(d, dtype=float), 0.0)
        r = math.exp(logrho(modes, d))
        if not r > 1.0 + RHO_MARGIN:
            return
        b = signal_adt(d, n0)
        if best is None or b > best.bound:
            best = Witness(b, modes, tuple(float(x) for x in d), r, n0)

    def lift_to(y: Mat, c: float) -> Mat:
        # Every point of {d >= 0 : bound(d) >= c} is lift_to(y, c) for some y >= 0 (bound is positively
        # homogeneous), so the constrained search becomes an unconstrained one over y.
        y = np.abs(y)
        b = signal_adt(y, n0)
        return y * (c / b) if b < c else y if b > 0 else np.full_like(y, c)

    def climb(modes: tuple[int, ...], c: float, y0: Mat) -> Mat | None:
        """A point with bound >= c and log rho > margin, by Nelder-Mead on -log rho (None if not found)."""
        found: list[Mat] = []

        def f(y: Mat) -> float:
            d = lift_to(y, c)
            v = logrho(modes, d)
            if v > log_margin:
                found.append(d)
                raise StopIteration
            return -v

        try:
            so.minimize(f, y0, method="Nelder-Mead",
                        options={"xatol": 1e-7, "fatol": 1e-12, "maxiter": 150 * len(y0)})
        except StopIteration:
            pass
        return found[0] if found else None

    def _level_bisection(modes: tuple[int, ...], warm: list[Mat]) -> None:
        """Bisection on the level c: is there a destabilising signal with bound >= c?"""
        assert best is not None
        lo = max(signal_adt(x, n0) for x in warm if logrho(modes, x) > log_margin)
        pts = sorted(warm, key=lambda x: -signal_adt(x, n0))[:3]
        hi = 1.25 * lo
        while True:  # grow until a level fails
            d = next((r for r in (climb(modes, hi, p) for p in pts) if r is not None), None)
            if d is None or hi > 1e3 * d_max:
                break
            consider(modes, d)
            pts = [d] + pts[:2]
            lo, hi = signal_adt(d, n0), 1.25 * signal_adt(d, n0)
        while hi - lo > 1e-4 * hi:
            mid = 0.5 * (lo + hi)
            d = next((r for r in (climb(modes, mid, p) for p in pts) if r is not None), None)
            if d is None:
                hi = mid
            else:
                consider(modes, d)
                pts = [d] + pts[:2]
                lo = max(mid, signal_adt(d, n0))

    found_all: list[Witness] = []

    def _grid_seeds(modes: tuple[int, ...], n_keep: int) -> list[Mat]:
        """Unstable points of a grid over the dwells of one cycle (batched), best bounds first."""
        m = len(modes)
        G = max(8, int(round((grid**2 * 60) ** (1.0 / m)))) if m > 2 else 6 * grid
        g = np.unique(np.concatenate([np.geomspace(d_max / 1000.0, d_max, G // 2),
                                      np.linspace(d_max / G, d_max, G // 2)]))
        E = [np.stack([ex[i](float(t)) for t in g]) for i in range(len(mats))]
        n = mats[0].shape[0]
        # Phi over the grid: combine one mode at a time, flattening the grid axes.
        Phi = np.eye(n)[None]
        for k in range(m):
            i, j = modes[k], modes[(k + 1) % m]
            step = np.einsum("ij,gjk->gik", jumps[(i, j)], E[i])
            Phi = np.einsum("gij,hjk->hgik", step, Phi).reshape(-1, n, n)
        rho = np.max(np.abs(np.linalg.eigvals(Phi)), axis=-1)
        idx = np.array(list(itertools.product(range(g.size), repeat=m)))  # first axis = first dwell (most significant)
        D = g[idx]
        ok = rho > 1.0 + 10 * RHO_MARGIN
        if not np.any(ok):
            return [D[int(np.argmax(rho))]]
        C, w = _adt_pieces(m, n0)
        b = np.min(D[ok] @ C.T / w, axis=1)
        order = np.argsort(-b)
        out: list[Mat] = []
        for k in order:
            x = D[ok][k]
            if all(np.max(np.abs(x - y)) > 0.05 * d_max for y in out):
                out.append(x)
            if len(out) >= n_keep:
                break
        return out

    for m in lengths:
        for modes in mode_cycles(len(mats), m):
            # Seeds: for the shortest cycle an exhaustive grid (the destabilising set can be thin islands,
            # e.g. P2 and P3); for longer cycles the best witnesses so far repeated, perturbed, and random.
            seeds: list[Mat] = []
            if m == min(lengths):
                seeds += _grid_seeds(modes, n_keep=6)
            for wit in found_all:
                if m % len(wit.dwells) == 0 and wit.modes * (m // len(wit.dwells)) == modes:
                    base = np.tile(np.array(wit.dwells), m // len(wit.dwells))
                    seeds.append(base)
                    for _ in range(starts):
                        seeds.append(base * np.exp(0.05 * rng.standard_normal(m)))
            for _ in range(starts):
                seeds.append(rng.uniform(0.0, d_max, size=m))
            lrs = np.array([logrho(modes, s) for s in seeds])
            if best is not None and m % len(best.dwells) == 0 and best.modes * (m // len(best.dwells)) == modes:
                seeds.append(np.tile(np.array(best.dwells), m // len(best.dwells)))
                lrs = np.append(lrs, logrho(modes, seeds[-1]))
            bnds = np.array([signal_adt(s, n0) for s in seeds])
            # Starting points: the destabilising seeds with the largest bound, and the seeds with the largest
            # rho (the destabilising region can be a thin sliver, P2: rho <= 1.0006 on two-mode cycles).
            unstable = [int(k) for k in np.argsort(-bnds) if lrs[k] > log_margin][:n_local]
            top = [k for k in np.argsort(-lrs) if k not in unstable][:n_local]
            for k in top:
                # Climb rho first (bounded, derivative-free: rho is not smooth where eigenvalues collide).
                res = so.minimize(lambda x, modes=modes: -logrho(modes, np.abs(x)), seeds[k], method="Nelder-Mead",
                                  options={"xatol": 1e-6, "fatol": 1e-10, "maxiter": 400 * m})
                x = np.abs(res.x)
                if logrho(modes, x) > log_margin:
                    seeds.append(x)
                    unstable.append(len(seeds) - 1)
            if not unstable:
                continue
            for k in unstable:
                consider(modes, seeds[k])
            warm = [seeds[k] for k in unstable]
            _level_bisection(modes, warm)
            if best is not None:
                found_all.append(best)
    if best is None:
        return None
    return Witness(best.bound, best.modes, best.dwells, best.rho, n0, time.perf_counter() - t0)


def mdt_lower_bound(
    As: Sequence[ArrayLike], Js: JumpSpec = None, *, lengths: Sequence[int] = (2, 4), grid: int = 40,
    d_max: float = 20.0, starts: int = 16, seed: int = 0,
) -> Witness | None:
    """Largest MDT of a destabilising periodic signal found (a lower bound on any certifiable MDT).

    ``None`` if no destabilising periodic signal was found.  Search: cycles of the given lengths, seeds on
    a grid and at random, then SLSQP maximising ``min(d)`` subject to ``log rho >= margin`` (§D5).
    """
    return _search(As, Js, 1.0, lengths=lengths, grid=grid, d_max=d_max, starts=starts, seed=seed)


def adt_lower_bound(
    As: Sequence[ArrayLike], Js: JumpSpec = None, n0: float = 2.0, *, lengths: Sequence[int] | None = None,
    grid: int = 40, d_max: float = 20.0, starts: int = 16, seed: int = 0,
) -> Witness | None:
    """Largest exact ``tau_a`` (for this ``N0``) of a destabilising periodic signal found (§D4, §D5).

    Any ADT certificate ``tau_a`` valid for this ``N0`` must exceed the returned ``bound``.  Default cycle
    lengths ``2, 4, 6`` for two modes (bursts of short dwells then long ones), ``2, 3, 4`` otherwise.
    """
    if lengths is None:
        # Capped at 6 switches per period: longer cycles never improved the bound on P1-P3 and cost
        # seconds each (N0 = 4 with 10-switch cycles took 80 s).
        lengths = tuple(range(2, min(6, 2 * (int(n0) + 1)) + 1, 2)) if len(As) == 2 else (2, 3, 4)
    return _search(As, Js, float(n0), lengths=lengths, grid=grid, d_max=d_max, starts=starts, seed=seed)


def cascade_stack(model: Any) -> tuple[list[Mat], dict[tuple[int, int], Mat], list[str]] | None:
    """The unforced linear cascade of a ``Model`` on the stacked state ``(x, e)``: ``A_p = [[A, B], [0, F]]``,
    the jump maps ``J`` keyed by mode indices, and the mode names; None for a nonlinear or one-mode spec."""
    if len(model.modes) < 2 or any(m.nonlinear or m.exprs is not None for m in model.modes):
        return None
    names = [m.name for m in model.modes]
    As = [np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]]) for m in model.modes]
    Js = {(names.index(p), names.index(q)): np.asarray(j.J, dtype=float) for (p, q), j in model.jumps.items()}
    return As, Js, names


Block = tuple[list[Mat], dict[tuple[int, int], Mat], tuple[int, int]]

#: largest lifted dimension C(n + d - 1, d) tried, for both certificates. Measured on pair 3 (3 states): the ADT
#: search (about 200 solves) takes 2.7 s at dimension 6 and 77 s at 15, and the MDT LMI carries expm(A T) as a kron
#: parameter of size dim^2 x dim^2. Dimension 10 keeps degree 2 on four states and degree 6 on two.
MAX_LIFT_DIM = 10
LIFT_DEGREES = (1, 2, 4, 6)
#: the ADT search costs about 100 SDPs per degree (against about 20 for the MDT bisection), and degree 2 already
#: brings the three published pairs within 1.04, 1.06 and 1.13 of a destabilising signal (docs/dwell_time.md)
ADT_DEGREES = (1, 2)


def cascade_blocks(model: Any) -> list[Block] | None:
    """The diagonal blocks of the unforced cascade, each with its coordinates ``[start, stop)`` in ``(x, e)``.

    The cascade is block triangular (``e' = F e``, ``x' = A x + B e``); when no jump map feeds ``x`` into ``e``
    (``J_ex = 0``, tested exactly) it stays triangular through the jumps, and it is GUES on a class of
    switching signals exactly when both diagonal blocks are (docs/dwell_time.md §D6): a dwell-time bound of the
    cascade is the larger of the blocks'. Otherwise the one block is the stacked system. None as
    :func:`cascade_stack`.
    """
    stack = cascade_stack(model)
    if stack is None:
        return None
    As, Js, _ = stack
    nc, n = model.n_c, As[0].shape[0]
    full: list[Block] = [(As, Js, (0, n))]
    if nc == n or any(np.any(J[nc:, :nc]) for J in Js.values()):
        return full
    return [([A[:nc, :nc] for A in As], {k: J[:nc, :nc] for k, J in Js.items()}, (0, nc)),
            ([A[nc:, nc:] for A in As], {k: J[nc:, nc:] for k, J in Js.items()}, (nc, n))]


def lift_degrees(n: int, max_dim: int = MAX_LIFT_DIM, degrees: Sequence[int] = LIFT_DEGREES) -> list[int]:
    """The lift degrees tried on an n-state block: those of ``degrees`` with at most ``max_dim`` coordinates."""
    return [d for d in degrees if math.comb(n + d - 1, d) <= max_dim]


def _blockwise(blocks: Sequence[Block], solve: Callable[[Block, int], tuple[float, Any] | None],
               max_dim: int, degrees: Sequence[int] = LIFT_DEGREES) -> list[tuple[float, Any, int]] | None:
    """Per block the best verified ``(T, certificate, degree)``; the cascade's bound is the largest ``T``.

    Every block is solved at degree 1; then the block that currently sets the largest bound is lifted one degree
    further, and the largest is chosen again after each lift (a lift can only lower its own block's bound), until
    that block has no degree left or a bound of 0. None when a block has no verified certificate."""
    out: list[tuple[float, Any, int]] = []
    for b in blocks:
        r = solve(b, 1)
        if r is None:
            return None
        out.append((r[0], r[1], 1))
    left = [[d for d in lift_degrees(b[0][0].shape[0], max_dim, degrees) if d > 1] for b in blocks]
    while True:
        i = max(range(len(out)), key=lambda k: out[k][0])
        if not left[i] or out[i][0] == 0.0:
            return out
        d = left[i].pop(0)
        r = solve(blocks[i], d)
        if r is not None and r[0] < out[i][0]:
            out[i] = (r[0], r[1], d)


def mdt_blocks(blocks: Sequence[Block]) -> list[tuple[MdtCertificate, int]] | None:
    """Geromel & Colaneri per block (:func:`_blockwise`), each on the lift that certifies least, with its degree.

    Every lift is sound on its own (a quadratic form of the lifted state is a homogeneous polynomial Lyapunov
    function of the block); higher degrees are richer but worse conditioned, so a lift is kept only when it
    verifies a smaller bound."""
    def solve(b: Block, d: int) -> tuple[float, Any] | None:
        c = mdt_certificate(*lift(b[0], b[1], d))
        return (c.T, c) if c.status == "verified" and math.isfinite(c.T) else None

    res = _blockwise(blocks, solve, MAX_LIFT_DIM)
    return None if res is None else [(c, d) for _, c, d in res]


def adt_blocks(blocks: Sequence[Block]) -> list[AdtCertificate] | None:
    """:func:`adt_certificate` per block (:func:`_blockwise`), each on the lift that certifies least."""
    def solve(b: Block, d: int) -> tuple[float, Any] | None:
        c = adt_certificate(b[0], b[1], degree=d)
        return (c.T, c) if c.status == "verified" and math.isfinite(c.T) else None

    res = _blockwise(blocks, solve, MAX_LIFT_DIM, ADT_DEGREES)
    return None if res is None else [c for _, c, _ in res]


def gc_margin(As: Sequence[ArrayLike], Js: JumpSpec, P: Sequence[ArrayLike], T: float, degree: int = 1) -> float:
    """Smallest margin of the Geromel & Colaneri inequalities at ``T`` for given ``P_i`` (on the degree-``degree``
    lift when ``degree > 1``), in floating point; positive means every signal with dwells ``>= T`` is GUES."""
    mats, jumps = lift(As, Js, degree)
    Ps = [_sym(np.asarray(p, dtype=float)) for p in P]
    return _gc_verify(mats, jumps, Ps, T, [0.0] * len(mats))
