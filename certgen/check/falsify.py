"""Local falsification after the grid checks: a constrained local search for a violating point.

A grid check samples a claim ``margin(w) >= 0`` at finitely many points. For linear modes the margin
is a quadratic form and the grid's worst direction is essentially the worst one; for nonlinear modes
the margin is not homogeneous, and a violation may hide between grid points. From the worst grid
points this module runs IPOPT (through casadi's ``nlpsol``) on

    minimise  margin(w) / |w0|^2   subject to  |w|^2 = |w0|^2,  c_i(w) <= 0,

one radius per start (the radius matters because the margin is not homogeneous), where the optional
``c_i`` keep the search inside the set on which the claim is made (for the flow set of Theorem 2:
|d_y|^2 <= mu_o^2 s_o^2, |d_z|^2 <= mu_c^2 s_c^2, s_o, s_c >= 0). The margins involve abs and sat,
so IPOPT can stop early at a kink; a failed or interrupted solve is not an error: only its final
point is kept, and only when it is feasible and lower than the best so far, so the result is never
better (higher) than the lowest start. A local search proves nothing when it finds no violation:
its status is then ``passed`` (DESIGN.md's status words), never ``proved``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from certgen.certificate import Check
from certgen.numeric import TOL, Array

#: w -> expressions that must be <= 0 on the set where the claim is made
Constraints = Callable[[Any], Sequence[Any]]

#: a constraint counts as satisfied when c(w) <= FEAS_TOL * max(1, |w|^2) (the flow-set constraints are
#: homogeneous of degree 2, so their rounding error scales with |w|^2)
FEAS_TOL = 1e-9

IPOPT_OPTIONS: dict[str, Any] = {
    # IPOPT relaxes inequality bounds by 1e-8 by default; its answers would then sit just outside the
    # flow set and be rejected by the feasibility test, so the relaxation is switched off
    "ipopt.bound_relax_factor": 0.0,
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.max_iter": 200,
}


def flow_set_constraints(n: int, ny: int, mu_o: float, mu_c: float) -> Constraints:
    """The flow set of Theorem 2 in the coordinates of ``certgen.pipeline.sampled.flow_margin_builder``.

    Parameters
    ----------
    n, ny:
        State and output dimensions; ``w = (x[n], e[n], d_y[ny], d_z[n], s_o, s_c)`` with eta = s^2.
    mu_o, mu_c:
        The event thresholds: the loop flows while |d_y| <= mu_o sqrt(eta_o) and |d_z| <= mu_c sqrt(eta_c).

    Returns
    -------
    Constraints
        ``w -> [|d_y|^2 - mu_o^2 s_o^2, |d_z|^2 - mu_c^2 s_c^2, -s_o, -s_c]``, each to be <= 0.
    """

    def cons(w: Any) -> list[Any]:
        import casadi as ca

        dy, dz = w[2 * n : 2 * n + ny], w[2 * n + ny : 3 * n + ny]
        so, sc = w[3 * n + ny], w[3 * n + ny + 1]
        return [ca.sumsqr(dy) - mu_o**2 * so**2, ca.sumsqr(dz) - mu_c**2 * sc**2, -so, -sc]

    return cons


def with_box(cons: Constraints, coords: Sequence[str], box: Mapping[str, tuple[float, float]]) -> Constraints:
    """``cons`` plus lo <= w_i <= hi for every coordinate the box bounds (a regional claim's domain)."""
    idx = [(coords.index(c), lo, hi) for c, (lo, hi) in box.items() if c in coords]

    def both(w: Any) -> list[Any]:
        out = list(cons(w))
        for i, lo, hi in idx:
            out += [w[i] - hi, lo - w[i]]
        return out

    return both


def worst_points(margin: Callable[[Any], Any], pts: Array, k: int = 5) -> Array:
    """The ``k`` rows of ``pts`` with the lowest normalised margin margin(w)/|w|^2 (nan rows and w = 0 skipped).

    Parameters
    ----------
    margin:
        The claim as a casadi expression builder, as for :func:`certgen.check.cascade.grid_check`.
    pts:
        Points, one per row.
    k:
        How many to return (fewer when fewer rows have a number as margin).
    """
    vals = normalised(margin, pts)
    order = [int(i) for i in np.argsort(vals, kind="stable") if np.isfinite(vals[i])]
    return np.asarray(pts, dtype=float)[order[:k]]


def normalised(margin: Callable[[Any], Any], pts: Array) -> Array:
    """margin(w)/|w|^2 at every row of ``pts`` (nan at w = 0), evaluated by casadi."""
    import casadi as ca

    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    w = ca.SX.sym("w", pts.shape[1])
    fn = ca.Function("margin", [w], [margin(w)])
    raw = np.asarray(fn.map(pts.shape[0])(ca.DM(pts.T)), dtype=float).ravel()
    r2 = np.einsum("ij,ij->i", pts, pts)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(r2 > 0, raw / r2, np.nan)
    return np.asarray(out, dtype=float)


def falsify(margin_builder: Callable[[Any], Any], coords: Sequence[str], start_points: Array,
            constraints: Constraints | None = None, max_starts: int = 5) -> tuple[float, Array]:
    """Minimise the normalised margin locally from the worst start points (module docstring).

    Parameters
    ----------
    margin_builder:
        ``w -> margin(w)`` on a casadi SX column of length ``len(coords)``; the claim is margin >= 0.
    coords:
        Names of the coordinates of ``w`` (only their number is used here).
    start_points:
        Candidate starts, one per row (e.g. the worst grid points); infeasible ones, w = 0 and rows
        whose margin is not a number are skipped.
    constraints:
        Optional ``w -> [c_i(w)]`` with c_i <= 0 on the set where the claim is made
        (:func:`flow_set_constraints`); every reported point satisfies them.
    max_starts:
        IPOPT runs from at most this many of the lowest feasible starts.

    Returns
    -------
    tuple[float, numpy.ndarray]
        The lowest normalised margin margin(w)/|w|^2 found (``nan`` when no start is usable) and the
        point that attains it. It is never higher than the lowest feasible start.
    """
    import casadi as ca

    dim = len(coords)
    pts = np.atleast_2d(np.asarray(start_points, dtype=float))
    if pts.shape[1] != dim:
        raise ValueError(f"start points have {pts.shape[1]} coordinates; coords name {dim}")
    w = ca.SX.sym("w", dim)
    m = margin_builder(w)
    cons = list(constraints(w)) if constraints is not None else []
    g_in = ca.vertcat(*cons) if cons else ca.SX(0, 1)
    m_fn = ca.Function("margin", [w], [m])
    g_fn = ca.Function("cons", [w], [g_in])

    def score(v: Array) -> float:
        """Normalised margin of a feasible point; nan when infeasible, zero or not a number."""
        r2 = float(v @ v)
        if not (np.all(np.isfinite(v)) and r2 > 0):
            return math.nan
        if cons:
            gv = np.asarray(g_fn(v), dtype=float).ravel()
            if not np.all(gv <= FEAS_TOL * max(1.0, r2)):
                return math.nan
        val = float(m_fn(v)) / r2
        return val if math.isfinite(val) else math.nan

    scored = [(s, p) for p in pts if math.isfinite(s := score(p))]
    if not scored:
        return math.nan, np.full(dim, np.nan)
    scored.sort(key=lambda t: t[0])
    best, best_w = scored[0][0], scored[0][1].copy()

    # one solver for every start: the radius enters as a parameter, and the objective and the
    # constraints are divided by it so that IPOPT sees the same scale at every radius
    p = ca.SX.sym("r2")
    nlp = {"x": w, "p": p, "f": m / p, "g": ca.vertcat(ca.sumsqr(w) / p - 1, g_in / p)}
    try:
        solver = ca.nlpsol("falsify", "ipopt", nlp, IPOPT_OPTIONS)
    except RuntimeError:
        # no IPOPT plugin or an expression casadi cannot differentiate: the grid result stands
        return best, best_w
    lbg = [0.0] + [-math.inf] * len(cons)
    ubg = [0.0] * (1 + len(cons))
    for _, w0 in scored[:max_starts]:
        try:
            sol = solver(x0=w0, p=float(w0 @ w0), lbg=lbg, ubg=ubg)
        except RuntimeError:
            # evaluation errors (nan at a kink) or a solver crash: keep what we have
            continue
        cand = np.asarray(sol["x"], dtype=float).ravel()
        s = score(cand)
        if math.isfinite(s) and s < best:
            best, best_w = s, cand
    return best, best_w


def falsify_check(name: str, mode: str | None, margin_builder: Callable[[Any], Any], coords: Sequence[str],
                  start_points: Array, constraints: Constraints | None = None, max_starts: int = 5,
                  detail: str = "") -> Check:
    """:func:`falsify` as a certificate check (method ``falsify``).

    ``failed`` with the witness (named coordinates) when the lowest normalised margin is below -TOL,
    else ``passed`` (a local search proves nothing). ``points`` is the number of IPOPT starts (at most;
    infeasible starts are skipped).
    """
    pts = np.atleast_2d(np.asarray(start_points, dtype=float))
    worst, wit = falsify(margin_builder, coords, pts, constraints, max_starts)
    failed = math.isfinite(worst) and worst < -TOL
    witness = {c: float(v) for c, v in zip(coords, wit, strict=True)} if failed else None
    note = f"IPOPT from the {min(max_starts, pts.shape[0])} lowest start points, on the sphere of each start"
    return Check(name=name, mode=mode, method="falsify", status="failed" if failed else "passed",
                 worst_margin=worst if math.isfinite(worst) else None, points=min(max_starts, pts.shape[0]),
                 witness=witness, detail=f"{detail}; {note}" if detail else note)


__all__ = ["Constraints", "flow_set_constraints", "with_box", "worst_points", "normalised", "falsify",
           "falsify_check", "IPOPT_OPTIONS"]
