"""A minimum dwell-time certificate for the event rule of a sampled-data certificate (docs/derivations.md §8,
"Minimum dwell time of the event rule").

The rule is the certificate's, unchanged (filters beta, rho, gamma, mu per mode). The Lyapunov function is
clock-dependent: S_p = v'X_p(tau) v + eta_o + eta_c on v = (x, e), with tau the time since the last switch and
X_p(tau) piecewise linear between K + 1 nodes on [0, T], constant X_p(T) afterwards. Conditions (the flow-set
matrix of Theorem 2 with eta at its flow-set minimum eta = |d|^2 / mu^2, valid since beta >= the rate):

* flow: for every mode p, segment k, end point tau of the segment and vertex map j,
  N = -(r S + v'X_p(tau)'v-derivative terms + v' dX_p/dtau v + eta') >= 0 on (x, e, d_y, d_z). N is affine in
  tau on each segment (X_p is linear there and its derivative constant), so its two end points cover the segment;
  for tau >= T the same at X_p(T) with no derivative term;
* switch p -> q: both channels are resampled (d_y = d_z = 0) and eta is kept, so S_q(0) <= S_p(tau) for
  tau >= T iff X_q(0) <= X_p(T);
* X_p(tau_k) > 0 at the nodes (affine, so on the segments).

Then S decreases at rate r along flows and does not increase at switches for every switching signal whose dwells
are all at least T, which makes the closed loop globally exponentially stable. That is a claim about the dwell
class: with N0 = 1 it is exactly the ADT class tau_a >= T; with N0 >= 2 an ADT signal may have shorter dwells and
is not covered. No chi and no average: this is Geromel & Colaneri's argument on the sampled loop. T is found by
bisection; with a free piecewise-linear X_p feasibility would be monotone in T (extend X_p(T) as a constant), but
with K uniform segments on [0, T] that is not proved, so the bisection's T may not be the smallest feasible one.
The reported T is solved and verified at its own value, which is all the claim needs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.certificate import SamplingMode
from certgen.model.core import Model
from certgen.numeric import Array

NODES = 4  # K: segments on [0, T]; 8 tightens the paper's linearised example from 1.79 s to 1.68 s at 3x the cost
STEPS = 8  # bisection steps on ln T over [LOW * hi, hi]: about 1 % resolution
LOW = 0.2
RATE = 1e-3  # the decay rate imposed, relative to the certificate's flow rate
SWITCH_MARGIN = 1e-6  # X_p(T) - X_q(0) >= SWITCH_MARGIN * I in the LMI, so that its rounding cannot break it


@dataclass(frozen=True)
class SampledMdt:
    """A verified minimum dwell time of the event rule (module docstring).

    Attributes
    ----------
    T:
        Every switching signal whose dwells are all >= T makes the loop GES.
    rate:
        The verified decay rate of S (the smallest over the nodes, the segments' ends and the vertices).
    X:
        ``X[p][k]``: the node matrices of mode p on (x, e), nodes k T / K, k = 0..K.
    solves:
        SDP solves of the bisection.
    """

    T: float
    rate: float
    X: tuple[tuple[Array, ...], ...]
    solves: int


def _pieces(model: Model, filters: Sequence[SamplingMode]) -> list[tuple[Array, Array, Array, list[Array]]]:
    """Per mode: XE (v -> (x, e)), the eta form (eta at its flow-set minimum), eta' as a form, and the
    (x, e)' maps at every vertex, all on v = (x, e, d_y, d_z)."""
    from certgen.design.min_bound_sampled import _output_form, _selectors, _vertex_maps

    n, ny = model.n_c, model.n_d
    X, E, Dy, Dz = _selectors(n, ny)
    XE = np.vstack([X, E])
    out = []
    for sm, f in zip(model.sampled, filters, strict=True):
        Y2 = _output_form(sm, X)
        Z = X + E
        eta = Dy.T @ Dy / f.mu_o ** 2 + Dz.T @ Dz / f.mu_c ** 2
        etadot = (-f.beta_o * Dy.T @ Dy / f.mu_o ** 2 + f.rho_o * Y2 + f.gamma_o * Dy.T @ Dy
                  - f.beta_c * Dz.T @ Dz / f.mu_c ** 2 + f.rho_c / 4 * (Z.T @ Z) + f.gamma_c * Dz.T @ Dz)
        out.append((XE, eta, etadot, [np.vstack([Xd, Ed]) for Xd, Ed, _, _ in _vertex_maps(sm)]))
    return out


def sampled_mdt(model: Model, filters: Sequence[SamplingMode], hi: float, flow_rate: float,
                nodes: int = NODES, steps: int = STEPS) -> SampledMdt | None:
    """The smallest T found in [LOW hi, hi] (``hi``: the certificate's ADT bound; doubled twice if infeasible),
    verified by :func:`verify_sampled_mdt`; None when nothing verifies. ``filters``: the certificate's
    ``sampling.modes``, in the model's mode order. Global certificates of loops whose filters have
    beta >= ``RATE * flow_rate`` only (the flow-set minimum of eta needs it)."""
    import cvxpy

    from certgen.design.min_bound import CLARABEL_DEFAULTS, solve_status

    cp: Any = cvxpy
    if len(model.sampled) < 2 or not hi > 0 or not math.isfinite(hi):
        return None
    r = RATE * flow_rate
    if not _filters_allow(filters, r):
        return None
    dim2 = 2 * model.n_c
    common = sampled_common(model, filters, flow_rate)
    if common is not None:
        return common
    inv_dt = cp.Parameter(nonneg=True)
    Xs = [[cp.Variable((dim2, dim2), symmetric=True) for _ in range(nodes + 1)] for _ in model.sampled]
    cons: list[Any] = []
    for (XE, eta, etadot, maps), Xp in zip(_pieces(model, filters), Xs, strict=True):
        cons += [M >> 1e-6 * np.eye(dim2) for M in Xp] + [M << 1e9 * np.eye(dim2) for M in Xp]
        pts = [(Xp[k + i], inv_dt * (Xp[k + 1] - Xp[k])) for k in range(nodes) for i in (0, 1)]
        pts.append((Xp[nodes], None))
        for M, D in pts:
            for XEdot in maps:
                vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE
                if D is not None:
                    vdot = vdot + XE.T @ D @ XE
                N = -(r * (XE.T @ M @ XE + eta) + vdot + etadot)
                cons.append(0.5 * (N + N.T) >> 0)
    for p, Xp in enumerate(Xs):
        for q, Xq in enumerate(Xs):
            if p != q:
                S = Xp[nodes] - Xq[0]
                cons.append(0.5 * (S + S.T) >> SWITCH_MARGIN * np.eye(dim2))
    prob = cp.Problem(cp.Minimize(0), cons)
    solves = [0]
    # the matrices of the last feasible step, kept as it is solved: every feasible step becomes the best T, so these
    # are the answer's, with no re-solve at the best T, which this search used to end with (one SDP of about 0.6 s
    # fewer on the paper's example, the same bytes there; cvxpy may update Clarabel in place, so a re-solve is not
    # always the same numbers); verify_sampled_mdt re-checks them either way
    held: list[tuple[tuple[Array, ...], ...]] = []

    def feasible(T: float) -> bool:
        inv_dt.value = nodes / T
        solves[0] += 1
        if solve_status(prob, CLARABEL_DEFAULTS) != "optimal":
            return False
        held[:] = [tuple(tuple(0.5 * (np.asarray(M.value, dtype=float) + np.asarray(M.value, dtype=float).T)
                               for M in Xp) for Xp in Xs)]
        return True

    top = hi
    for _ in range(3):
        if feasible(top):
            break
        top *= 2
    else:
        return None
    lo_l, hi_l = math.log(LOW * top), math.log(top)
    best = top
    for _ in range(steps):
        mid = math.exp(0.5 * (lo_l + hi_l))
        if feasible(mid):
            hi_l, best = math.log(mid), mid
        else:
            lo_l = math.log(mid)
    return verify_sampled_mdt(model, filters, best, held[0], solves[0])


def _filters_allow(filters: Sequence[SamplingMode], r: float) -> bool:
    """The flow-set minimum of eta (eta = |d|^2 / mu^2) may stand for every eta when beta >= r (docs/derivations.md
    §5, "The flow-set matrix"), and it needs mu > 0."""
    return all(f.beta_o >= r and f.beta_c >= r and f.mu_o > 0 and f.mu_c > 0 for f in filters)


def sampled_common(model: Model, filters: Sequence[SamplingMode], flow_rate: float) -> SampledMdt | None:
    """One X for every mode (no clock): S = v'Xv + eta_o + eta_c decreases at rate r = RATE x ``flow_rate`` (the
    certificate's) along every mode, and a switch
    leaves it unchanged (x, e and eta are kept, d_y = d_z = 0 after it), so every switching signal keeps the loop
    GES and the minimum dwell time is 0 (docs/derivations.md §8). None when the LMI has no solution or it does not
    verify, or when the filters do not allow the flow-set reduction; one SDP. With a declared region the vertex maps
    are the enclosures' over the box, and the claim needs the sublevel set of
    :func:`certgen.bounds.regional.common_level` (the caller's)."""
    import cvxpy

    from certgen.design.min_bound import CLARABEL_DEFAULTS, solve_status

    r = RATE * flow_rate
    if len(model.sampled) < 2 or not _filters_allow(filters, r):
        return None
    cp: Any = cvxpy
    dim2 = 2 * model.n_c
    X = cp.Variable((dim2, dim2), symmetric=True)
    cons: list[Any] = [X >> 1e-6 * np.eye(dim2), X << 1e9 * np.eye(dim2)]
    for XE, eta, etadot, maps in _pieces(model, filters):
        for XEdot in maps:
            vdot = XE.T @ X @ XEdot + XEdot.T @ X @ XE
            N = -(r * (XE.T @ X @ XE + eta) + vdot + etadot)
            cons.append(0.5 * (N + N.T) >> 0)
    prob = cp.Problem(cp.Minimize(0), cons)
    if solve_status(prob, CLARABEL_DEFAULTS) != "optimal" or X.value is None:
        return None
    M = 0.5 * (np.asarray(X.value, dtype=float) + np.asarray(X.value, dtype=float).T)
    return verify_sampled_mdt(model, filters, 0.0, [(M,)] * len(model.sampled), 1)


def verify_sampled_mdt(model: Model, filters: Sequence[SamplingMode], T: float,
                       X: Sequence[Sequence[Array]], solves: int = 0) -> SampledMdt | None:
    """The node matrices re-checked in floating point: X_p(tau_k) > 0, X_p(T) - X_q(0) >= 0, and the decay rate
    of S at every segment end and vertex, lambda_min(-(S-derivative form), S form) (generalised eigenvalues; it is
    the largest r with N >= 0). None when a condition fails or the rate is not positive."""
    nodes = len(X[0]) - 1
    if nodes == 0:
        # one X for every mode, no clock (_common): the claim is T = 0, and a switch keeps S exactly
        if T != 0.0 or any(len(Xp) != 1 or not np.array_equal(Xp[0], X[0][0]) for Xp in X):
            return None
    elif nodes < 1 or not T > 0:
        return None
    for Xp in X:
        for M in Xp:
            if float(np.linalg.eigvalsh(M)[0]) <= 0:
                return None
    for p, Xp in enumerate(X):
        for q, Xq in enumerate(X):
            if p != q and float(np.linalg.eigvalsh(0.5 * ((Xp[nodes] - Xq[0]) + (Xp[nodes] - Xq[0]).T))[0]) < 0:
                return None
    rate = math.inf
    dt = T / nodes if nodes else math.inf
    for (XE, eta, etadot, maps), Xp in zip(_pieces(model, filters), X, strict=True):
        pts = [(Xp[k + i], (Xp[k + 1] - Xp[k]) / dt) for k in range(nodes) for i in (0, 1)] + [(Xp[nodes], None)]
        for M, D in pts:
            Sform = XE.T @ M @ XE + eta
            for XEdot in maps:
                vdot = XE.T @ M @ XEdot + XEdot.T @ M @ XE + (0 if D is None else XE.T @ D @ XE)
                G = -(vdot + etadot)
                rate = min(rate, float(sla.eigh(0.5 * (G + G.T), 0.5 * (Sform + Sform.T), eigvals_only=True)[0]))
    if not rate > 0:
        return None
    return SampledMdt(T, rate, tuple(tuple(M for M in Xp) for Xp in X), solves)
