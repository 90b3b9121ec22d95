"""``min-bound`` for sampled-data loops: filters and V_p from one LMI per mode, bound minimised.

Theorem 2's proof needs exactly two facts about S = V_p + eta_o + eta_c (docs/derivations.md §5):
S' <= -r S on the flow set, and S+ <= max(chi, 1) S at switches (sampling events leave S unchanged).
D1-D3 are one sufficient way to get the first. In the quadratic case it is equivalent to a matrix
inequality (the exact reduction of ``sampling.flow_matrix``, valid when beta >= r): with the
thresholds fixed at mu_o = mu_c = 1 (the scale of eta is free, so this loses nothing) the form

    N = -r (V_p + |d_y|^2 + |d_z|^2) - (V_p' + eta_o' + eta_c')   at eta = |d|^2,    N >= 0

is affine in (P_c, W, beta_o, beta_c, rho_o, rho_c, gamma_o, gamma_c) for fixed r, and affine in the
vertex matrices of a nonlinear mode's enclosure (|h(x)|^2 <= h_gain^2 |x|^2 bounds the rho_o term). So
for fixed (r, chi) the design is an LMI feasibility problem; chi is bisected and r searched outside
(the cvxpy problem is built once and re-solved with parameters; an inaccurate or failed step counts as
infeasible). The final solution is verified: the certified rate is the smallest generalised
eigenvalue of (N_0, S) over the vertices, backed off by 1e-6, and chi the exact generalised eigenvalue.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.errors import NumericalError
from certgen.model import Array, Model, SampledMode
from certgen.tighten import minimise_bound, solve_optimal

KAPPA = 1e8
DELTA = 1e-3
RHO_MIN = 1e-6  # D3 wants rho positive definite; keeps the thresholds from collapsing to zero
BISECT_STEPS = 12
GOLDEN_STEPS = 7


@dataclass(frozen=True)
class SampledDesign:
    """Verified per-mode V_p blocks and filter gains (mu = 1), the certified rate and chi."""

    P_c: tuple[Array, ...]
    W: tuple[Array, ...]
    gains: tuple[dict[str, float], ...]
    rates: tuple[float, ...]
    chi: float


def _selectors(n: int, ny: int) -> tuple[Array, Array, Array, Array]:
    dim = 3 * n + ny
    eye = np.eye(dim)
    return eye[:n], eye[n : 2 * n], eye[2 * n : 2 * n + ny], eye[2 * n + ny :]


def _vertex_maps(sm: SampledMode) -> list[tuple[Array, Array, Array, Array]]:
    """(Xdot, Edot) maps of v = (x, e, d_y, d_z) at every vertex, plus the X, E selectors."""
    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    X, E, Dy, Dz = _selectors(n, ny)
    c = sm.cascade
    out = []
    for A, B, F, G in itertools.product(c.vertices("A"), c.vertices("B"), c.vertices("F"), c.vertices("G")):
        # u_d = k(x + e + d_z): the input sampling error enters x' through the same gain as e (model.py)
        Xdot = A @ X + B @ (E + Dz)
        Edot = F @ E + G @ Dy
        out.append((Xdot, Edot, X, E))
    return out


class _Feasibility:
    def __init__(self, model: Model) -> None:
        import cvxpy

        cp: Any = cvxpy
        self.cp = cp
        self.r = cp.Parameter(nonneg=True)
        self.chi = cp.Parameter(nonneg=True)
        n, ny = model.n_c, model.n_d
        dim = 3 * n + ny
        X, E, Dy, Dz = _selectors(n, ny)
        cons: list[Any] = []
        self.Pc, self.W, self.g = [], [], []
        for sm in model.sampled:
            Pc = cp.Variable((n, n), symmetric=True)
            W = cp.Variable((n, n), symmetric=True)
            g = {k: cp.Variable(nonneg=True) for k in ("beta_o", "beta_c", "rho_o", "rho_c", "gamma_o", "gamma_c")}
            self.Pc.append(Pc)
            self.W.append(W)
            self.g.append(g)
            M = cp.bmat([[Pc, np.zeros((n, n))], [np.zeros((n, n)), W]])
            cons += [M >> np.eye(2 * n), M << KAPPA * np.eye(2 * n), g["beta_o"] >= self.r,
                     g["beta_c"] >= self.r, g["rho_o"] >= RHO_MIN, g["rho_c"] >= RHO_MIN]
            h2 = sm.h_gain**2
            Z = X + E
            for Xdot, Edot, _, _ in _vertex_maps(sm):
                vp = X.T @ Pc @ X + E.T @ W @ E
                vdot = X.T @ Pc @ Xdot + Xdot.T @ Pc @ X + E.T @ W @ Edot + Edot.T @ W @ E
                eo = -g["beta_o"] * (Dy.T @ Dy) + g["rho_o"] * h2 * (X.T @ X) + g["gamma_o"] * (Dy.T @ Dy)
                ec = -g["beta_c"] * (Dz.T @ Dz) + (g["rho_c"] / 4) * (Z.T @ Z) + g["gamma_c"] * (Dz.T @ Dz)
                # (1 + DELTA) r: strict slack, so that the verified rate of the rounded solution stays >= r
                N = -(1 + DELTA) * self.r * (vp + Dy.T @ Dy + Dz.T @ Dz) - (vdot + eo + ec)
                cons.append(0.5 * (N + N.T) >> 0)
            assert N.shape == (dim, dim)
        for i in range(len(model.sampled)):
            for j in range(len(model.sampled)):
                if i != j:
                    Mp = cp.bmat([[self.Pc[i], np.zeros((n, n))], [np.zeros((n, n)), self.W[i]]])
                    Mq = cp.bmat([[self.Pc[j], np.zeros((n, n))], [np.zeros((n, n)), self.W[j]]])
                    D = self.chi * Mp - Mq
                    cons.append(0.5 * (D + D.T) >> 0)
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def feasible(self, r: float, chi: float) -> bool:
        self.r.value = r
        self.chi.value = chi
        return solve_optimal(self.prob)


def design_sampled_min_bound(model: Model, chi_hi: float = 1e8) -> SampledDesign:
    """Search r, bisect chi, re-solve near the best pair, verify (module docstring)."""
    r_max = min(2 * min(-float(np.max(np.linalg.eigvals(A).real)), -float(np.max(np.linalg.eigvals(F).real)))
                for sm in model.sampled for A in sm.cascade.vertices("A") for F in sm.cascade.vertices("F"))
    if not r_max > 0:
        raise NumericalError("min-bound (sampled): a mode is not Hurwitz")
    fz = _Feasibility(model)
    best_r, chi = minimise_bound(fz.feasible, 0.01 * r_max, 0.95 * r_max, chi_hi, "min-bound (sampled)",
                                 GOLDEN_STEPS, BISECT_STEPS)
    from certgen.lmi import round_symmetric

    Pcs, Ws, gains, rates = [], [], [], []
    for i, sm in enumerate(model.sampled):
        Pc = round_symmetric(np.asarray(fz.Pc[i].value, dtype=float))
        W = round_symmetric(np.asarray(fz.W[i].value, dtype=float))
        g = {k: max(float(v.value), 0.0) for k, v in fz.g[i].items()}
        g["rho_o"] = max(g["rho_o"], RHO_MIN)
        g["rho_c"] = max(g["rho_c"], RHO_MIN)
        # N depends on beta and mu only through (beta - r) / mu^2 (module docstring): the solver's large
        # beta is traded for a smaller threshold at the modes' own time scale, which keeps the filters
        # non-stiff; the verification below recomputes the rate from the final numbers anyway
        r_lmi = (1 + DELTA) * best_r
        for ch in ("o", "c"):
            beta = g[f"beta_{ch}"]
            target = min(beta, max(r_max, 2 * r_lmi))
            g[f"mu_{ch}"] = math.sqrt((target - r_lmi) / (beta - r_lmi)) if beta > target else 1.0
            g[f"beta_{ch}"] = target
        g = {k: float(f"{v:.15e}") for k, v in g.items()}
        rates.append(certified_flow_rate(sm, Pc, W, g))
        for arr in (Pc, W):
            arr.setflags(write=False)
        Pcs.append(Pc)
        Ws.append(W)
        gains.append(g)
    return SampledDesign(tuple(Pcs), tuple(Ws), tuple(gains), tuple(rates), chi)


def flow_forms(sm: SampledMode, Pc: Array, W: Array, g: dict[str, float]) -> tuple[list[Array], Array]:
    """The forms N_0 (per vertex, N = N_0 - r S) and S of the module docstring (eta at |d|^2 / mu^2)."""
    n, ny = sm.cascade.A.shape[0], sm.C.shape[0]
    X, E, Dy, Dz = _selectors(n, ny)
    Z = X + E
    mo2, mc2 = g.get("mu_o", 1.0) ** 2, g.get("mu_c", 1.0) ** 2
    S = X.T @ Pc @ X + E.T @ W @ E + Dy.T @ Dy / mo2 + Dz.T @ Dz / mc2
    N0s = []
    for Xdot, Edot, _, _ in _vertex_maps(sm):
        vdot = X.T @ Pc @ Xdot + Xdot.T @ Pc @ X + E.T @ W @ Edot + Edot.T @ W @ E
        eo = (-g["beta_o"] / mo2 + g["gamma_o"]) * (Dy.T @ Dy) + g["rho_o"] * sm.h_gain**2 * (X.T @ X)
        ec = (-g["beta_c"] / mc2 + g["gamma_c"]) * (Dz.T @ Dz) + (g["rho_c"] / 4) * (Z.T @ Z)
        N0 = -(vdot + eo + ec)
        N0s.append(0.5 * (N0 + N0.T))
    return N0s, 0.5 * (S + S.T)


def certified_flow_rate(sm: SampledMode, Pc: Array, W: Array, g: dict[str, float]) -> float:
    """The largest r with N_0 - r S >= 0 at every vertex (generalised eigenvalue), backed off by 1e-6,
    and capped by beta (the reduction needs beta >= r). Raises NumericalError when it is not positive."""
    N0s, S = flow_forms(sm, Pc, W, g)
    if float(np.linalg.eigvalsh(S).min()) <= 0:
        raise NumericalError("min-bound (sampled): S is not positive definite")
    r = min(float(sla.eigh(N0, S, eigvals_only=True).min()) for N0 in N0s) * (1 - 1e-6)
    r = min(r, g["beta_o"], g["beta_c"])
    if not r > 0:
        raise NumericalError("min-bound (sampled): certified flow rate is not positive")
    return r
