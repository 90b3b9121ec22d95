"""ADT bound of a family of unforced linear switched systems with a parameter-dependent quadratic V
(docs/derivations.md §11, "Parameter-dependent V for constant parameters").

The modes are affine in the parameters on a box, A_p(theta) = A_p0 + sum_i theta_i A_pi, with fixed jump maps.
V_p(x; theta) = x' P_p(theta) x with P_p(theta) = P_p0 + sum_i theta_i P_pi. For every constant theta in the box:

* P_p(theta) >= I and chi P_p(theta) - J_pq' P_q(theta) J_pq >= 0 are affine in theta, so they hold on the
  box iff they hold at its 2^k vertices;
* G_p(theta) = A_p(theta)' P_p(theta) + P_p(theta) A_p(theta) + a P_p(theta) is quadratic in theta, with second
  derivative 2 C_pi, C_pi = A_pi' P_pi + P_pi A_pi, along axis i. If every C_pi >= 0, v' G_p(theta) v is convex
  along each axis, so its largest value over the box is at a vertex (multi-convexity, Gahinet, Apkarian and
  Chilali, IEEE TAC 41(3), 1996): G_p <= 0 at the vertices then gives G_p <= 0 on the box. The LMI uses the
  relaxation C_pi + M_pi >= 0, M_pi >= 0, with G_p + sum_i (w_i^2 / 4) M_pi <= 0 at the vertices (w_i the box's
  width along axis i): along axis i, v'G_p v then has second derivative >= -2 w_i^2 v'M_pi v in the normalised
  coordinate, so it lies at most (w_i^2 / 4) v'M_pi v above its chord, and maximising axis by axis gives
  G_p <= 0 on the box. With M_pi = 0 this is multi-convexity; the slack matters when A_pi has rank one (a
  parameter in one row), where C_pi >= 0 has no interior and the solver's statuses turn unreliable.

So V_p(.; theta) decreases at rate a in every mode and jumps by at most chi, and every switching signal with
average dwell time > ln(chi)/a is GUES (Hespanha & Morse), for each constant theta. Not for time-varying theta:
V then also changes through theta' (the common-P certificate of certgen.design covers that case).

The verification (:func:`verify_pdl`) recomputes the rate and gain from the matrices P0, Pi alone, in floating
point: it takes for M_pi the negative part of C_pi (a minimal admissible one; there is no least one), not the solver's.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg as sla

from certgen.numeric import Array

if TYPE_CHECKING:
    from certgen.spec.load import LoadedSpec

KAPPA = 1e8  # P_p(theta) <= KAPPA I at the vertices, as the common-P searches
GOLDEN_STEPS = 8
BISECT_STEPS = 12
CHI_HI = 1e8


@dataclass(frozen=True)
class AffineFamily:
    """Modes affine in the parameters: ``A[p](theta) = A0[p] + sum_i theta[i] * Ai[p][i]``, ``theta`` in the box
    ``box`` (one (lo, hi) per parameter, in the order of ``names``), with fixed jump maps ``J[(p, q)]`` (every
    ordered pair of modes, identity where the spec declares none), on the coordinates ``states``."""

    names: tuple[str, ...]
    box: tuple[tuple[float, float], ...]
    A0: tuple[Array, ...]
    Ai: tuple[tuple[Array, ...], ...]
    J: Mapping[tuple[int, int], Array]
    #: the coordinates: "(x, e)", or "x" when the stage e never acts on x
    states: str = "(x, e)"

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
        The charge sum_i (w_i^2 / 4) M_pi, M_pi the negative part of C_pi (module docstring), against the
        vertices' margin, per unit of V: the largest over the modes of lambda_max(charge) / min lambda_min(P_p)
        at the vertices (0 for a multi-convex P(theta); the rate it costs is at most this).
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


def affine_family(loaded: LoadedSpec) -> AffineFamily | str:
    """The unforced stacked cascade (x, e) of a family as A_p(theta) = A_p0 + sum_i theta_i A_pi with its jump
    maps (certgen.bounds.family_pdl), or why it is not of that form; on x alone when e never acts on x (B = 0
    and block-diagonal jumps). The matrices come from the spec validated
    at the box's lower corner and one step along each axis; affinity is then checked at every vertex (a
    multi-affine map equal to an affine one at the vertices is that affine map, so this is exact up to rounding).
    """
    from certgen.bounds import dwell
    from certgen.model.core import build_model
    from certgen.spec.load import spec_at

    fam = loaded.family
    assert fam is not None
    if any("interval" in how for how in fam.methods.values()):
        return "an entry is not multi-affine in the parameters (enclosed by intervals)"
    names = tuple(sorted(fam.box))
    box = tuple(fam.box[n] for n in names)
    nominal = {n: float(p.value) for n, p in (loaded.spec.parameters or {}).items()}

    x_only = [False]

    def stack(theta: tuple[float, ...]) -> tuple[list[Any], dict[tuple[int, int], Any]] | None:
        at = build_model(spec_at(loaded, {**nominal, **dict(zip(names, theta, strict=True))}).spec)
        st = dwell.cascade_stack(at)
        if st is None:
            return None
        n = at.modes[0].A.shape[0]
        if all(not np.any(m.B) for m in at.modes) and all(not np.any(J[n:, :n]) and not np.any(J[:n, n:])
                                                          for J in st[1].values()):
            # e never acts on x (plain modes: certgen's added stage, whose rate follows the matrices' norms and
            # so is not affine in the parameters): the family on x alone
            x_only[0] = True
            return [A[:n, :n] for A in st[0]], {k: J[:n, :n] for k, J in st[1].items()}
        return st[0], st[1]

    lo = tuple(b[0] for b in box)
    base = stack(lo)
    if base is None:
        return "one mode or a nonlinear mode (no switched linear family)"
    As_lo, Js = base
    Ai: list[list[Any]] = [[] for _ in As_lo]
    for i, (a, b) in enumerate(box):
        step = stack(tuple(b if j == i else v for j, v in enumerate(lo)))
        assert step is not None
        for p, (A1, A0) in enumerate(zip(step[0], As_lo, strict=True)):
            Ai[p].append((A1 - A0) / (b - a))
    A0s = tuple(A - sum((t * D for t, D in zip(lo, Ai[p], strict=True)), np.zeros_like(A))
                for p, A in enumerate(As_lo))
    out = AffineFamily(names, box, A0s, tuple(tuple(r) for r in Ai), dwell._as_systems(As_lo, Js)[1],
                       "x" if x_only[0] else "(x, e)")
    for corner in itertools.product(*box):
        got = stack(corner)
        assert got is not None
        for p, A in enumerate(got[0]):
            if not np.allclose(A, out.A(p, corner), rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(A).max()))):
                return "a matrix is not affine in the parameters (a product of ranged parameters)"
    return out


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

    widths = [hi - lo for lo, hi in fam.box]
    Ms = [[cp.Variable((n, n), symmetric=True) for _ in range(k)] for _ in range(m)]
    for p in range(m):
        for Ai, V, M in zip(fam.Ai[p], Pi[p], Ms[p], strict=True):
            curv = Ai.T @ V + V @ Ai
            cons += [M >> 0, 0.5 * (curv + curv.T) + M >> 0]
    for th in corners:
        for p in range(m):
            P, A = P_at(p, th), fam.A(p, th)
            dec = A.T @ P + P @ A + (1 + 1e-4) * a_par * P
            dec = dec + sum(w * w / 4 * M for w, M in zip(widths, Ms[p], strict=True))
            cons += [P >> eye, P << KAPPA * eye, 0.5 * (dec + dec.T) << 0]
        for (p, q), J in fam.J.items():
            big = chi_par * P_at(p, th) - J.T @ P_at(q, th) @ J
            cons.append(0.5 * (big + big.T) >> 0)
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

    def negative_part(C: Array) -> Array:
        lam, U = np.linalg.eigh(_sym(C))
        return np.asarray((U * np.maximum(-lam, 0.0)) @ U.T, dtype=float)

    charge = [sum((w * w / 4 * negative_part(Ai.T @ V + V @ Ai) for Ai, V, w in zip(fam.Ai[p], Pi[p], widths,
                                                                                    strict=True)),
                  np.zeros_like(P0[p])) for p in range(m)]
    # for the report: the charge per unit of V (largest over the modes of lambda_max(charge_p) / lambda_min(P_p))
    slack = max(float(np.linalg.eigvalsh(_sym(c))[-1]) / min(float(np.linalg.eigvalsh(P_at(p, th))[0])
                                                             for th in corners)
                for p, c in enumerate(charge))
    a = math.inf
    chi = 1.0
    for th in corners:
        Ps = [P_at(p, th) for p in range(m)]
        if min(float(np.linalg.eigvalsh(P)[0]) for P in Ps) <= 0:
            return None
        for p in range(m):
            A = fam.A(p, th)
            # G + charge <= 0 with G = A'P + PA + a P holds iff a <= lambda_min(-(A'P + PA) - charge, P)
            a = min(a, float(sla.eigh(_sym(-(A.T @ Ps[p] + Ps[p] @ A) - charge[p]), Ps[p],
                                      eigvals_only=True)[0]))
        for (p, q), J in fam.J.items():
            chi = max(chi, float(sla.eigh(_sym(J.T @ Ps[q] @ J), Ps[p], eigvals_only=True)[-1]))
    if not a > 0:
        return None
    bound = math.log(chi) / a if chi > 1 else 0.0
    return PdlBound(bound, a, chi, tuple(P0), tuple(tuple(r) for r in Pi), slack, solves)
