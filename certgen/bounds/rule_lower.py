"""Lower bounds for a periodic rule's ADT bound: destabilising switching signals of its own sampled loop.

The loop of a periodic rule on linear modes is linear: between ticks ``v' = F_p v`` (held values constant), at a
tick both channels are sampled (``v := R v``), and a switch forces both transmissions (``v := R v``) without
restarting the clock (docs/petc.md §1). A two-mode periodic switching signal whose period is a whole number of
ticks, ``d_1 + d_2 = K h``, with the first switch at clock phase ``phi``, makes the loop periodic with that
period, and its monodromy (a product of exact matrix exponentials and resets) has spectral radius ``rho``. If
``rho > 1`` the loop diverges under that signal, so no certificate of this rule can claim ADT stability at
any ``tau_a`` for which the signal is admissible (docs/petc.md §7):

* for the spec's ``N0``: ``tau_a`` up to :func:`certgen.bounds.dwell.signal_adt` of the dwells (``min`` for
  ``N0 = 1``);
* for every ``N0`` (the rule's claim is N0-uniform): up to the average dwell ``(d_1 + d_2) / 2``, the limit of
  ``signal_adt`` as ``N0`` grows.

The search is a grid: dwells and phase in steps of ``h / sub``, periods up to ``L_max``. Evidence of a lower
bound is exact up to floating point (``rho > 1 + RHO_MARGIN``, recomputed by ``certgen verify`` in other
coordinates).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from certgen.bounds.dwell import signal_adt
from certgen.bounds.petc import PetcMode, _blocks
from certgen.numeric import Array

RHO_MARGIN = 1e-9


@dataclass(frozen=True)
class RuleWitness:
    """A switching signal that destabilises a periodic rule's loop: mode ``modes[k]`` for ``dwells[k]``
    (cyclically), the first switch at clock phase ``phase`` (time since the last tick)."""

    bound: float
    n0: float | None  # None: every N0 (the average dwell)
    modes: tuple[int, int]
    dwells: tuple[float, float]
    phase: float
    rho: float


def _advance(E: Sequence[Array], R: Array, phase: int, n: int, sub: int) -> tuple[Array, int]:
    """The flow of ``n`` grid steps from clock phase ``phase`` (in steps), the ticks' resets included."""
    M = np.eye(R.shape[0])
    ph = phase
    while n > 0:
        step = min(sub - ph, n)
        M = E[step] @ M
        ph += step
        n -= step
        if ph == sub:
            M = R @ M
            ph = 0
    return M, ph


def _flow_tables(modes: Sequence[PetcMode], h: float, sub: int, steps: int,
                 phases: int) -> tuple[Array, list[list[list[tuple[Array, int]]]]]:
    """``R`` and ``table[p][phase][n]``: the flow of ``n`` grid steps of ``h / sub`` in mode ``p`` from clock
    phase ``phase`` (in steps, ``phase < phases``), the ticks' resets included, and the phase reached."""
    if any(len(m.flow_vertices()) != 1 for m in modes):
        raise ValueError("the exact lower bound needs linear modes")
    R = _blocks(modes[0])["R"]
    dt = h / sub
    table: list[list[list[tuple[Array, int]]]] = []
    for m in modes:
        E = [sla.expm(m.flow_vertices()[0] * dt * j) for j in range(sub + 1)]
        rows = []
        for ph in range(phases):
            acc, cur, seq = np.eye(R.shape[0]), ph, [(np.eye(R.shape[0]), ph)]
            for _ in range(steps):
                step, cur = _advance(E, R, cur, 1, sub)
                acc = step @ acc
                seq.append((acc, cur))
            rows.append(seq)
        table.append(rows)
    return R, table


class _Best:
    """The largest admissible bound among the destabilising signals offered: for ``n0`` and for every N0."""

    def __init__(self, n0: float) -> None:
        self.n0 = n0
        self.best: dict[float | None, RuleWitness] = {}

    def offer(self, rho: float, d: tuple[float, float], pq: tuple[int, int], phase: float) -> None:
        if not rho > 1 + RHO_MARGIN:
            return
        for key, val in ((self.n0, signal_adt(d, self.n0)), (None, 0.5 * (d[0] + d[1]))):
            if key not in self.best or val > self.best[key].bound:
                self.best[key] = RuleWitness(val, key, pq, d, phase, float(rho))

    def witnesses(self) -> list[RuleWitness]:
        return [self.best[k] for k in (self.n0, None) if k in self.best]


