"""Simulation stage: the hybrid closed loop of a certificate, with event detection and ADT switching.

Sampled-output-feedback specs (the hybrid system (eq:bigHybSys) of Section 4): per mode p, with the
maps of :func:`certgen.model.core.sampled_functions`,

    x' = f_p(x, k_p(z_d)),  z' = fo_p(z, k_p(z_d), h_p(x_d)),  x_d' = z_d' = 0,
    eta_o' = -beta_o eta_o + rho_o |y|^2 + gamma_o |y - y_d|^2,  eta_c' = -beta_c eta_c + rho_c |z|^2/4 +
    gamma_c |z - z_d|^2,   y = h_p(x), y_d = h_p(x_d),

flows until an event function crosses zero upwards (root finding inside ``solve_ivp``, terminal events):
``|y - y_d| - mu_o sqrt(eta_o)`` (G_y: x_d = x), ``|z - z_d| - mu_c sqrt(eta_c)`` (G_u: z_d = z), or the next
switch time (G_sw: p -> q, x_d = x, z_d = z, eta kept, tau -> tau - 1). Cascade specs flow
x' = A_p x + B_p e, e' = F_p e + G_p d and jump [x; e]+ = J [x; e] + E d (Model.jumps) at switches.

The timer of the hybrid ADT model is tau(0) = N0, tau' = 1/tau_a capped at N0, tau+ = tau - 1, and the
Lyapunov function of the proofs is evaluated along the solution (psi(s) = c s, so phi(s) = s^2):

    sampled:  W = exp(2 c0 zeta tau) (V_p(x, e) + eta_o + eta_c)^2,  zeta = (zeta* + lambda tau_a) / 2
    cascade:  W = exp(2 a zeta tau) V_p(x, e)^2,                      zeta = (zeta* + tau_a) / 2

with zeta* = sampling.zeta_star (sampled) or tau_a_bound (cascade). The certificate claims W' <= 0 on flows,
W+ = W at sampling jumps and W+ <= exp(-2 c (zeta - zeta*)) W at switches; :func:`w_checks` tests all three.

Output files (:func:`certgen.simulate.output.write_outputs`): ``trajectory.csv`` (columns in
``stats.json["columns"]``: t, j, mode,
the states, tau, V, W, and for sampled specs x_d, z_d, |y - y_d|, mu_o sqrt(eta_o), |z - z_d|,
mu_c sqrt(eta_c)); ``events.csv`` (t, j, kind, mode, lhs, rhs: every jump with its condition's two sides);
``stats.json``; ``sampling_errors.png`` (the paper's missing Figure), ``states.png``, ``lyapunov_W.png``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from certgen.certificate import Certificate, SamplingMode
from certgen.errors import NumericalError, SpecError
from certgen.model.core import CascadeMode, Model, SampledFunctions, build_model, nominal_model, sampled_functions
from certgen.numeric import Array
from certgen.simulate.exact import LinearFlow
from certgen.simulate.fixed_rate import SCENARIO_HORIZON, Scenario
from certgen.simulate.switching import (
    SwitchingSignal,
    SwitchLog,
    check_adt,
    periodic_signal,
    random_signal,
    signal_from_log,
)
from certgen.spec.load import LoadedSpec

if TYPE_CHECKING:
    from certgen.model.nonlinear import SymbolicMode

#: default tau_a: this factor above the certified bound
DEFAULT_TAU_FACTOR = 1.01
#: default horizon: this many periodic switches fit before t_final
DEFAULT_SWITCHES = 3
#: the default horizon runs until |state| <= CONVERGED |state(0)| (issue 17: a default run must show convergence)
CONVERGED = 1e-2
#: ... but grows to at most this multiple of the first horizon
HORIZON_GROWTH = 16.0


class SimulationError(NumericalError):
    """The simulation failed numerically (integrator failure, Zeno-like event bursts)."""


@dataclass(frozen=True)
class SimOptions:
    """Knobs of one simulation (defaults in brackets).

    Attributes
    ----------
    tau_a:
        ADT of the switching signal [1.01 x the certified bound].
    t_final:
        Horizon [just over 3 tau_a, so that periodic switching gives 3 switches, then, when the state has not
        decayed to ``CONVERGED`` = 1e-2 of its initial norm, doubled until it has (at most ``HORIZON_GROWTH``
        = 16 times the first horizon, and half the event budget); ``stats["horizon"]`` says which, and why a
        default run did not converge].
    switching:
        ``periodic`` | ``random`` | ``list`` (then ``switch_log`` is required).
    n0:
        Chatter bound N0 of the signal and the timer [the spec's dwell.N0].
    x0, z0:
        Initial plant state [ones] and observer state [zeros] (cascade: z0 is e(0) [ones]).
    eta0:
        Initial filter states (eta_o, eta_c) > 0 [the certificate's eta0_o, eta0_c].
    sampling:
        ``event`` (the certificate's rule) or ``periodic`` (both channels every ``period``, a baseline).
    disturbance:
        Cascade only: amplitude A of d_i(t) = A sin((i + 1) t) [0].
    max_events, max_rate:
        Zeno guard: abort after this many sampling events, or more than ``max_rate`` in a unit time window.
    origin_tol:
        The state "reached the origin" when |(x, z)| (cascade |(x, e)|) drops below this.
    w_rtol:
        Relative tolerance of the W checks.
    integrator:
        ``exact`` [default]: linear modes of sampled specs flow by their exact Taylor/exponential maps with
        event times from the closed-form triggers (:mod:`certgen.simulate.exact`); nonlinear modes still by
        the Dormand-Prince 5(4) of :func:`_flow`. ``rk45``: every flow by :func:`_flow` (the reference path,
        kept for cross-checks). Cascade specs always use :func:`_flow`.
    rtol, atol:
        Integration tolerances; ``atol`` is scaled by the current size of the state (|(x, z)| for x and z,
        eta itself for each filter state) at the start of each flow interval, so that accuracy does not
        degrade as the solution decays (the event pattern of homogeneous loops is scale invariant, and
        eta ~ |x|^2 would otherwise fall below a fixed atol long before x does).
    """

    tau_a: float | None = None
    t_final: float | None = None
    switching: str = "periodic"
    n0: float | None = None
    seed: int = 0
    switch_log: SwitchLog | None = None
    x0: tuple[float, ...] | None = None
    z0: tuple[float, ...] | None = None
    eta0: tuple[float, float] | None = None
    sampling: str = "event"
    period: float | None = None
    disturbance: float = 0.0
    rtol: float = 1e-8
    atol: float = 1e-12
    max_events: int = 100_000
    max_rate: float = 10_000.0
    origin_tol: float = 1e-3
    w_rtol: float = 1e-6
    integrator: str = "exact"


@dataclass(frozen=True)
class Event:
    """One jump: ``kind`` is sample_o, sample_c, periodic or switch; lhs >= rhs is its condition
    (sampling: |y - y_d| vs mu_o sqrt(eta_o) or |z - z_d| vs mu_c sqrt(eta_c); switch: tau(t^-) vs 1)."""

    t: float
    j: int
    kind: str
    mode: str
    lhs: float
    rhs: float
    to: str = ""


@dataclass(frozen=True)
class WCheck:
    """Worst observed violations of the certificate's claims on W along the recorded samples."""

    flow_worst: float  # max (W_{k+1} - W_k) / W_k over consecutive flow samples (<= w_rtol expected)
    flow_at: tuple[float, int]
    sample_worst: float  # max |W+ - W| / W over sampling jumps
    sample_at: tuple[float, int]
    switch_worst: float  # max W+ / (factor W) - 1 over switches (<= w_rtol expected)
    switch_at: tuple[float, int]
    factor: float  # exp(-2 c (zeta - zeta*))
    zeta: float
    zeta_star: float
    ok: bool
    applicable: bool
    note: str


@dataclass(frozen=True)
class SimResult:
    """A simulated hybrid solution: samples (t, j) with named columns, the jumps, and what was checked."""

    kind: str
    spec_name: str
    mode_names: tuple[str, ...]
    columns: tuple[str, ...]
    data: Array  # shape (samples, len(columns)); rows at a jump time appear before (j) and after (j + 1)
    events: tuple[Event, ...]
    signal: SwitchingSignal
    tau_a: float
    tau_a_bound: float | None
    covered: bool
    coverage: str
    options: SimOptions
    w_check: WCheck
    stats: dict[str, object] = field(default_factory=dict)

    def col(self, name: str) -> Array:
        return np.asarray(self.data[:, self.columns.index(name)])


# --- setup ----------------------------------------------------------------------------------------


def _coverage(cert: Certificate, tau_a: float, sig: SwitchingSignal, adt_ok: bool, sampling: str) -> tuple[bool, str]:
    bound = cert.tau_a_bound
    if cert.verdict != "certified" or bound is None:
        return False, "NOT COVERED: the spec is not certified, so no claim is made about this run"
    if not tau_a > bound:
        return False, (f"NOT COVERED by the certificate: tau_a = {tau_a:.6g} is not above the certified bound "
                       f"{bound:.6g}; the W checks below are for information only")
    if not adt_ok:
        return False, (f"NOT COVERED: the switching signal violates the ADT definition for tau_a = {tau_a:.6g}, "
                       f"N0 = {sig.n0:g}")
    if sampling != "event":
        return False, "NOT COVERED: periodic sampling is a baseline; the certificate covers the event rule only"
    # a cascade has no sampling, so no event rule to name
    rule = ", event rule" if cert.kind == "sampled-output-feedback" else ""
    return True, f"covered by the certificate: tau_a = {tau_a:.6g} > bound {bound:.6g}, ADT signal{rule}"


def _regional_start(cert: Certificate, model: Model, opt: SimOptions, first: int) -> SimOptions:
    """For a regional certificate without a given initial state: the default direction (x0 = ones; e0 = ones,
    resp. z0 = 0) scaled into the certified initial set, V(x0, e0) = level/2 (cascade) or level/4 (sampled,
    whose filter states start at most at level/4 each), so that the default run is one the certificate covers."""
    import dataclasses

    if cert.region is None or opt.x0 is not None or opt.z0 is not None:
        return opt
    m = cert.modes[first]
    Pc, Po = np.array(m.P_c), np.array(m.P_o)
    nc, no = len(Pc), len(Po)
    sampled = model.kind != "cascade"
    x = np.ones(nc)
    e = -x if sampled else np.ones(no)  # sampled: z0 = 0, so e0 = z0 - x0
    v = float(x @ Pc @ x + m.weight * e @ Po @ e)
    target = cert.region.initial_level * (0.25 if sampled else 0.5)
    scale = math.sqrt(target / v) if v > 0 else 1.0
    x0 = tuple(float(t) for t in scale * x)
    z0 = tuple(0.0 for _ in range(nc)) if sampled else tuple(float(t) for t in scale * e)
    return dataclasses.replace(opt, x0=x0, z0=z0)


def _resolve(cert: Certificate, model: Model, opt: SimOptions) -> tuple[float, float, float]:
    bound = cert.tau_a_bound
    # the certified decay rate of the Lyapunov function the bound rests on (lambda c0, or a)
    if cert.sampling is not None:
        rate = cert.sampling.lambda_ * cert.sampling.c0
    else:
        rate = cert.a if cert.a is not None else 0.0
    rate = rate if math.isfinite(rate) and rate > 0 else 1.0
    tau_a = opt.tau_a
    if tau_a is None:
        if bound is None:
            raise SpecError("--tau-a", "the certificate has no ADT bound; give --tau-a explicitly")
        # just above the bound, but not below a tenth of the decay time: a bound of 1e-4 s would otherwise
        # mean 10^5 switches before the state has decayed at all (any tau_a above the bound is covered)
        tau_a = max(DEFAULT_TAU_FACTOR * bound, 0.1 / rate) if bound > 0 else 1.0
    if not (math.isfinite(tau_a) and tau_a > 0):
        raise SpecError("--tau-a", f"must be a positive number; got {tau_a!r}")
    n0 = cert.N0 if opt.n0 is None else opt.n0
    if not (math.isfinite(n0) and n0 >= 1):
        raise SpecError("--n0", f"must be >= 1; got {n0!r}")
    # long enough for DEFAULT_SWITCHES switches and for the certified decay of S by e^-5
    t_final = opt.t_final if opt.t_final is not None else max((DEFAULT_SWITCHES + 0.5) * tau_a, 5.0 / rate)
    if not (math.isfinite(t_final) and t_final > 0):
        raise SpecError("--t-final", f"must be a positive number; got {t_final!r}")
    if opt.sampling not in ("event", "periodic"):
        raise SpecError("sampling", f"expected event or periodic; got {opt.sampling!r}")
    if opt.integrator not in ("exact", "rk45"):
        raise SpecError("integrator", f"expected exact or rk45; got {opt.integrator!r}")
    if opt.sampling == "periodic" and not (opt.period is not None and opt.period > 0):
        raise SpecError("period", "periodic sampling needs a positive period")
    return tau_a, n0, t_final


def build_signal(model: Model, opt: SimOptions, tau_a: float, n0: float, t_final: float) -> SwitchingSignal:
    """The switching signal the options ask for (SpecError on bad input)."""
    names = model.mode_names
    if opt.switching == "periodic":
        return periodic_signal(len(names), tau_a, n0, t_final)
    if opt.switching == "random":
        return random_signal(len(names), tau_a, n0, t_final, seed=opt.seed)
    if opt.switching == "list":
        if opt.switch_log is None:
            raise SpecError("--switch-list", "--switching list needs --switch-list FILE (CSV time,mode)")
        return signal_from_log(opt.switch_log, names, tau_a, n0, t_final)
    raise SpecError("--switching", f"expected periodic, random or list; got {opt.switching!r}")


def _vec(v: tuple[float, ...] | None, n: int, default: float, what: str) -> Array:
    if v is None:
        return np.full(n, default)
    a = np.array(v, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise SpecError(what, f"expected {n} finite numbers; got {list(v)}")
    return a


def _sampled_rhs(fn: SampledFunctions, g: SamplingMode, n: int, u: Array, yd: Array,
                 zd: Array) -> Callable[[float, Array], Array]:
    """The flow map of (x, z, eta_o, eta_c) for the held u_d = k_p(z_d) and y_d = h_p(x_d)."""

    def rhs(_t: float, s: Array) -> Array:
        x, z = s[:n], s[n:2 * n]
        y = fn.h(x)
        dy, dz = y - yd, z - zd
        out = np.empty_like(s)
        out[:n] = fn.f(x, u)
        out[n:2 * n] = fn.fo(z, u, yd)
        out[2 * n] = -g.beta_o * s[2 * n] + g.rho_o * np.dot(y, y) + g.gamma_o * np.dot(dy, dy)
        out[2 * n + 1] = -g.beta_c * s[2 * n + 1] + g.rho_c * np.dot(z, z) / 4 + g.gamma_c * np.dot(dz, dz)
        return out

    return rhs


def _sampled_events(fn: SampledFunctions, g: SamplingMode, n: int, yd: Array,
                    zd: Array) -> list[Callable[[float, Array], float]]:
    """|y - y_d| - mu_o sqrt(eta_o) and |z - z_d| - mu_c sqrt(eta_c): the jump sets D_y and D_u."""

    def ev_o(_t: float, s: Array) -> float:
        return _norm(fn.h(s[:n]) - yd) - g.mu_o * math.sqrt(max(float(s[2 * n]), 0.0))

    def ev_c(_t: float, s: Array) -> float:
        return _norm(s[n:2 * n] - zd) - g.mu_c * math.sqrt(max(float(s[2 * n + 1]), 0.0))

    return [ev_o, ev_c]


class _Guard:
    """Zeno guard: counts sampling events in total and in a sliding unit-time window."""

    def __init__(self, max_events: int, max_rate: float) -> None:
        self.max_events, self.max_rate = max_events, max_rate
        self.total = 0
        self.window: deque[float] = deque()
        self.worst_burst = 0

    def add(self, t: float) -> None:
        self.total += 1
        self.window.append(t)
        while self.window and self.window[0] <= t - 1.0:
            self.window.popleft()
        self.worst_burst = max(self.worst_burst, len(self.window))
        if self.total > self.max_events:
            raise SimulationError(f"more than {self.max_events} sampling events by t = {t:.6g}; aborted "
                                  "(raise max_events, or shorten --t-final)")
        if len(self.window) > self.max_rate:
            raise SimulationError(f"more than {self.max_rate:g} sampling events in the unit window "
                                  f"({t - 1:.6g}, {t:.6g}]: Zeno-like behaviour; aborted")


@dataclass
class _Flow:
    """One flow interval: the accepted steps, and which event functions fired at its end (if any)."""

    t: Array
    y: Array  # shape (dim, len(t))
    fired: list[int]
    step: float  # largest accepted step, the first-step guess of the next interval


def _rms(v: Array) -> float:
    return float(np.sqrt(np.dot(v, v) / v.size))


def _scaled_atol(s: Array, atol: float, n_filters: int) -> Array:
    """Per-component absolute tolerance: ``atol`` times |state| for the states, times eta for each filter."""
    m = s.size - n_filters
    out = np.empty(s.size)
    out[:m] = atol * max(float(np.linalg.norm(s[:m])), 1e-300)
    out[m:] = atol * np.maximum(np.abs(s[m:]), 1e-300)
    return out


#: (y, f(y), h) -> (the six later stages k_1..k_6 of one Dormand-Prince step as rows, y_new); k_6 = f(y_new)
Stages = Callable[[Array, Array, float], tuple[Array, Array]]


_STAGES_MEMO: dict[tuple[str, int], Any] = {}


def compiled_stages(sym: SymbolicMode, n: int) -> Callable[[Array], Stages]:
    """The stages of one Dormand-Prince 5(4) step of a nonlinear sampled mode's flow, (x, z, eta_o, eta_c) with
    u_d, y_d, z_d held (the map of :func:`_sampled_rhs`), as one casadi Function built from the parsed expressions:
    one call per step instead of six right-hand sides of three casadi calls each. Returns ``bind(p)`` with
    p = (u_d, y_d, z_d, beta_o, rho_o, gamma_o, beta_c, rho_c, gamma_c). The same tableau and formulas as
    :func:`flow`'s own stages, evaluated in casadi's order of operations (equal up to rounding)."""
    key = (repr(sym), n)
    if key not in _STAGES_MEMO:
        import casadi as ca
        from scipy.integrate import RK45

        from certgen.model.flows import held_map
        from certgen.model.nonlinear import casadi_vector

        nu, ny, dim = sym.nu, sym.ny, 2 * n + 2
        y, f0, h = ca.SX.sym("y", dim), ca.SX.sym("f0", dim), ca.SX.sym("h")
        p = ca.SX.sym("p", nu + ny + n + 6)
        u, yd, zd = p[:nu], p[nu:nu + ny], p[nu + ny:nu + ny + n]
        bo, ro, go, bc, rc, gc = (p[nu + ny + n + i] for i in range(6))

        def rhs(st: Any) -> Any:
            x, z = st[:n], st[n:2 * n]
            yv = casadi_vector(sym.h, {s_: x[i] for i, s_ in enumerate(sym.xs)})
            dy, dz = yv - yd, z - zd
            return ca.vertcat(held_map(sym, x, z, u, yd),
                              -bo * st[2 * n] + ro * ca.dot(yv, yv) + go * ca.dot(dy, dy),
                              -bc * st[2 * n + 1] + rc * ca.dot(z, z) / 4 + gc * ca.dot(dz, dz))

        A, B = RK45.A, RK45.B
        ks = [f0]
        for i in range(1, 6):
            ks.append(rhs(y + h * sum(float(A[i, j]) * ks[j] for j in range(i) if A[i, j] != 0)))
        y_new = y + h * sum(float(B[j]) * ks[j] for j in range(6) if B[j] != 0)
        ks.append(rhs(y_new))
        _STAGES_MEMO[key] = ca.Function("dp_stages", [y, f0, h, p], [ca.horzcat(*ks[1:]).T, y_new])
    fn = _STAGES_MEMO[key]

    def bind(params: Array) -> Stages:
        def stages(y0: Array, f: Array, step: float) -> tuple[Array, Array]:
            K, y1 = fn(y0, f, step, params)
            return np.asarray(K, dtype=float), np.asarray(y1, dtype=float).ravel()

        return stages

    return bind


def flow(rhs: Callable[[float, Array], Array], t0: float, t1: float, s0: Array, opt: SimOptions,
          events: list[Callable[[float, Array], float]], max_step: float, first_step: float | None,
          n_filters: int = 0, stages: Stages | None = None) -> _Flow:
    """Integrate from t0 until t1 or the first upward zero crossing of an event function.

    Dormand-Prince 5(4) with scipy's tableau and step-size control (``scipy.integrate.RK45``) and, like
    ``solve_ivp(..., events=...)`` with terminal direction +1 events, a sign test between accepted steps
    and Brent's method (to 4 eps) on the step's quartic dense output. Written out because flows between
    two sampling events are often a single step: solver set-up and the initial-step heuristic of
    ``solve_ivp`` would dominate, so the step size carries over from one flow interval to the next.
    ``stages`` (:func:`compiled_stages`, autonomous right-hand sides) computes a step's six later stages in one
    call; ``rhs`` still gives the first.
    """
    from scipy.integrate import RK45
    from scipy.optimize import brentq

    tab_a, tab_b, tab_c, tab_e, tab_p = RK45.A, RK45.B, RK45.C, RK45.E, RK45.P
    rtol, eps = opt.rtol, float(np.finfo(float).eps)
    atol = _scaled_atol(s0, opt.atol, n_filters)
    t, y = t0, np.array(s0, dtype=float)
    f = rhs(t, y)
    k = np.empty((7, y.size))
    if first_step:
        h = first_step
    else:
        scale = atol + np.abs(y) * rtol
        d0, d1 = _rms(y / scale), _rms(f / scale)
        h = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    g_old = [ev(t, y) for ev in events]
    ts, ys, big = [t], [y], 0.0
    while t < t1:
        if t1 - t <= 10 * eps * max(1.0, abs(t)):
            # a remainder of rounding size (switch times are sums of floats): the state cannot move over it
            ts.append(t1)
            ys.append(y)
            break
        h = min(h, max_step, t1 - t)
        rejected = False
        while True:
            if h < 10 * eps * max(1.0, abs(t)):
                raise SimulationError(f"integration failed at t = {t:.9g}: step size below machine precision")
            k[0] = f
            t_new = t + h if t + h < t1 else t1
            if stages is not None:
                k[1:], y_new = stages(y, f, h)
                f_new = k[6].copy()
            else:
                for i in range(1, 6):
                    k[i] = rhs(t + tab_c[i] * h, y + h * (k[:i].T @ tab_a[i, :i]))
                y_new = y + h * (k[:6].T @ tab_b)
                f_new = rhs(t_new, y_new)
                k[6] = f_new
            err = _rms(h * (k.T @ tab_e) / (atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol))
            if not np.isfinite(err):
                raise SimulationError(f"the state is not finite after t = {t:.9g} (blow-up)")
            if err < 1:
                factor = 10.0 if err == 0 else min(10.0, 0.9 * err ** -0.2)
                break
            h *= max(0.2, 0.9 * err ** -0.2)
            rejected = True
        g_new = [ev(t_new, y_new) for ev in events]
        crossed = [i for i, (a, b) in enumerate(zip(g_old, g_new, strict=True)) if a < 0 <= b]
        big = max(big, h)
        if crossed:
            q = k.T @ tab_p
            t_old, y_old, step = t, y, h

            def dense(tt: float, q: Array = q, t_old: float = t_old, y_old: Array = y_old, step: float = step) -> Array:
                x = (tt - t_old) / step
                return np.asarray(y_old + step * (q @ np.array([x, x * x, x**3, x**4])), dtype=float)

            roots = {i: brentq(lambda tt, i=i: events[i](tt, dense(tt)), t_old, t_new, xtol=4 * eps, rtol=4 * eps)
                     for i in crossed}
            t_ev = min(roots.values())
            ts.append(t_ev)
            ys.append(dense(t_ev))
            return _Flow(np.array(ts), np.array(ys).T, [i for i, r in roots.items() if r == t_ev], big)
        t, y, f, g_old = t_new, y_new, f_new, g_new
        ts.append(t)
        ys.append(y)
        h *= min(1.0, factor) if rejected else factor
    return _Flow(np.array(ts), np.array(ys).T, [], big)


def _exact_flow(lf: LinearFlow, t0: float, t1: float, s0: Array, xd: Array, zd: Array, events: bool) -> _Flow:
    """Flow of a linear sampled mode from t0 until t1 or the first upward crossing of a trigger, by the exact
    maps of :class:`certgen.simulate.exact.LinearFlow` (steps of at most ``lf.h_max``; every crossing inside
    a step is bracketed, see that module)."""
    eps = float(np.finfo(float).eps)
    n = lf.n
    v = np.concatenate([s0[:n] - xd, s0[n:2 * n] - zd, xd, zd])
    eta = np.array(s0[2 * n:2 * n + 2], dtype=float)
    t = t0
    ts, ys = [t], [np.array(s0, dtype=float)]
    while t < t1:
        if t1 - t <= 10 * eps * max(1.0, abs(t)):
            ts.append(t1)
            ys.append(ys[-1])
            break
        last = t1 - t <= lf.h_max
        h = t1 - t if last else lf.h_max
        step, fired, v, eta = lf.step(v, eta, h, events, 4 * eps * max(1.0, abs(t)))
        y = np.concatenate((v[:n] + xd, v[n:2 * n] + zd, eta))
        if not np.all(np.isfinite(y)):
            raise SimulationError(f"the state is not finite after t = {t:.9g} (blow-up)")
        t = t + step if (fired or not last) else t1
        ts.append(t)
        ys.append(y)
        if fired:
            return _Flow(np.array(ts), np.array(ys).T, fired, 0.0)
    return _Flow(np.array(ts), np.array(ys).T, [], 0.0)


# --- the two hybrid loops -------------------------------------------------------------------------


@dataclass
class _Seg:
    t: Array
    y: Array  # states, shape (dim, len(t))
    j: int
    p: int
    tau: Array
    xd: Array | None = None
    zd: Array | None = None


def _norm(v: Array) -> float:
    return float(np.sqrt(np.dot(v, v)))


def _run_sampled(model: Model, cert: Certificate, opt: SimOptions, sig: SwitchingSignal, t_final: float,
                 progress: Callable[[float, float], None] | None) -> tuple[list[_Seg], list[Event], _Guard]:
    assert cert.sampling is not None
    n = model.n_c
    names = model.mode_names
    gains = {m.name: m for m in cert.sampling.modes}
    modes = [gains[nm] for nm in names]
    fns = [sampled_functions(sm) for sm in model.sampled]
    x0 = _vec(opt.x0, n, 1.0, "x0")
    z0 = _vec(opt.z0, n, 0.0, "z0")
    g0 = modes[sig.initial]
    eta0 = opt.eta0 if opt.eta0 is not None else (g0.eta0_o, g0.eta0_c)
    if len(eta0) != 2 or not all(math.isfinite(v) and v > 0 for v in eta0):
        raise SpecError("eta0", f"expected two positive numbers; got {eta0!r}")
    state = np.concatenate([x0, z0, np.array(eta0, dtype=float)])
    xd, zd = x0.copy(), z0.copy()
    t, j, p, tau, k_sw = 0.0, 0, sig.initial, sig.n0, 0
    segs: list[_Seg] = []
    events: list[Event] = []
    guard = _Guard(opt.max_events, opt.max_rate)
    period = opt.period if opt.sampling == "periodic" else None
    n_sample = 1  # periodic baseline: the k-th sample at k * period (no drift from repeated addition)
    next_sample = period if period is not None else math.inf
    max_step = t_final / 2000
    h_guess: float | None = None
    exact: list[LinearFlow | None] = [None] * len(names)
    compiled: list[Callable[[Array], Stages] | None] = [None] * len(names)
    if opt.integrator == "exact":
        for i, sm in enumerate(model.sampled):
            if sm.linear is not None:
                lin = sm.linear
                exact[i] = LinearFlow(lin.A, lin.B, lin.C, lin.L, lin.K, modes[i], max_step)
            elif sm.symbolic is not None:
                compiled[i] = compiled_stages(sm.symbolic, n)

    def conditions(s: Array) -> tuple[float, float, float, float]:
        fn, g = fns[p], modes[p]
        lo = _norm(fn.h(s[:n]) - fn.h(xd))
        lc = _norm(s[n:2 * n] - zd)
        return lo, g.mu_o * math.sqrt(max(s[2 * n], 0.0)), lc, g.mu_c * math.sqrt(max(s[2 * n + 1], 0.0))

    while True:
        t_sw = sig.times[k_sw] if k_sw < len(sig.times) else math.inf
        t_end = min(t_sw, t_final, next_sample)
        fired: list[int] = []
        if t_end > t:
            fn, g = fns[p], modes[p]
            u, yd, zd_now = fn.k(zd), fn.h(xd), zd

            lf = exact[p]
            if lf is not None:
                fl = _exact_flow(lf, t, t_end, state, xd, zd, period is None)
            else:
                rhs = _sampled_rhs(fn, g, n, u, yd, zd_now)
                evs = _sampled_events(fn, g, n, yd, zd_now) if period is None else []
                cs = compiled[p]
                st = None if cs is None else cs(np.concatenate([u, yd, zd_now, [g.beta_o, g.rho_o, g.gamma_o,
                                                                                g.beta_c, g.rho_c, g.gamma_c]]))
                fl = flow(rhs, t, t_end, state, opt, evs, max_step, h_guess, n_filters=2, stages=st)
            ts, ys, h_guess = fl.t, fl.y, fl.step or h_guess
            segs.append(_Seg(ts, ys, j, p, np.minimum(sig.n0, tau + (ts - t) / sig.tau_a), xd.copy(), zd.copy()))
            tau = min(sig.n0, tau + (ts[-1] - t) / sig.tau_a)
            t, state = float(ts[-1]), ys[:, -1].copy()
            fired = fl.fired
            if progress is not None:
                progress(t, t_final)
        if period is None:
            # a channel already at (or past) its threshold is in D too; the event search only sees sign changes
            lo, ro, lc, rc = conditions(state)
            fired = sorted(set(fired) | {i for i, (a, b) in enumerate(((lo, ro), (lc, rc))) if a >= b})
            for i in fired:
                lhs, rhs_v = (lo, ro) if i == 0 else (lc, rc)
                events.append(Event(t, j, "sample_o" if i == 0 else "sample_c", names[p], lhs, rhs_v))
                guard.add(t)
                if i == 0:
                    xd = state[:n].copy()
                else:
                    zd = state[n:2 * n].copy()
                j += 1
            if fired:
                continue
        elif t >= next_sample and t < t_final:
            lo, _, lc, _ = conditions(state)
            events.append(Event(t, j, "periodic", names[p], lo, lc))
            guard.add(t)
            xd, zd = state[:n].copy(), state[n:2 * n].copy()
            j += 1
            n_sample += 1
            next_sample = n_sample * period
            continue
        if t >= t_sw and k_sw < len(sig.times):
            q = sig.modes[k_sw]
            events.append(Event(t, j, "switch", names[p], tau, 1.0, names[q]))
            p, tau, k_sw, j = q, tau - 1.0, k_sw + 1, j + 1
            xd, zd = state[:n].copy(), state[n:2 * n].copy()
            continue
        if t >= t_final:
            break
    return segs, events, guard


def _cascade_rhs(m: CascadeMode, nc: int, nd: int,
                 d: Callable[[float], Array] | None) -> Callable[[float, Array], Array]:
    """x' = f_c(x, e), e' = f_o(e, d): the mode's expressions when it has them, else A x + B e, F e + G d.

    (For a nonlinear mode A, B, F, G are only the centres of Jacobian enclosures, see CascadeMode.)
    """
    zero = np.zeros(nd)
    if m.exprs is not None:
        from certgen.model.nonlinear import numpy_function

        ex = m.exprs
        fc = numpy_function(ex.f_c, ex.xs + ex.es)
        fo = numpy_function(ex.f_o, ex.es + ex.ds)

        def rhs_nl(t: float, s: Array) -> Array:
            x, e = s[:nc], s[nc:]
            return np.concatenate([fc(x, e), fo(e, d(t) if d is not None else zero)])

        return rhs_nl
    A, B, F, G = m.A, m.B, m.F, m.G

    def rhs(t: float, s: Array) -> Array:
        x, e = s[:nc], s[nc:]
        return np.concatenate([A @ x + B @ e, F @ e + G @ d(t) if d is not None else F @ e])

    return rhs


def _run_cascade(model: Model, opt: SimOptions, sig: SwitchingSignal, t_final: float,
                 progress: Callable[[float, float], None] | None) -> tuple[list[_Seg], list[Event], _Guard]:
    nc, no, nd = model.n_c, model.n_o, model.n_d
    names = model.mode_names
    amp = opt.disturbance

    def d(t: float) -> Array:
        return np.asarray(amp * np.sin(np.arange(1, nd + 1) * t), dtype=float)

    state = np.concatenate([_vec(opt.x0, nc, 1.0, "x0"), _vec(opt.z0, no, 1.0, "e0")])
    t, j, p, tau = 0.0, 0, sig.initial, sig.n0
    segs: list[_Seg] = []
    events: list[Event] = []
    max_step = t_final / 2000
    bounds = [*sig.times, t_final]
    for k, t_end in enumerate(bounds):
        if t_end > t:
            rhs = _cascade_rhs(model.modes[p], nc, nd, d if amp else None)
            fl = flow(rhs, t, t_end, state, opt, [], max_step, None)
            ts, ys = fl.t, fl.y
            segs.append(_Seg(ts, ys, j, p, np.minimum(sig.n0, tau + (ts - t) / sig.tau_a)))
            tau = min(sig.n0, tau + (ts[-1] - t) / sig.tau_a)
            t, state = float(ts[-1]), ys[:, -1].copy()
            if progress is not None:
                progress(t, t_final)
        if k < len(sig.times):
            q = sig.modes[k]
            jump = model.jumps[(names[p], names[q])]
            events.append(Event(t, j, "switch", names[p], tau, 1.0, names[q]))
            state = jump.J @ state + jump.E @ d(t)
            p, tau, j = q, tau - 1.0, j + 1
    return segs, events, _Guard(opt.max_events, opt.max_rate)


# --- post-processing: columns, W, checks, statistics ----------------------------------------------


def _assemble(model: Model, cert: Certificate, segs: list[_Seg], tau_a: float) -> tuple[tuple[str, ...], Array,
                                                                                         float, float, float]:
    """Trajectory columns (module docstring) and the W constants (c, zeta, zeta*)."""
    sampled = model.kind != "cascade"
    mc = {m.name: m for m in cert.modes}
    names = model.mode_names
    Po = [np.array(mc[nm].P_o) for nm in names]
    Pc = [np.array(mc[nm].P_c) for nm in names]
    w = [mc[nm].weight for nm in names]
    if sampled:
        assert cert.sampling is not None
        # no bound (zeta* = null): W is still evaluated, with zeta* = 0, for information only
        c, zstar = cert.sampling.c0, cert.sampling.zeta_star if cert.sampling.zeta_star is not None else 0.0
        zeta = 0.5 * (zstar + cert.sampling.lambda_ * tau_a)
        n = model.n_c
        xs, os_ = [f"x{i + 1}" for i in range(n)], [f"z{i + 1}" for i in range(n)]
        extra = [f"xd{i + 1}" for i in range(n)] + [f"zd{i + 1}" for i in range(n)]
        cols = ("t", "j", "mode", *xs, *os_, "eta_o", "eta_c", "tau", "V", "W", *extra, "err_o", "thr_o", "err_c",
                "thr_c")
    else:
        c = cert.a if cert.a is not None else 0.0
        zstar = cert.tau_a_bound if cert.tau_a_bound is not None else 0.0
        zeta = 0.5 * (zstar + tau_a)
        xs = [f"x{i + 1}" for i in range(model.n_c)]
        os_ = [f"e{i + 1}" for i in range(model.n_o)]
        cols = ("t", "j", "mode", *xs, *os_, "tau", "V", "W")
    smodes = {m.name: m for m in cert.sampling.modes} if sampled and cert.sampling else {}
    fns = [sampled_functions(sm) for sm in model.sampled]
    # all segments at once (rows in segment order), then per mode
    lens = [len(s.t) for s in segs]
    tt = np.concatenate([s.t for s in segs])
    Y = np.hstack([s.y for s in segs])
    jj = np.repeat(np.array([s.j for s in segs], dtype=float), lens)
    pp = np.repeat(np.array([s.p for s in segs]), lens)
    tau = np.concatenate([s.tau for s in segs])
    nc = model.n_c
    x = Y[:nc]
    e = Y[nc:2 * nc] - x if sampled else Y[nc:]
    V = np.empty(tt.size)
    for p in np.unique(pp):
        sel = pp == p
        V[sel] = (w[p] * np.einsum("in,ij,jn->n", e[:, sel], Po[p], e[:, sel])
                  + np.einsum("in,ij,jn->n", x[:, sel], Pc[p], x[:, sel]))
    S = V + (Y[2 * nc] + Y[2 * nc + 1] if sampled else 0.0)
    W = np.exp(2 * c * zeta * tau) * S**2
    head = [tt, jj, pp.astype(float)]
    if not sampled:
        return cols, np.vstack([*head, Y, tau, V, W]).T, c, zeta, zstar
    XD = np.hstack([np.repeat(s.xd[:, None], len(s.t), 1) for s in segs if s.xd is not None])
    ZD = np.hstack([np.repeat(s.zd[:, None], len(s.t), 1) for s in segs if s.zd is not None])
    assert XD.shape[1] == tt.size and ZD.shape[1] == tt.size
    err_o, thr_o, thr_c = np.empty(tt.size), np.empty(tt.size), np.empty(tt.size)
    for p in np.unique(pp):
        sel = np.nonzero(pp == p)[0]
        g, fn, sm = smodes[names[p]], fns[p], model.sampled[p]
        if sm.linear is not None:
            err_o[sel] = np.linalg.norm(sm.linear.C @ (x[:, sel] - XD[:, sel]), axis=0)
        else:
            err_o[sel] = [_norm(fn.h(x[:, i]) - fn.h(XD[:, i])) for i in sel]
        thr_o[sel] = g.mu_o * np.sqrt(np.maximum(Y[2 * nc, sel], 0))
        thr_c[sel] = g.mu_c * np.sqrt(np.maximum(Y[2 * nc + 1, sel], 0))
    err_c = np.linalg.norm(Y[nc:2 * nc] - ZD, axis=0)
    data = np.vstack([*head, Y, tau, V, W, XD, ZD, err_o, thr_o, err_c, thr_c]).T
    return cols, data, c, zeta, zstar


def w_checks(cols: tuple[str, ...], data: Array, events: list[Event], c: float, zeta: float, zstar: float,
             rtol: float, applicable: bool, note: str) -> WCheck:
    """The certificate's three claims on W, on the recorded samples (relative tolerance ``rtol``).

    Flows: W_{k+1} <= W_k for consecutive samples of one flow interval (same j). Sampling jumps: W+ = W
    (W does not involve x_d, z_d). Switches: W+ <= exp(-2 c (zeta - zeta*)) W (proof of Theorem 1/2).
    """
    t, j, W = data[:, cols.index("t")], data[:, cols.index("j")], data[:, cols.index("W")]
    same = j[1:] == j[:-1]
    inc = np.where(same, (W[1:] - W[:-1]) / np.maximum(W[:-1], np.finfo(float).tiny), -np.inf)
    inc = np.where(np.isnan(inc), np.inf, inc)  # W overflowed (inf - inf): count it as an increase
    k = int(np.argmax(inc)) if inc.size else 0
    flow = (float(inc[k]) if inc.size else -np.inf, (float(t[k + 1]), int(j[k + 1])) if inc.size else (0.0, 0))
    factor = math.exp(-2 * c * (zeta - zstar))
    # the last sample with hybrid index j is the state just before jump j -> j + 1
    last = {int(jj): i for i, jj in enumerate(j)}
    first: dict[int, int] = {}
    for i, jj in enumerate(j):
        first.setdefault(int(jj), i)
    samp, sw = (-np.inf, (0.0, 0)), (-np.inf, (0.0, 0))
    for ev in events:
        if ev.j not in last or ev.j + 1 not in first:
            continue
        before, after = W[last[ev.j]], W[first[ev.j + 1]]
        if ev.kind == "switch":
            r = after / (factor * before) - 1 if before > 0 else 0.0
            if r > sw[0]:
                sw = (float(r), (ev.t, ev.j))
        else:
            r = abs(after - before) / before if before > 0 else 0.0
            if r > samp[0]:
                samp = (float(r), (ev.t, ev.j))
    ok = flow[0] <= rtol and samp[0] <= rtol and sw[0] <= rtol
    return WCheck(flow[0], flow[1], samp[0], samp[1], sw[0], sw[1], factor, zeta, zstar, ok, applicable, note)


def _interevent(times: list[float]) -> tuple[float | None, float | None]:
    if len(times) < 2:
        return None, None
    d = np.diff(times)
    return float(d.min()), float(d.mean())


def _statistics(res_kind: str, cols: tuple[str, ...], data: Array, events: list[Event], sig: SwitchingSignal,
                t_final: float, opt: SimOptions, burst: int) -> dict[str, object]:
    sampled = res_kind != "cascade"
    t = data[:, 0]
    state_cols = [i for i, c in enumerate(cols) if c[0] in "xze" and c[1:].isdigit()]
    norm = np.linalg.norm(data[:, state_cols], axis=1)
    below = np.nonzero(norm <= opt.origin_tol)[0]
    out: dict[str, object] = {"t_final": t_final, "samples": int(len(t)), "jumps": int(data[-1, 1])}
    switches = [e.t for e in events if e.kind == "switch"]
    adt_ok, worst = check_adt(switches, sig.tau_a, sig.n0)
    out["switching"] = {"kind": sig.kind, "tau_a": sig.tau_a, "N0": sig.n0, "switches": len(switches),
                        "times": switches, "adt_ok": adt_ok, "adt_worst_window": worst.describe()}
    if sampled:
        chans: dict[str, object] = {}
        for kind, label in (("sample_o", "output"), ("sample_c", "input"), ("periodic", "periodic")):
            ts = [e.t for e in events if e.kind == kind]
            if kind == "periodic" and not ts:
                continue
            mn, mean = _interevent(ts)
            chans[label] = {"events": len(ts), "min_inter_event": mn, "mean_inter_event": mean}
        out["sampling"] = chans
        out["max_events_per_unit_time"] = burst
    out["state_norm_initial"] = float(norm[0])
    out["state_norm_final"] = float(norm[-1])
    out["origin_tol"] = opt.origin_tol
    out["reached_origin"] = bool(below.size)
    out["reached_origin_at"] = float(t[below[0]]) if below.size else None
    return out


def simulate(loaded: LoadedSpec, cert: Certificate, options: SimOptions | None = None,
             progress: Callable[[float, float], None] | None = None, model: Model | None = None) -> SimResult:
    """Simulate the certified hybrid closed loop of ``loaded`` and check W along the solution.

    Parameters
    ----------
    loaded:
        The spec (its model gives the dynamics through :func:`certgen.model.core.sampled_functions`).
    cert:
        Its certificate (filter gains, P matrices, c0/a, zeta*, tau_a bound).
    options:
        :class:`SimOptions`.
    progress:
        Called with (t, t_final) after each integrated flow interval (the CLI draws a progress bar).
    model:
        The analysis' own Model of ``loaded`` (built here when not given).

    Raises
    ------
    SpecError
        Bad options or switching log (exit 2).
    SimulationError
        Integrator failure or Zeno-like bursts of events (exit 3).

    References
    ----------
    Zhang & Tanwani (2019): the hybrid systems (eq:smallHybSys) and (eq:bigHybSys), W of eq. (eq:defWp)
    and of the proof of Theorem 2 (constwp2), ADT definition (defADT).
    """
    res = _simulate_with_horizon(loaded, cert, options or SimOptions(), progress, model)
    if loaded.family is not None and loaded.spec.parameters:
        res.stats["parameters"] = {n: float(p.value) for n, p in loaded.spec.parameters.items()}
    return res


def _simulate_with_horizon(loaded: LoadedSpec, cert: Certificate, opt: SimOptions,
                           progress: Callable[[float, float], None] | None, model: Model | None) -> SimResult:
    """:func:`simulate` without the family's record: the runs, with the default horizon's doubling."""
    # a sampled loop over a parameter box is simulated at the spec's values: one member of the family, with the
    # robust certificate's filters (certgen sweep's points, simulate --at, are others)
    model = nominal_model(model if model is not None else build_model(loaded.spec, loaded.family))
    sampled = model.kind != "cascade"
    if sampled and cert.sampling is None:
        raise SimulationError("the certificate carries no sampling gains (the design failed: "
                              + "; ".join(cert.reasons) + "); nothing to simulate")
    if not cert.modes or len(cert.modes) != len(model.modes):
        raise SimulationError("the certificate lacks Lyapunov data for some modes: " + "; ".join(cert.reasons))
    tau_a, n0, t_final = _resolve(cert, model, opt)
    res = _simulate(loaded, cert, opt, progress, model, tau_a, n0, t_final)
    if opt.t_final is not None:
        res.stats["horizon"] = {"default": False, "t_final": t_final}
        return res
    # the default horizon: at least DEFAULT_SWITCHES switches, then doubled until |state| <= CONVERGED |state(0)|
    # (each run from t = 0, so the whole costs at most twice the last run), within HORIZON_GROWTH x the first
    # horizon and half the event budget
    first, ratio = t_final, _ratio(res)
    horizon: dict[str, object] = {"default": True, "first": first, "converged_below": CONVERGED}
    while CONVERGED < ratio < 1.0 and 2.0 * t_final <= HORIZON_GROWTH * first * (1 + 1e-12):
        n_ev = sum(e.kind != "switch" for e in res.events)
        if 2 * n_ev > 0.5 * opt.max_events:
            break
        t_final *= 2.0
        res = _simulate(loaded, cert, opt, progress, model, tau_a, n0, t_final)
        ratio = _ratio(res)
    horizon["t_final"] = t_final
    horizon["converged"] = ratio <= CONVERGED
    switches = sum(e.kind == "switch" for e in res.events)
    why = ""
    if ratio > CONVERGED:
        why = (f"|state| is {ratio:.3g} x its initial value at t = {t_final:.4g}: " +
               ("the run grows (tau_a is not above what this loop needs)" if ratio >= 1.0 else
                f"the default horizon stops at {HORIZON_GROWTH:g} x the first one (or the event budget); "
                "give --t-final for a longer run"))
    elif switches < DEFAULT_SWITCHES:
        why = f"{switches} switches only: the run converged before the next switch"
    horizon["note"] = why
    res.stats["horizon"] = horizon
    return res


def _ratio(res: SimResult) -> float:
    a, b = float(res.stats["state_norm_initial"]), float(res.stats["state_norm_final"])  # type: ignore[arg-type]
    return b / a if a > 0 else 0.0


def _simulate(loaded: LoadedSpec, cert: Certificate, opt: SimOptions, progress: Callable[[float, float], None] | None,
              model: Model, tau_a: float, n0: float, t_final: float) -> SimResult:
    sampled = model.kind != "cascade"
    sig = build_signal(model, opt, tau_a, n0, t_final)
    opt = _regional_start(cert, model, opt, sig.initial)
    with np.errstate(over="raise", invalid="raise"):
        try:
            if sampled:
                segs, events, guard = _run_sampled(model, cert, opt, sig, t_final, progress)
            else:
                segs, events, guard = _run_cascade(model, opt, sig, t_final, progress)
        except FloatingPointError as exc:
            raise SimulationError(f"floating-point failure during integration: {exc}") from exc
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run (tau_a far too small) gives W = inf
        cols, data, c, zeta, zstar = _assemble(model, cert, segs, tau_a)
    adt_ok, _ = check_adt(sig.times, tau_a, n0)
    covered, coverage = _coverage(cert, tau_a, sig, adt_ok, opt.sampling)
    if covered and cert.region is not None:
        # a regional certificate covers only initial states inside its initial set (V, or V + eta for the
        # sampled kind, below the initial level)
        start = float(data[0, cols.index("V")]) + (
            float(data[0, cols.index("eta_o")] + data[0, cols.index("eta_c")]) if sampled else 0.0)
        if not start < cert.region.initial_level:
            covered, coverage = False, (f"NOT COVERED: the initial state is outside the regional certificate's "
                                        f"initial set (value {start:.6g}, level {cert.region.initial_level:.6g})")
        else:
            coverage += f"; REGIONAL: initial value {start:.6g} < level {cert.region.initial_level:.6g}"
    note = coverage
    applicable = covered
    if not sampled and opt.disturbance:
        applicable, note = False, coverage + "; W checks assume d = 0 (here d != 0: W is an ISS function only)"
    with np.errstate(over="ignore", invalid="ignore"):
        wc = w_checks(cols, data, events, c, zeta, zstar, opt.w_rtol, applicable, note)
    stats = _statistics(model.kind, cols, data, events, sig, t_final, opt, guard.worst_burst)
    stats["covered"], stats["coverage"] = covered, coverage
    stats["tau_a_bound"] = cert.tau_a_bound
    stats["W_check"] = {
        "applicable": wc.applicable, "ok": wc.ok, "tolerance": opt.w_rtol, "zeta": wc.zeta, "zeta_star": wc.zeta_star,
        "flow_worst_relative_increase": wc.flow_worst, "flow_worst_at": list(wc.flow_at),
        "sampling_jump_worst_relative_change": wc.sample_worst, "sampling_jump_worst_at": list(wc.sample_at),
        "switch_factor_exp(-2c(zeta-zeta*))": wc.factor, "switch_worst_excess": wc.switch_worst,
        "switch_worst_at": list(wc.switch_at), "note": wc.note}
    stats["columns"] = list(cols)
    return SimResult(model.kind, model.name, tuple(model.mode_names), cols, data, tuple(events), sig, tau_a,
                     cert.tau_a_bound, covered, coverage, opt, wc, stats)


def max_stable_period(loaded: LoadedSpec, cert: Certificate, options: SimOptions, hi: float,
                      iters: int = 12) -> tuple[float, SimResult | None]:
    """Largest period h of periodic (time-triggered) sampling of both channels that keeps the same
    simulated trajectory (initial state, switching signal, horizon) within ``origin_tol`` of the origin at
    ``t_final``, by bisection on [0, hi] (``hi`` must fail). Returns (h, the run at h).

    A communication baseline for the event rule: t_final / h transmissions per channel. Stability on a
    finite horizon is an empirical criterion, and the bisection assumes it is monotone in h.
    """
    import dataclasses

    def run(h: float) -> SimResult | None:
        try:
            res = simulate(loaded, cert, dataclasses.replace(options, sampling="periodic", period=h))
        except SimulationError:
            return None
        final = res.stats["state_norm_final"]
        return res if isinstance(final, float) and final <= options.origin_tol else None

    if run(hi) is not None:
        raise SimulationError(f"the bisection needs an unstable upper period; h = {hi:g} is still stable")
    lo, best = 0.0, None
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        got = run(mid)
        if got is not None:
            lo, best = mid, got
        else:
            hi = mid
    return lo, best


def event_scenario(loaded: LoadedSpec, cert: Certificate, model: Model | None = None) -> Scenario:
    """The certificate's event rule (Theorem 2's dynamic filters) over the standard scenario (docs/petc.md §5),
    as :func:`certgen.simulate.fixed_rate.pooled_scenario` pools it: switching at 1.01 x the bound (periodic and
    random), eta(0) = the certificate's eta0, 30 s. Forced transmissions are the switches (both channels).

    Raises
    ------
    SimulationError
        As :func:`simulate` (integrator failure, Zeno-like bursts).
    """
    from certgen.simulate.fixed_rate import PetcRun, pooled_scenario

    # one member of a family, at the spec's values (as simulate)
    model = nominal_model(model if model is not None else build_model(loaded.spec, loaded.family))
    bound = cert.tau_a_bound
    if cert.sampling is None or bound is None:
        raise SimulationError("the certificate has no event rule with a bound to simulate")
    tau_a = bound if bound > 0 else math.inf

    def run(x0: Array, sig: list[tuple[float, int]]) -> PetcRun:
        log = SwitchLog(tuple(t for t, _ in sig[1:]), tuple(str(p) for _, p in sig[1:]), str(sig[0][1]), "<scenario>")
        opt = SimOptions(tau_a=1.01 * tau_a if math.isfinite(tau_a) else None, t_final=SCENARIO_HORIZON,
                         switching="list", switch_log=log, x0=tuple(float(v) for v in x0),
                         z0=(0.0,) * len(x0))
        res = _simulate(loaded, cert, opt, None, model, *_resolve(cert, model, opt)[:2], SCENARIO_HORIZON)
        out = tuple(e.t for e in res.events if e.kind == "sample_o")
        inp = tuple(e.t for e in res.events if e.kind == "sample_c")
        forced = sum(e.kind == "switch" for e in res.events)
        return PetcRun(out, inp, forced, _ratio(res), SCENARIO_HORIZON)

    return pooled_scenario(run, len(model.modes), model.n_c, tau_a)


#: the event rule's own loop under cyclic switching (:func:`event_lower_bound`): starts on the unit circle, cycles
#: per run, the geometric step of the dwell grid and how many stable grid points end the scan
EVENT_LOWER_STARTS: tuple[float, ...] = (0.3, 1.9)
EVENT_LOWER_CYCLES = 8
EVENT_LOWER_STEP = 1.05
EVENT_LOWER_STABLE_RUN = 4
#: a run must last this many of the loop's slowest time constants (1 / the slowest decay rate of the modes'
#: continuous closed loops): over a window much shorter than that, |(x, z)| of a stable loop can still grow (the
#: norm is not a Lyapunov function), and 16 cycles of the double integrator's 4e-4 s dwells (6 ms) showed such
#: "growth" at every dwell up to its bound, where 3 s of the same switching decay by half
EVENT_LOWER_TIMESCALES = 10.0
#: dwells that would need more switches than this to cover EVENT_LOWER_TIMESCALES are not searched
EVENT_LOWER_MAX_SWITCHES = 2000


def _cycle_growth(loaded: LoadedSpec, cert: Certificate, model: Model, tau: float, ang: float,
                  cycles: int = EVENT_LOWER_CYCLES) -> float:
    """|(x, z)| at the end of the run over |(x, z)| at its middle: cyclic switching through the modes with every
    dwell tau, 2 ``cycles`` cycles from x0 = (cos ang, sin ang, 0, ...), z0 = 0."""
    m = len(model.modes)
    k = 2 * cycles * m
    log = SwitchLog(tuple(tau * i for i in range(1, k)), tuple(str(i % m) for i in range(1, k)), "0", "<cycle>")
    x0 = [0.0] * model.n_c
    x0[0] = math.cos(ang)
    if model.n_c > 1:
        x0[1] = math.sin(ang)
    horizon = tau * k
    opt = SimOptions(tau_a=tau, t_final=horizon, switching="list", switch_log=log, x0=tuple(x0),
                     z0=(0.0,) * model.n_c)
    res = _simulate(loaded, cert, opt, None, model, tau, 1.0, horizon)
    t = res.col("t")
    idx = [i for i, c in enumerate(res.columns) if c[0] in "xz" and c[1:].isdigit()]
    norm = np.linalg.norm(res.data[:, idx], axis=1)
    mid = int(np.searchsorted(t, 0.5 * horizon, side="right")) - 1
    return float(norm[-1] / norm[mid]) if norm[mid] > 0 else 0.0


def event_lower_bound(loaded: LoadedSpec, cert: Certificate, model: Model, start: float,
                      stop: float) -> tuple[float | None, str]:
    """The largest dwell on a geometric grid (step EVENT_LOWER_STEP from ``start``) at which cyclic switching makes
    the certificate's event rule grow on its own sampled loop, from one of EVENT_LOWER_STARTS, over the second half
    of the run: a switching signal with every dwell at least that value (so admissible for ADT with any N0) for
    which the loop is not stable, as far as simulation shows. Evidence, not a certificate (the event-triggered loop
    has no monodromy matrix); linear modes only, where the loop is positively homogeneous, so growth over a cycle
    does not depend on the size of the state. The scan stops after EVENT_LOWER_STABLE_RUN stable grid points in a
    row, or at ``stop``. Returns (dwell or None, how it was found).
    """
    if len(model.modes) < 2 or any(sm.nonlinear for sm in model.sampled):
        return None, "not searched: needs two modes or more, all linear (the loop is then homogeneous)"
    m = len(model.modes)
    slow = min(-float(np.max(np.linalg.eigvals(np.block([[sm.A, -sm.B @ sm.K],
                                                            [sm.L @ sm.C, sm.A - sm.L @ sm.C - sm.B @ sm.K]])).real))
               for sm in model.sampled)
    horizon = EVENT_LOWER_TIMESCALES / slow if slow > 0 else math.inf
    found, stable, tau, tried, skipped = None, 0, start, 0, 0
    while tau <= stop and stable < EVENT_LOWER_STABLE_RUN:
        cycles = max(EVENT_LOWER_CYCLES, math.ceil(horizon / (2 * m * tau))) if math.isfinite(horizon) else 0
        if not cycles or 2 * cycles * m > EVENT_LOWER_MAX_SWITCHES:
            skipped += 1
            tau *= EVENT_LOWER_STEP
            continue
        tried += 1
        try:
            grows = any(_cycle_growth(loaded, cert, model, tau, a, cycles) > 1.0 for a in EVENT_LOWER_STARTS)
        except SimulationError:
            grows = False  # an aborted run (event burst) is no evidence of instability
        if grows:
            found, stable = tau, 0
        else:
            stable += 1
        tau *= EVENT_LOWER_STEP
    how = (f"simulated on the event rule's own sampled loop: cyclic switching with equal dwells on a grid of ratio "
           f"{EVENT_LOWER_STEP:g} from {start:.4g} s ({tried} dwells, {len(EVENT_LOWER_STARTS)} starts, at least "
           f"{2 * EVENT_LOWER_CYCLES} cycles and {EVENT_LOWER_TIMESCALES:g} of the loop's slowest time constants "
           f"({horizon:.3g} s) each, growth over the second half); evidence, not a certificate")
    if skipped:
        how += (f"; {skipped} dwells not searched: covering {horizon:.3g} s would take more than "
                f"{EVENT_LOWER_MAX_SWITCHES} switches")
    return found, how
