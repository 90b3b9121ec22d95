"""Simulation of a fixed-rate rule (periodic or PETC) and the standard scenario (docs/petc.md §5).

Independent of the certificate's LMIs: each mode's own maps (plant, output, observer, controller) are
integrated between ticks with the held values constant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from certgen.bounds.petc import PetcRule
from certgen.bounds.time_regularised import TrRule
from certgen.numeric import Array

# --- simulation of the rule (independent of the LMIs: the raw maps of each mode) ---------------------


@dataclass(frozen=True)
class PetcRun:
    """Events of one simulated run: triggered transmission times per channel, forced ones, the final norm."""

    output_events: tuple[float, ...]
    input_events: tuple[float, ...]
    forced: int
    final_ratio: float  # |x(T)| / |x(0)|
    t_final: float
    final_state: tuple[float, ...] = ()  # (x, z) at t_final


def _segment(fn: Any, s: Array, ud: Array, yd: Array, dt: float, rtol: float, atol: float) -> Array:
    """(x, z) after ``dt`` with the held values constant: the mode's compiled flow (exact for a linear mode,
    CVODES otherwise), or a Python right-hand side under DOP853 for maps without one."""
    if fn.held is not None:
        return np.asarray(fn.held(s, ud, yd, dt, rtol, atol), dtype=float)
    from scipy.integrate import solve_ivp

    n = s.size // 2

    def rhs(_t: float, v: Array) -> Array:
        return np.concatenate([fn.f(v[:n], ud), fn.fo(v[n:], ud, yd)])

    sol = solve_ivp(rhs, (0.0, dt), s, method="DOP853", rtol=rtol, atol=atol)
    return np.asarray(sol.y[:, -1], dtype=float)


def _exceeds(v: Array, v_d: Array, sigma: float) -> bool:
    """The trigger test of every rule: ``|v - v_d|^2 > sigma^2 |v|^2`` (strict, as the emitted rules)."""
    return float(np.sum((v - v_d) ** 2)) > sigma ** 2 * float(np.sum(v ** 2))


def simulate_rule(fns: Sequence[Any], rule: PetcRule, x0: Array, z0: Array, switches: Sequence[tuple[float, int]],
                  t_final: float, *, rtol: float = 1e-9, atol: float = 1e-12, stop_ratio: float = 1e-6) -> PetcRun:
    """Simulate the loop under the rule with each mode's own maps (``SampledFunctions``: f, h, fo, k).

    ``switches`` lists ``(time, mode index)``; the first entry must be at time 0. Ticks are at ``k h``;
    a switch forces both transmissions. The run stops at ``t_final`` or once ``|x| <= stop_ratio |x0|``.
    """
    n = x0.size
    x, z = np.array(x0, dtype=float), np.array(z0, dtype=float)
    nx0 = float(np.linalg.norm(x)) or 1.0
    sw = sorted(switches)
    p = sw[0][1]
    fn = fns[p]
    yd = fn.h(x)
    zd = z.copy()
    out_ev: list[float] = []
    in_ev: list[float] = []
    forced = 0
    t = 0.0
    k = 1
    si = 1
    while t < t_final - 1e-12:
        t_tick = k * rule.h
        t_sw = sw[si][0] if si < len(sw) else math.inf
        t_next = min(t_tick, t_sw, t_final)
        ud = fn.k(zd)
        if t_next > t:
            s = _segment(fn, np.concatenate([x, z]), ud, yd, t_next - t, rtol, atol)
            x, z = s[:n].copy(), s[n:].copy()
        t = t_next
        if t_sw <= t_tick and t_sw < t_final:
            p = sw[si][1]
            fn = fns[p]
            si += 1
            yd, zd = fn.h(x), z.copy()
            forced += 1
            if t_sw == t_tick:
                k += 1
        elif t_tick <= t_final and t == t_tick:
            k += 1
            y = fn.h(x)
            if _exceeds(y, yd, rule.sigma_o[p]):
                yd = y
                out_ev.append(t)
            if _exceeds(z, zd, rule.sigma_c[p]):
                zd = z.copy()
                in_ev.append(t)
        if float(np.linalg.norm(x)) <= stop_ratio * nx0:
            break
    return PetcRun(tuple(out_ev), tuple(in_ev), forced, float(np.linalg.norm(x)) / nx0, t,
                   tuple(float(v) for v in np.concatenate([x, z])))


def simulate_time_regularised(fns: Sequence[Any], rule: TrRule, x0: Array, z0: Array,
                              switches: Sequence[tuple[float, int]], t_final: float, *, rtol: float = 1e-9,
                              atol: float = 1e-12, stop_ratio: float = 1e-6, steps_per_wait: int = 16) -> PetcRun:
    """Simulate the loop under a time-regularised rule (docs/time_regularised.md) with each mode's own maps.

    Each channel has its own timer, restarted at its transmissions and at switches. Once a timer has reached
    ``rule.wait`` its channel is monitored continuously: the flow is cut into steps of at most
    ``wait / steps_per_wait`` (and at timer arrivals and switches), and a step that ends with the condition
    ``|y - y_d|^2 > sigma_o^2 |y|^2`` (resp. on ``z``) violated is bisected to the first crossing (to ``1e-12``
    relative of the step; one crossing per step is assumed, so two inside one step are missed). Evidence, not
    part of the certificate.
    """
    n = x0.size
    T = rule.wait
    x, z = np.array(x0, dtype=float), np.array(z0, dtype=float)
    nx0 = float(np.linalg.norm(x)) or 1.0
    sw = sorted(switches)
    p = sw[0][1]
    fn = fns[p]
    yd, zd = fn.h(x), z.copy()
    out_ev: list[float] = []
    in_ev: list[float] = []
    forced = 0
    t, t_o, t_c = 0.0, 0.0, 0.0   # time, and the times of each channel's last transmission
    si = 1
    step = T / steps_per_wait

    def fires(xx: Array, zz: Array, ch: int) -> bool:
        return _exceeds(fn.h(xx), yd, rule.sigma_o[p]) if ch == 0 else _exceeds(zz, zd, rule.sigma_c[p])

    while t < t_final - 1e-12:
        t_sw = sw[si][0] if si < len(sw) else math.inf
        tol = 1e-12 * max(1.0, t)
        watching = [t - t_o >= T - tol, t - t_c >= T - tol]
        bounds = [t + step, t_sw, t_final]
        bounds += [tl + T for tl, w in ((t_o, watching[0]), (t_c, watching[1])) if not w]
        t_next = min(bounds)
        ud = fn.k(zd)
        s0 = np.concatenate([x, z])
        s1 = _segment(fn, s0, ud, yd, t_next - t, rtol, atol) if t_next > t else s0
        hits = [ch for ch in (0, 1) if watching[ch] and fires(s1[:n], s1[n:], ch)]
        if hits:
            lo, hi = 0.0, t_next - t
            s_hi = s1
            while hi - lo > 1e-12 * max(1.0, hi):
                mid = 0.5 * (lo + hi)
                sm = _segment(fn, s0, ud, yd, mid, rtol, atol)
                if any(fires(sm[:n], sm[n:], ch) for ch in hits):
                    hi, s_hi = mid, sm
                else:
                    lo = mid
            t = t + hi
            x, z = s_hi[:n].copy(), s_hi[n:].copy()
            for ch in hits:
                if fires(x, z, ch):
                    if ch == 0:
                        yd, t_o = fn.h(x), t
                        out_ev.append(t)
                    else:
                        zd, t_c = z.copy(), t
                        in_ev.append(t)
            continue
        x, z = s1[:n].copy(), s1[n:].copy()
        t = t_next
        if t == t_sw and t_sw < t_final:
            p = sw[si][1]
            fn = fns[p]
            si += 1
            yd, zd = fn.h(x), z.copy()
            t_o = t_c = t
            forced += 1
        else:
            # a timer that has just reached the wait: the condition is already checked at that instant
            for ch, tl in ((0, t_o), (1, t_c)):
                if not watching[ch] and t - tl >= T - tol and fires(x, z, ch):
                    if ch == 0:
                        yd, t_o = fn.h(x), t
                        out_ev.append(t)
                    else:
                        zd, t_c = z.copy(), t
                        in_ev.append(t)
        if float(np.linalg.norm(x)) <= stop_ratio * nx0:
            break
    return PetcRun(tuple(out_ev), tuple(in_ev), forced, float(np.linalg.norm(x)) / nx0, t,
                   tuple(float(v) for v in np.concatenate([x, z])))


#: the standard scenario's initial plant states: four points on the unit circle (observer at 0)
SCENARIO_ANGLES: tuple[float, ...] = (0.25 * math.pi, 0.75 * math.pi, 1.25 * math.pi, 1.75 * math.pi)
SCENARIO_HORIZON = 30.0
SETTLE_SKIP = 1.0  # inter-event statistics start after the first second (the transient from z0 = 0)
#: at most this many switches per run: a bound of 1e-4 s would otherwise mean 3e5 switches in 30 s, and any
#: slower signal is covered by the same ADT certificate
MAX_SWITCHES = 300


@dataclass(frozen=True)
class Scenario:
    """Communication of a rule over the standard scenario (all runs pooled)."""

    output_mean: float | None
    input_mean: float | None
    output_min: float | None
    input_min: float | None
    output_events: int
    input_events: int
    forced: int
    runs: int
    converged: bool


def _mean_gap(times: Sequence[float]) -> float | None:
    ts = [t for t in times if t >= SETTLE_SKIP]
    return (ts[-1] - ts[0]) / (len(ts) - 1) if len(ts) >= 2 else None


def _min_gap(times: Sequence[float]) -> float | None:
    return float(np.min(np.diff(times))) if len(times) >= 2 else None


def switching_signals(n_modes: int, tau_a: float, horizon: float, seed: int = 0) -> list[list[tuple[float, int]]]:
    """The scenario's switching signals: periodic at ``1.01 tau_a`` through the modes in order, and one random
    signal with every dwell >= ``1.01 tau_a`` (an exponential extra of mean half of it), so ADT with N0 = 1.
    The dwell is at least ``horizon / MAX_SWITCHES`` (simulation cost)."""
    if n_modes == 1 or not math.isfinite(tau_a):
        return [[(0.0, 0)]]
    dwell = max(1.01 * tau_a, horizon / MAX_SWITCHES)
    per = [(k * dwell, k % n_modes) for k in range(int(horizon / dwell) + 1)]
    rng = np.random.default_rng(seed)
    t, p, rnd = 0.0, 0, [(0.0, 0)]
    while True:
        t += dwell * (1.0 + float(rng.exponential(0.5)))
        if t >= horizon:
            break
        p = (p + 1 + int(rng.integers(0, n_modes - 1))) % n_modes
        rnd.append((t, p))
    return [per, rnd]


def scenario(fns: Sequence[Any], n: int, rule: PetcRule | TrRule, tau_a: float,
             horizon: float = SCENARIO_HORIZON) -> Scenario:
    """Run the rule from the four initial states under each switching signal of :func:`switching_signals`
    (pooled as :func:`pooled_scenario` says)."""

    def run(x0: Array, sig: list[tuple[float, int]]) -> PetcRun:
        return (simulate_rule(fns, rule, x0, np.zeros(n), sig, horizon) if isinstance(rule, PetcRule) else
                simulate_time_regularised(fns, rule, x0, np.zeros(n), sig, horizon))

    return pooled_scenario(run, len(fns), n, tau_a, horizon)


def pooled_scenario(run: Callable[[Array, list[tuple[float, int]]], PetcRun], n_modes: int, n: int, tau_a: float,
                    horizon: float = SCENARIO_HORIZON) -> Scenario:
    """The standard scenario (docs/petc.md §5) of any simulator ``run(x0, signal)``: x0 at the four
    SCENARIO_ANGLES on the unit circle (z0 = 0), under each switching signal of :func:`switching_signals`.

    Per signal, the mean inter-event time of a channel is the average over the four runs of
    ``(t_last - t_first) / (N - 1)`` over its triggered events after the first second; the worse signal counts.
    Minima are over all runs; event counts are totals.
    """
    means_o: list[float] = []
    means_i: list[float] = []
    mins_o: list[float] = []
    mins_i: list[float] = []
    n_o = n_i = forced = runs = 0
    converged = True
    for sig in switching_signals(n_modes, tau_a, horizon):
        go: list[float] = []
        gi: list[float] = []
        for ang in SCENARIO_ANGLES:
            x0 = np.zeros(n)
            x0[0] = math.cos(ang)
            if n > 1:
                x0[1] = math.sin(ang)
            r = run(x0, sig)
            runs += 1
            forced += r.forced
            n_o += len(r.output_events)
            n_i += len(r.input_events)
            converged = converged and r.final_ratio <= 1e-2
            for ev, g, mn in ((r.output_events, go, mins_o), (r.input_events, gi, mins_i)):
                mg = _mean_gap(ev)
                if mg is not None:
                    g.append(mg)
                m = _min_gap(ev)
                if m is not None:
                    mn.append(m)
        if go:
            means_o.append(float(np.mean(go)))
        if gi:
            means_i.append(float(np.mean(gi)))
    return Scenario(min(means_o) if means_o else None, min(means_i) if means_i else None,
                    min(mins_o) if mins_o else None, min(mins_i) if mins_i else None,
                    n_o, n_i, forced, runs, converged)


#: the simulated h* estimate of a nonlinear mode: start radius, periods per chunk, chunks, growth threshold
HSTAR_RADIUS = 1e-3
HSTAR_PERIODS = 8
HSTAR_CHUNK_T = 1.0
HSTAR_CHUNKS = 10
#: a period counts as stable when the loop shrinks by at least this log-factor per sampling period (a margin,
#: so that slow transients near h* do not pass for decay: the estimate errs low)
HSTAR_GROWTH = -1e-3
HSTAR_STEPS = 6


def hstar_growth(fn: Any, n: int, h: float, seed: int = 0) -> float:
    """Mean log growth per sampling period of one mode's loop, both channels sampled every h, from a state of norm
    HSTAR_RADIUS renormalised after each chunk of max(HSTAR_PERIODS, HSTAR_CHUNK_T / h) periods (the second half
    of the chunks counts). Chaining runs is exact: each run starts at a tick, where both channels are sampled
    anyway."""
    rng = np.random.default_rng(seed)
    s = rng.standard_normal(2 * n)
    s *= HSTAR_RADIUS / np.linalg.norm(s)
    rule = PetcRule(h, (0.0,), (0.0,))
    # a chunk lasts at least HSTAR_CHUNK_T, so that short periods also see the slow dynamics
    periods = max(HSTAR_PERIODS, math.ceil(HSTAR_CHUNK_T / h))
    logs = []
    for _ in range(HSTAR_CHUNKS):
        run = simulate_rule([fn], rule, s[:n], s[n:], [(0.0, 0)], periods * h, rtol=1e-7, atol=1e-14,
                            stop_ratio=0.0)
        end = np.array(run.final_state)
        ne = float(np.linalg.norm(end))
        if not (math.isfinite(ne) and ne > 0):
            return math.inf if not math.isfinite(ne) else -math.inf
        logs.append(math.log(ne / HSTAR_RADIUS) / periods)
        s = end * (HSTAR_RADIUS / ne)
    return float(np.mean(logs[HSTAR_CHUNKS // 2:]))


def hstar_estimate(fn: Any, n: int, h_first: float = 0.05, h_max: float = 10.0) -> float | None:
    """A simulated estimate of h*_p for one nonlinear mode: the largest period h at which the loop with both
    channels sampled every h shrinks near the origin (:func:`hstar_growth` <= HSTAR_GROWTH per period),
    found by doubling h from ``h_first`` to the first growing period, then HSTAR_STEPS bisection steps, with
    stability assumed monotone in h.

    Evidence, not a certificate: local behaviour near the origin (where sat is linear), a finite number of
    periods, and a search that assumes monotonicity (docs/periodic_sampling.md). None when ``h_first`` already
    grows or ``h_max`` still does not.
    """
    def stable(h: float) -> bool:
        return hstar_growth(fn, n, h) <= HSTAR_GROWTH

    if not stable(h_first):
        return None
    lo = h_first
    while stable(2 * lo):
        lo *= 2
        if lo > h_max:
            return None
    hi = 2 * lo
    for _ in range(HSTAR_STEPS):
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo
