"""ADT bound of a family of unforced linear switched systems with a parameter-dependent quadratic V
(docs/derivations.md §11, "Parameter-dependent V for constant parameters").

The modes are affine in the parameters on a box, A_p(theta) = A_p0 + sum_i theta_i A_pi, with fixed jump maps.
V_p(x; theta) = x' P_p(theta) x with P_p(theta) = P_p0 + sum_i theta_i P_pi. For every constant theta in the box:

* P_p(theta) >= I and chi P_p(theta) - J_pq' P_q(theta) J_pq >= 0 are affine in theta, so they hold on the
  box iff they hold at its 2^k vertices;
* G_p(theta) = A_p(theta)' P_p(theta) + P_p(theta) A_p(theta) + a P_p(theta) is quadratic in theta, with second
  derivative 2 C_pi, C_pi = A_pi' P_pi + P_pi A_pi, along axis i. If every C_pi >= 0, v' G_p(theta) v is convex
  along each axis, so its largest value over the box is at a vertex (multi-convexity, Gahinet, Apkarian and
  Chilali, IEEE TAC 41(3), 1996): G_p <= 0 at the vertices then gives G_p <= 0 on the box.

So V_p(.; theta) decreases at rate a in every mode and jumps by at most chi, and every switching signal with
average dwell time > ln(chi)/a is GUES (Hespanha & Morse), for each constant theta. Not for time-varying theta:
V then also changes through theta' (the common-P certificate of certgen.design covers that case).

The verification (:func:`verify_pdl`) recomputes the rate and gain from the rounded matrices in floating point;
the solver's C_pi >= 0 holds only to its tolerance, so a slightly indefinite C_pi (eigenvalue -eta_i) is charged
as the largest excess of a function with second derivative >= -2 eta_i w_i^2 over its chord, eta_i w_i^2 / 4 per
axis (w_i the width of the box along axis i).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.numeric import Array

KAPPA = 1e8  # P_p(theta) <= KAPPA I at the vertices, as the common-P searches
GOLDEN_STEPS = 8
BISECT_STEPS = 12
CHI_HI = 1e8


@dataclass(frozen=True)
class AffineFamily:
    """Modes affine in the parameters: ``A[p](theta) = A0[p] + sum_i theta[i] * Ai[p][i]``, ``theta`` in the box
    ``box`` (one (lo, hi) per parameter, in the order of ``names``), with fixed jump maps ``J[(p, q)]`` (every
    ordered pair of modes, identity where the spec declares none)."""

    names: tuple[str, ...]
    box: tuple[tuple[float, float], ...]
    A0: tuple[Array, ...]
    Ai: tuple[tuple[Array, ...], ...]
    J: Mapping[tuple[int, int], Array]

    def corners(self) -> list[tuple[float, ...]]:
        """The box's vertices."""
        return list(itertools.product(*self.box))

    def A(self, p: int, theta: Sequence[float]) -> Array:
        """Mode ``p``'s matrix at ``theta``."""
        return self.A0[p] + sum((t * Ai for t, Ai in zip(theta, self.Ai[p], strict=True)), np.zeros_like(self.A0[p]))


@dataclass(frozen=True)
class PdlBound:
    """A verified parameter-dependent ADT certificate (module docstring).

    Attributes
    ----------
    tau_a_bound:
        ln(chi) / a (0 when chi <= 1), for every constant theta in the box and every N0.
    a, chi:
        The verified rate (V_p' <= -a V_p in every mode, at every theta) and jump gain.
    P0, Pi:
        ``P0[p]`` and ``Pi[p][i]``: V_p(x; theta) = x'(P0[p] + sum_i theta_i Pi[p][i]) x.
    curvature_slack:
        sum_i eta_i w_i^2 / 4 (module docstring), charged against the vertices' margin.
    solves:
        SDP solves of the search.
    """

    tau_a_bound: float
    a: float
    chi: float
    P0: tuple[Array, ...]
    Pi: tuple[tuple[Array, ...], ...]
    curvature_slack: float
    solves: int


def _sym(M: Array) -> Array:
    return 0.5 * (M + M.T)