def rule_lower_bounds(modes: Sequence[PetcMode], h: float, n0: float, L_max: float, *, sub: int = 4,
                      max_periods: int = 80) -> tuple[list[RuleWitness], int, float]:
    """The best destabilising two-mode signals found for the periodic rule at period ``h``.

    Parameters
    ----------
    modes : sequence of PetcMode
        Linear modes (one flow vertex each).
    h : float
        Tick period.
    n0 : float
        The spec's chatter bound.
    L_max : float
        Longest signal period tried (s); capped at ``max_periods`` ticks.
    sub : int
        Grid steps per tick for the dwells and the phase.

    Returns
    -------
    (witnesses, signals, seconds)
        At most two witnesses: the largest bound for ``n0`` and the largest for every N0 (``n0 = None``);
        the number of signals tried; the wall time.
    """
    t0 = time.perf_counter()
    dt = h / sub
    K_max = max(1, min(max_periods, math.ceil(L_max / h)))
    R, table = _flow_tables(modes, h, sub, K_max * sub, sub)
    best = _Best(n0)
    count = 0
    for p in range(len(modes)):
        for q in range(p + 1, len(modes)):
            for K in range(1, K_max + 1):
                L = K * sub
                mons, meta = [], []
                for n1 in range(1, L):
                    for ph in range(sub):
                        M1, ph1 = table[p][ph][n1]
                        M2, _ = table[q][ph1][L - n1]
                        mons.append(R @ M2 @ R @ M1)
                        meta.append((n1, ph))
                if not mons:
                    continue
                rhos = np.max(np.abs(np.linalg.eigvals(np.array(mons))), axis=1)
                count += len(mons)
                for (n1, ph), rho in zip(meta, rhos, strict=True):
                    best.offer(float(rho), (n1 * dt, (L - n1) * dt), (p, q), ph * dt)
    return best.witnesses(), count, time.perf_counter() - t0


def monodromy_rho(F: Sequence[Array], R: Array, h: float, modes: tuple[int, int], dwells: tuple[float, float],
                  phase: float, restart: bool = False) -> float:
    """Spectral radius of one period of the witness signal, by scipy ``expm`` on the exact event times (an
    independent path from the grid tables of :func:`rule_lower_bounds`); ``restart``: the clock restarts at each
    switch (:func:`restart_lower_bounds`)."""
    n = R.shape[0]
    M = np.eye(n)
    t_clock = phase  # time since the last tick
    for k in range(2):
        left = dwells[k]
        p = modes[k]
        while left > 1e-12 * h:
            step = min(h - t_clock, left)
            M = sla.expm(F[p] * step) @ M
            t_clock += step
            left -= step
            if t_clock >= h - 1e-12 * h:
                M = R @ M
                t_clock = 0.0
        M = R @ M
        if restart:
            t_clock = 0.0
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def restart_lower_bounds(modes: Sequence[PetcMode], h: float, n0: float, L_max: float, *, sub: int = 4,
                         max_steps: int = 160) -> tuple[list[RuleWitness], int, float]:
    """The same search for the periodic sampler whose clock restarts at each switch (docs/periodic_sampling.md):
    at a switch both channels are sampled and the next samples follow at ``h, 2h, ...`` after it, so any two
    dwells make a periodic loop; they run over a grid of ``h / sub`` up to ``min(L_max, max_steps h / sub)``
    each. Witnesses have ``phase = 0`` (the clock starts at the switch). Returns as :func:`rule_lower_bounds`."""
    t0 = time.perf_counter()
    dt = h / sub
    N = max(1, min(max_steps, math.ceil(L_max / dt)))
    R, table = _flow_tables(modes, h, sub, N, 1)  # the clock restarts at the switch: phase 0 only
    best = _Best(n0)
    count = 0
    for p in range(len(modes)):
        for q in range(p + 1, len(modes)):
            for n1 in range(1, N + 1):
                M1 = table[p][0][n1][0]
                mons = np.array([R @ table[q][0][n2][0] @ R @ M1 for n2 in range(1, N + 1)])
                rhos = np.max(np.abs(np.linalg.eigvals(mons)), axis=1)
                count += N
                for n2, rho in zip(range(1, N + 1), rhos, strict=True):
                    best.offer(float(rho), (n1 * dt, n2 * dt), (p, q), 0.0)
    return best.witnesses(), count, time.perf_counter() - t0
