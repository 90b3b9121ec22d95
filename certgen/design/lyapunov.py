"""LMI stage: quadratic Lyapunov matrices P > 0 with A'P + PA = -Q, Q > 0, per mode and per block.

Objectives (``design.objective``):

``lyapunov``
    Q = I; P from the Lyapunov equation A'P + PA = -I (scipy, no SDP).
``max-decay``
    The constants of Section 3 use the rate lambda_min(Q) / (2 lambda_max(P)) (a_o, a_c). It is
    homogeneous of degree 0 in P, so its maximum is one SDP: minimise t subject to A'P + PA <= -I,
    0 <= P <= t I. A second SDP then keeps t <= (1 + backoff) t* and maximises lambda_min(P), which
    conditions P (the jump gain chi_bar grows with lambda_max/lambda_min).
``min-bound`` (default for cascades)
    Minimises the certified ADT bound itself over all modes jointly (certgen.design.min_bound).

Solver: cvxpy with Clarabel. Any status other than ``optimal`` is a failure; the final P is verified
by eigenvalues (P > 0 and Q := -(A'P + PA) > 0) before any constant is computed from it, and the
constants use that Q, not the LMI's bound on it. The problem is solved for A / ||A|| (the LMI is
homogeneous in A), which keeps badly scaled systems well conditioned for the solver.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from certgen.errors import CertgenError, NumericalError
from certgen.numeric import Array

#: relative backoff from the optimal decay ratio in the conditioning step of ``max-decay``
BACKOFF = 0.02
#: weight of the Frobenius tie-breaker in the conditioning SDP (relative to lambda_min(P))
TIE_BREAK = 1e-3
#: lower bound on lambda_min(P) inside the decay SDP (P is normalised to lambda_max(P) <= 1)
DELTA = 1e-6
#: Clarabel's thread pool, on every solve: one thread. Its default (one per core) oversubscribes the machine when the
#: analysis runs solvers in two or three processes at once (docs/derivations.md §1, "Solver settings"); the iterates
#: do not depend on it (measured: the 192 problems of the paper example's default analyze solve to bit-identical
#: statuses, iteration counts and solutions), so it changes time only. An int: Clarabel refuses a float here
SOLVER_THREADS: dict[str, int] = {"max_threads": 1}
#: Clarabel tolerances (absolute and relative gap, feasibility)
SOLVER_OPTS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, **SOLVER_THREADS}


@dataclass(frozen=True)
class LyapunovSolution:
    """One verified Lyapunov matrix.

    Attributes
    ----------
    P, Q:
        P > 0 and Q := -(A'P + PA) > 0, both symmetric, verified by eigenvalues.
    objective:
        The objective that produced P (or ``given``).
    solver:
        ``scipy.linalg.solve_continuous_lyapunov``, ``CLARABEL`` or ``given``.
    min_eig_P, min_eig_Q:
        Smallest eigenvalues, the margins of the ``lmi`` checks.
    """

    P: Array
    Q: Array
    objective: str
    solver: str
    min_eig_P: float
    min_eig_Q: float


class NotHurwitz(CertgenError):
    """A matrix that must be Hurwitz is not; carries its eigenvalues."""

    def __init__(self, eigenvalues: NDArray[np.inexact[Any]]) -> None:
        self.eigenvalues = eigenvalues
        super().__init__(str(eigenvalues))


def spectral_abscissa(A: Array) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def round_symmetric(P: Array, digits: int = 15) -> Array:
    """P rounded to ``digits`` significant digits with the lower triangle mirrored from the upper: the
    float matrix the certificate reports is then exactly the rational matrix certgen.numeric.exact proves."""
    R = np.array([[float(f"{v:.{digits - 1}e}") for v in row] for row in np.asarray(P, dtype=float)])
    iu = np.triu_indices(R.shape[0], 1)
    R[(iu[1], iu[0])] = R[iu]
    return R


class Infeasible(CertgenError):
    """No common quadratic Lyapunov function exists for the vertices (the decay SDP has optimum <= 0)."""


def verify(A: Array | Sequence[Array], P: Array, objective: str, solver: str) -> LyapunovSolution:
    """Symmetrise P, compute Q = -(A'P + PA) (per vertex) and check positive definiteness.

    For several vertices, ``Q`` is the vertex matrix with the smallest eigenvalue: every convex
    combination A of the vertices has -(A'P + PA) >= lambda_min(Q) I.
    """
    verts = [A] if isinstance(A, np.ndarray) else list(A)
    P = round_symmetric(P)
    best: tuple[float, Array] | None = None
    for V in verts:
        Q = -(V.T @ P + P @ V)
        Q = 0.5 * (Q + Q.T)
        lam = float(np.linalg.eigvalsh(Q).min())
        if best is None or lam < best[0]:
            best = (lam, Q)
    assert best is not None
    eq, Q = best
    ep = float(np.linalg.eigvalsh(P).min())
    for arr in (P, Q):
        arr.setflags(write=False)
    return LyapunovSolution(P, Q, objective, solver, ep, eq)


def solve_lyapunov(A: Array, objective: str, vertices: Sequence[Array] | None = None) -> LyapunovSolution:
    """:func:`design_lyapunov`, the entry point the pipeline uses. Not memoised: each analysis asks for each
    per-block design once (tests/test_single_pass.py counts it)."""
    return design_lyapunov(A, objective, vertices)


def design_lyapunov(A: Array, objective: str, vertices: Sequence[Array] | None = None) -> LyapunovSolution:
    """A verified P for the Hurwitz matrix A (or common to all ``vertices``) under ``objective``.

    With several vertices the Lyapunov-equation objective does not apply; ``max-decay`` is used.

    Raises
    ------
    NotHurwitz
        When A (or a vertex) has an eigenvalue with nonnegative real part (no quadratic Lyapunov
        function exists for it).
    Infeasible
        When no P is common to all vertices.
    NumericalError
        When the solver fails or its final solution does not verify.
    """
    verts = list(vertices) if vertices is not None and len(vertices) > 1 else [A if vertices is None
                                                                              else vertices[0]]
    for V in verts:
        eig = np.linalg.eigvals(V)
        if eig.real.max() >= 0:
            raise NotHurwitz(eig)
    if len(verts) > 1:
        scale = max(float(np.linalg.norm(V, 2)) for V in verts)
        sol = verify(verts, _max_decay([V / scale for V in verts]), "max-decay", "CLARABEL")
        if sol.min_eig_P <= 0 or sol.min_eig_Q <= 0:
            raise NumericalError(f"max-decay over {len(verts)} vertices: final solution fails verification")
        return sol
    A = verts[0]
    scale = float(np.linalg.norm(A, 2))
    As = A / scale
    if objective == "lyapunov":

        P = _lyap(As, -np.eye(A.shape[0]) / scale)
        sol = verify(A, P, objective, "scipy.linalg.solve_continuous_lyapunov")
    elif objective == "max-decay":
        sol = _best_decay(A, As)
    else:  # pragma: no cover - the schema restricts objectives
        raise NumericalError(f"unknown objective {objective!r}")
    if sol.min_eig_P <= 0 or sol.min_eig_Q <= 0:
        raise NumericalError(
            f"{objective}: final solution fails verification (lambda_min(P) = {sol.min_eig_P:.3e}, "
            f"lambda_min(Q) = {sol.min_eig_Q:.3e})"
        )
    return sol


def _lyap(As: Array, rhs: Array) -> Array:
    """P with As'P + P As = rhs. scipy warns near the imaginary axis (it perturbs the problem); the
    verification of P and Q afterwards is what decides, so the warning is not an error here."""
    from scipy.linalg import solve_continuous_lyapunov

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.asarray(solve_continuous_lyapunov(As.T, rhs), dtype=float)


def _ratio(sol: LyapunovSolution) -> float:
    return sol.min_eig_Q / float(np.linalg.eigvalsh(sol.P).max())


def _best_decay(A: Array, As: Array) -> LyapunovSolution:
    """The decay SDP on A / ||A|| (on A only when that fails), and the Lyapunov-equation P: the verified
    one with the best ratio. Strongly non-normal matrices (optimal P with condition number ~ ||A||^2) defeat the solver
    on one scaling or the other; never return less than the Lyapunov equation gives."""

    cands: list[LyapunovSolution] = []
    errors: list[str] = []
    for M in (As, A):
        try:
            sol = verify(A, _max_decay(M), "max-decay", "CLARABEL")
        except NumericalError as exc:
            errors.append(str(exc))
            continue
        if sol.min_eig_P > 0 and sol.min_eig_Q > 0:
            cands.append(sol)
            break  # the second scaling is only a fallback when the first fails
    lyap = verify(A, _lyap(As, -np.eye(A.shape[0])), "max-decay",
                  "scipy.linalg.solve_continuous_lyapunov (better than the SDP here)")
    if lyap.min_eig_P > 0 and lyap.min_eig_Q > 0:
        cands.append(lyap)
    if not cands:
        raise NumericalError("max-decay: no verified solution (" + "; ".join(errors) + ")")
    best = max(_ratio(c) for c in cands)
    # the SDP's P is conditioned (it trades BACKOFF of the ratio for it): keep it unless it lost more
    sdp = [c for c in cands if c.solver == "CLARABEL" and _ratio(c) >= (1 - 2 * BACKOFF) * best]
    pick = sdp[0] if sdp else max(cands, key=_ratio)
    # P's scale is free; lambda_min(Q) = 1 (as with Q = I) makes the reported gains comparable
    return verify(A, np.asarray(pick.P) / pick.min_eig_Q, pick.objective, pick.solver)


def solve_sdp(prob: Any, what: str) -> None:
    """Solve a cvxpy problem with Clarabel at SOLVER_OPTS; any status other than optimal is a NumericalError."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status check below is what decides
            prob.solve(solver=cp.CLARABEL, **SOLVER_OPTS)
    except cp.error.SolverError as exc:
        raise NumericalError(f"{what}: Clarabel failed ({exc})") from exc
    status = prob.status
    if status != cp.OPTIMAL:
        raise NumericalError(f"{what}: solver status {status!r}; only 'optimal' is accepted")


def _max_decay(As: Array | Sequence[Array]) -> Array:
    """Maximise lambda_min(Q) / lambda_max(P) over P common to the vertices, then condition P.

    Normalising Q >= I (not P <= I) keeps strongly non-normal matrices, whose optimal P is badly
    conditioned, within the solver's tolerances: minimise t subject to A'P + PA <= -I, 0 <= P <= t I
    (ratio 1/t); then keep t <= (1 + BACKOFF) t* and maximise lambda_min(P).
    """
    import cvxpy

    # cvxpy's atoms (sum_squares, ...) are not visible to mypy through its package exports
    cp: Any = cvxpy

    verts = [As] if isinstance(As, np.ndarray) else list(As)
    n = verts[0].shape[0]
    eye = np.eye(n)
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    lyaps = [V.T @ P + P @ V for V in verts]
    decay = [0.5 * (ly + ly.T) << -eye for ly in lyaps]
    prob = cp.Problem(cp.Minimize(t), [P >> 0, P << t * eye, *decay])
    try:
        solve_sdp(prob, "max-decay (decay ratio)")
    except NumericalError:
        if len(verts) > 1 and prob.status in ("infeasible", "infeasible_inaccurate"):
            raise Infeasible(f"no P common to the {len(verts)} vertices (solver: {prob.status})") from None
        raise
    t_star = float(t.value)
    s = cp.Variable()
    # a small strictly convex term makes the conditioned P unique (reproducible certificates)
    prob2 = cp.Problem(cp.Maximize(s - TIE_BREAK * cp.sum_squares(P) / t_star),
                       [P >> s * eye, P << (1 + BACKOFF) * t_star * eye, *decay])
    solve_sdp(prob2, "max-decay (conditioning)")
    return np.array(P.value, dtype=float)