def pdl_bound(fam: AffineFamily) -> PdlBound | None:
    """The smallest ln(chi)/a found with P_p(theta) affine (golden section on a, bisection on ln chi, as
    :func:`certgen.design.min_bound.minimise_bound`; an inaccurate solve counts as infeasible), verified by
    :func:`verify_pdl`. None when no (a, chi) pair is feasible or the verification gives no positive rate."""
    import cvxpy

    from certgen.design.min_bound import CLARABEL_DEFAULTS, minimise_bound, solve_status
    from certgen.errors import NumericalError

    cp: Any = cvxpy
    corners = fam.corners()
    n, k, m = fam.A0[0].shape[0], len(fam.names), len(fam.A0)
    slow = min(-float(np.max(np.linalg.eigvals(fam.A(p, th)).real)) for p in range(m) for th in corners)
    if not slow > 0:
        return None
    a_max = 2 * slow
    a_par, chi_par = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
    P0 = [cp.Variable((n, n), symmetric=True) for _ in range(m)]
    Pi = [[cp.Variable((n, n), symmetric=True) for _ in range(k)] for _ in range(m)]
    eye = np.eye(n)
    cons: list[Any] = []

    def P_at(p: int, th: Sequence[float]) -> Any:
        return P0[p] + sum(t * V for t, V in zip(th, Pi[p], strict=True))

    for th in corners:
        for p in range(m):
            P, A = P_at(p, th), fam.A(p, th)
            dec = A.T @ P + P @ A + (1 + 1e-4) * a_par * P
            cons += [P >> eye, P << KAPPA * eye, 0.5 * (dec + dec.T) << 0]
        for (p, q), J in fam.J.items():
            big = chi_par * P_at(p, th) - J.T @ P_at(q, th) @ J
            cons.append(0.5 * (big + big.T) >> 0)
    for p in range(m):
        for Ai, V in zip(fam.Ai[p], Pi[p], strict=True):
            curv = Ai.T @ V + V @ Ai
            cons.append(0.5 * (curv + curv.T) >> 0)
    prob = cp.Problem(cp.Minimize(0), cons)
    solves = [0]

    def feasible(a: float, chi: float) -> bool:
        a_par.value, chi_par.value = a, chi
        solves[0] += 1
        return solve_status(prob, CLARABEL_DEFAULTS) == "optimal"

    try:
        minimise_bound(feasible, 0.02 * a_max, 0.98 * a_max, CHI_HI, "parameter-dependent ADT",
                       golden_steps=GOLDEN_STEPS, bisect_steps=BISECT_STEPS)
    except NumericalError:
        return None
    r0 = tuple(_sym(np.asarray(V.value, dtype=float)) for V in P0)
    ri = tuple(tuple(_sym(np.asarray(V.value, dtype=float)) for V in row) for row in Pi)
    return verify_pdl(fam, r0, ri, solves[0])


def verify_pdl(fam: AffineFamily, P0: Sequence[Array], Pi: Sequence[Sequence[Array]], solves: int = 0
               ) -> PdlBound | None:
    """The rate and jump gain of given P0, Pi over the box, in floating point (module docstring): positive
    definiteness and the gain at the vertices (affine), the rate at the vertices less the curvature slack.
    None when a P_p(theta) is not positive definite at a vertex or no positive rate is left."""
    corners = fam.corners()
    m = len(fam.A0)

    def P_at(p: int, th: Sequence[float]) -> Array:
        return _sym(P0[p] + sum((t * V for t, V in zip(th, Pi[p], strict=True)), np.zeros_like(P0[p])))

    widths = [hi - lo for lo, hi in fam.box]
    slack = sum(max(0.0, -float(np.linalg.eigvalsh(_sym(Ai.T @ V + V @ Ai))[0])) * w * w / 4
                for p in range(m) for Ai, V, w in zip(fam.Ai[p], Pi[p], widths, strict=True))
    a = math.inf
    chi = 1.0
    for th in corners:
        Ps = [P_at(p, th) for p in range(m)]
        if min(float(np.linalg.eigvalsh(P)[0]) for P in Ps) <= 0:
            return None
        for p in range(m):
            A = fam.A(p, th)
            # G = A'P + PA + a P <= -slack I holds iff a <= lambda_min(-(A'P + PA) - slack I, P)
            a = min(a, float(sla.eigh(_sym(-(A.T @ Ps[p] + Ps[p] @ A)) - slack * np.eye(A.shape[0]), Ps[p],
                                      eigvals_only=True)[0]))
        for (p, q), J in fam.J.items():
            chi = max(chi, float(sla.eigh(_sym(J.T @ Ps[q] @ J), Ps[p], eigvals_only=True)[-1]))
    if not a > 0:
        return None
    bound = math.log(chi) / a if chi > 1 else 0.0
    return PdlBound(bound, a, chi, tuple(P0), tuple(tuple(r) for r in Pi), slack, solves)
