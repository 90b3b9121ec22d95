"""Time-regularised event triggering: continuous monitoring after a waiting time, one timer per channel.

The rule (docs/time_regularised.md), per active mode:

* sensor: while less than ``T`` has passed since its last transmission it does not send; afterwards it sends
  ``y`` (``y_d := y``) as soon as ``|y - y_d|^2 > sigma_o^2 |y|^2``;
* controller: the same with ``z``, ``z_d`` and ``sigma_c``, on its own timer;
* a switch of mode forces both transmissions (the paper's ``G_sw``) and restarts both timers.

Triggered transmissions of a channel are therefore at least ``T`` apart in every mode, by construction: ``T``
is the guaranteed minimum inter-event time of each channel (forced transmissions at switches counted apart).
With ``sigma = 0`` a channel sends exactly when its timer reaches ``T``; both timers restart at every switch,
so both channels then send every ``T`` after the last switch (periodic sampling with the clock restarted at
switches). With ``sigma > 0`` the timers drift apart; no clock is shared.

The certificate is a quadratic Lyapunov function ``V_p(v, s_o, s_c) = v' X_p(s_o, s_c) v`` on
``v = (x, e, d_y, d_z)`` that depends on both timers, bilinear on the cells of a uniform grid of
``[0, T]^2``. Every condition is affine in the flow matrix and multi-affine in the cell coordinates, so it
holds on a whole cell (edge) when it holds at the cell's corners (the edge's ends) and at the flow vertices
(docs/time_regularised.md §2). Nonlinear modes enter through their polytopic enclosures as in
docs/petc.md. Solver: cvxpy with Clarabel, status other than ``optimal`` counts as infeasible; every number
reported is recomputed from the matrices and multipliers alone (:func:`verify`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from certgen.bounds.petc import (
    PetcMode,
    RuleCertificate,
    RuleLmi,
    Verified,
    _blocks,
    _gen_lmax,
    _sym,
    search,
    trigger_forms,
)
from certgen.design.min_bound import CLARABEL_DEFAULTS, solve_status
from certgen.numeric import Array


@dataclass(frozen=True)
class TrRule:
    """The rule: waiting time ``T`` (s) and relative thresholds per mode (all zero: per-channel periodic)."""

    wait: float
    sigma_o: tuple[float, ...]
    sigma_c: tuple[float, ...]


@dataclass(frozen=True)
class TrCertificate(RuleCertificate[TrRule]):
    """:class:`certgen.bounds.petc.RuleCertificate` of a time-regularised rule: ``X[p]`` holds the node matrices
    ``X_p(i T / M, j T / M)`` in row-major order (index ``i (M + 1) + j``; ``i`` the output timer, ``j`` the input
    timer); ``tau[p]`` the ``6 M + 4`` multipliers in the order of :func:`multiplier_slots`; ``nodes`` is ``M``
    per timer."""


def multiplier_slots(M: int) -> list[tuple[str, int, int]]:
    """The multipliers of one mode, in storage order, as ``(condition, segment or node, end)``:

    * ``("flow_o", j, t)``: flow on the edge ``s_o = T``, input-timer segment ``j``, end ``t`` (cone ``Q_o <= 0``);
    * ``("flow_c", i, t)``: flow on the edge ``s_c = T`` (cone ``Q_c <= 0``);
    * ``("corner", 0, 0)``, ``("corner", 1, 0)``: the ``Q_o`` and ``Q_c`` multipliers at ``(T, T)``;
    * ``("send_o", j, 0)``: an output transmission at ``s_o = T``, input-timer node ``j`` (region ``Q_o >= 0``);
    * ``("send_c", i, 0)``: an input transmission at ``s_c = T``, output-timer node ``i``.
    """
    out = [("flow_o", j, t) for j in range(M) for t in (0, 1)]
    out += [("flow_c", i, t) for i in range(M) for t in (0, 1)]
    out += [("corner", 0, 0), ("corner", 1, 0)]
    out += [("send_o", j, 0) for j in range(M + 1)]
    out += [("send_c", i, 0) for i in range(M + 1)]
    return out


def _conditions(m: PetcMode, rule_p: tuple[float, float, float], Xp: Any, tau: Any, M: int) -> list[Any]:
    """The matrices that must be negative semidefinite for one mode (docs/time_regularised.md §2), written once
    for the SDP (cvxpy expressions) and for the verification (numpy arrays, where the rate is a generalised
    eigenvalue). Returns ``(matrix, X, flow)`` triples: for a flow condition ``matrix + a X``
    must be negative semidefinite; for a transmission ``matrix`` itself, with ``X = X(T, s)`` the
    matrix before the transmission."""
    T, so, sc = rule_p
    d = T / M
    Qo, Qc = trigger_forms(m, so, sc)
    b = _blocks(m)
    Ry, Rz = b["Ry"], b["Rz"]
    Fs = m.flow_vertices()

    def X(i: int, j: int) -> Any:
        return Xp[i * (M + 1) + j]

    out: list[Any] = []
    # interior cells, both timers running: corners of every cell
    for i in range(M):
        for j in range(M):
            for ti in (0, 1):
                for tj in (0, 1):
                    Xc = X(i + ti, j + tj)
                    Do = (X(i + 1, j + tj) - X(i, j + tj)) / d
                    Dc = (X(i + ti, j + 1) - X(i + ti, j)) / d
                    out += [(Do + Dc + F.T @ Xc + Xc @ F, Xc, True) for F in Fs]
    slot = {s: k for k, s in enumerate(multiplier_slots(M))}
    # the output timer has stopped at T: flow only while Q_o <= 0 (else the output is sent)
    for j in range(M):
        for t in (0, 1):
            Xc = X(M, j + t)
            Dc = (X(M, j + 1) - X(M, j)) / d
            k = slot[("flow_o", j, t)]
            out += [(Dc + F.T @ Xc + Xc @ F - tau[k] * Qo, Xc, True) for F in Fs]
    for i in range(M):
        for t in (0, 1):
            Xc = X(i + t, M)
            Do = (X(i + 1, M) - X(i, M)) / d
            k = slot[("flow_c", i, t)]
            out += [(Do + F.T @ Xc + Xc @ F - tau[k] * Qc, Xc, True) for F in Fs]
    Xc = X(M, M)
    ko, kc = slot[("corner", 0, 0)], slot[("corner", 1, 0)]
    out += [(F.T @ Xc + Xc @ F - tau[ko] * Qo - tau[kc] * Qc, Xc, True) for F in Fs]
    # transmissions: V(R v, 0, s) <= V(v, T, s) on the region where the channel sends
    for j in range(M + 1):
        out.append((Ry.T @ X(0, j) @ Ry - X(M, j) + tau[slot[("send_o", j, 0)]] * Qo, X(M, j), False))
    for i in range(M + 1):
        out.append((Rz.T @ X(i, 0) @ Rz - X(i, M) + tau[slot[("send_c", i, 0)]] * Qc, X(i, M), False))
    return out


class _TrLmi:
    """The feasibility SDP of docs/time_regularised.md §2, compiled once; ``a`` and ``mu`` are parameters."""

    def __init__(self, modes: Sequence[PetcMode], rule: TrRule, nodes: int, switches: bool = True) -> None:
        import cvxpy

        cp: Any = cvxpy
        M = nodes
        N = modes[0].dim
        self.a = cp.Parameter(nonneg=True)
        self.mu = cp.Parameter(nonneg=True)
        self.X = [[cp.Variable((N, N), symmetric=True) for _ in range((M + 1) ** 2)] for _ in modes]
        self.tau = [cp.Variable(len(multiplier_slots(M)), nonneg=True) for _ in modes]
        eye = np.eye(N)
        cons: list[Any] = []
        for p, m in enumerate(modes):
            cons += [Xn >> eye for Xn in self.X[p]]
            for c in _conditions(m, (rule.wait, rule.sigma_o[p], rule.sigma_c[p]), self.X[p], self.tau[p], M):
                lhs = c[0] + self.a * c[1] if c[2] else c[0]
                cons.append(-_sym(lhs) >> 0)
        if len(modes) > 1 and switches:
            for p, m in enumerate(modes):
                R = _blocks(m)["R"]
                for q in range(len(modes)):
                    if q != p:
                        # the switch restarts both timers: V_q(R v, 0, 0) <= mu V_p(v, s_o, s_c) at every node
                        cons += [_sym(self.mu * Xn - R.T @ self.X[q][0] @ R) >> 0 for Xn in self.X[p]]
        self.prob = cp.Problem(cp.Minimize(0), cons)
        self.solves = 0
        self.failed = 0

    def solve(self, a: float, mu: float) -> tuple[tuple[tuple[Array, ...], ...], tuple[Array, ...]] | None:
        self.a.value = a
        self.mu.value = mu
        self.solves += 1
        status = solve_status(self.prob, CLARABEL_DEFAULTS)
        if status != "optimal":
            self.failed += status == "failed"
            return None
        Xs = tuple(tuple(np.asarray(_sym(X.value), dtype=float) for X in row) for row in self.X)
        taus = tuple(np.maximum(np.asarray(t.value, dtype=float), 0.0) for t in self.tau)
        return Xs, taus


def verify(modes: Sequence[PetcMode], rule: TrRule, X: Sequence[Sequence[Array]], tau: Sequence[Array]) -> Verified:
    """Recompute the rate, the transmission gain, the switch gain and the ADT bound from ``X`` and ``tau``.

    The flow rate is ``-max`` over all flow conditions of ``lambda_max(N, X)`` (``N`` the condition without its
    ``aX`` term); ``kappa`` is the largest ``lambda_max(R'X(0, s)R + tau Q, X(T, s))`` over the transmission
    conditions; ``mu`` the largest ``lambda_max(R'X_q(0, 0)R, X_p(node))``. Each channel's triggered
    transmissions in a window of length ``t`` number at most ``t / T + 1``, so
    ``a = flow rate - 2 ln(max(kappa, 1)) / T`` and the bound is ``ln(max(mu, 1)) / a``
    (docs/time_regularised.md §3). Multipliers are clipped at 0.
    """
    M = math.isqrt(len(X[0])) - 1
    lam = -math.inf
    kappa = 0.0
    for p, m in enumerate(modes):
        t = np.maximum(np.asarray(tau[p], dtype=float), 0.0)
        for c in _conditions(m, (rule.wait, rule.sigma_o[p], rule.sigma_c[p]), X[p], t, M):
            if c[2]:
                lam = max(lam, _gen_lmax(c[0], c[1]))
            else:
                # on the sending region v'R'X(0, s)Rv <= v'(R'X(0, s)R + tau Q)v <= kappa V(v, T, s)
                kappa = max(kappa, _gen_lmax(c[0] + c[1], c[1]))
    mu = 0.0
    if len(modes) > 1:
        for p, m in enumerate(modes):
            R = _blocks(m)["R"]
            for q in range(len(modes)):
                if q != p:
                    for Xn in X[p]:
                        mu = max(mu, _gen_lmax(R.T @ X[q][0] @ R, Xn))
    flow_rate = -lam
    a = flow_rate - 2.0 * max(0.0, math.log(kappa)) / rule.wait if kappa > 0 else flow_rate
    if not (a > 0 and math.isfinite(a)):
        return Verified(flow_rate, kappa, mu, a, math.inf)
    bound = 0.0 if len(modes) == 1 else max(0.0, math.log(mu)) / a if mu > 0 else 0.0
    return Verified(flow_rate, kappa, mu, a, bound)


def certify_time_regularised(modes: Sequence[PetcMode], rule: TrRule, *, nodes: int = 3, rate_steps: int = 3,
                             fractions: Sequence[float] = (0.4, 0.7), ln_mu_tol: float = 0.1,
                             tau_a_max: float | None = None) -> TrCertificate:
    """Certify the time-regularised rule on the switched loop, with the smallest ADT bound the search finds.

    The search is the one of the fixed-rate rules (:func:`certgen.bounds.petc.search`): the largest flow rate
    per mode without the switch conditions, then the smallest switch gain at fractions of it.

    Parameters
    ----------
    modes : sequence of PetcMode
        Modes of equal dimensions (``certgen.bounds.petc.petc_modes``).
    rule : TrRule
        Waiting time and thresholds.
    nodes : int
        Grid segments per timer (the SDP has ``(nodes + 1)^2`` matrices per mode).
    rate_steps, fractions, ln_mu_tol, tau_a_max :
        As in :func:`certgen.bounds.petc.certify_petc`.

    Returns
    -------
    TrCertificate
    """
    t0 = time.perf_counter()
    if len({m.dim for m in modes}) != 1:
        raise ValueError("modes must share dimensions")
    if not (math.isfinite(rule.wait) and rule.wait > 0):
        raise ValueError(f"the waiting time must be positive and finite, got {rule.wait!r}")

    def make(idx: list[int], switches: bool) -> RuleLmi:
        sub = TrRule(rule.wait, tuple(rule.sigma_o[p] for p in idx), tuple(rule.sigma_c[p] for p in idx))
        return _TrLmi([modes[p] for p in idx], sub, nodes, switches=switches)

    def why(p: int) -> str:
        return (f"mode {modes[p].name}: no timer-dependent quadratic Lyapunov function at T = {rule.wait:.4g} s "
                f"(sigma_o = {rule.sigma_o[p]:.3g}, sigma_c = {rule.sigma_c[p]:.3g})")

    res = search(len(modes), make, lambda sol: verify(modes, rule, *sol), why, rate_steps=rate_steps,
                 fractions=fractions, ln_mu_tol=ln_mu_tol, tau_a_max=tau_a_max)
    return TrCertificate(res.ok, rule, nodes=nodes, seconds=time.perf_counter() - t0, **res.fields(len(modes)))
