"""The Certificate and its JSON form (the contract of ../shared/DESIGN.md), as frozen pydantic models.

Floats are written by ``json`` with ``repr``, which round-trips exactly. ``certgen schema
--certificate`` prints :func:`certificate_json_schema`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Status = Literal["proved", "passed", "failed"]
Method = Literal["lmi", "exact", "grid", "falsify", "simulate"]
Rows = list[list[float]]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Check(_Frozen):
    """One inequality the certificate relies on, and how it was checked."""

    name: str
    mode: str | None = Field(description="mode name, 'p->q' for a switch, or null for global checks")
    method: Method
    status: Status
    worst_margin: float | None = Field(
        description="smallest margin found (rhs - lhs, normalised by |point|^2 for grid checks)"
    )
    points: int
    witness: dict[str, float] | None = None
    detail: str = ""
    rate: float | None = Field(None, exclude=True, description="grid throughput (points/s); timing, not in JSON")


class ModeCert(_Frozen):
    name: str
    P_o: Rows
    P_c: Rows
    Q_o: Rows
    Q_c: Rows
    a_o: float
    gamma_o: float
    a_c: float
    gamma_c: float
    gamma_c_d: float | None = Field(None, description="sampled-data: gain of |d_z|^2 in (L5)")
    nu_bar: float
    weight: float
    a_p: float
    gamma_p: float
    objective: str
    solver: str


class PairCert(_Frozen):
    source: str
    target: str
    chi_exact: float
    chi_defchibar: float | None
    rho: float


class SamplingMode(_Frozen):
    """eta_o' = -beta_o eta_o + rho_o |y|^2 + gamma_o |y - y_d|^2; event |y - y_d| >= mu_o sqrt(eta_o);
    eta_c' = -beta_c eta_c + rho_c |z|^2/4 + gamma_c |z - z_d|^2; event |z - z_d| >= mu_c sqrt(eta_c)."""

    name: str
    beta_o: float
    rho_o: float
    gamma_o: float
    mu_o: float
    beta_c: float
    rho_c: float
    gamma_c: float
    mu_c: float
    c0_p: float
    eta0_o: float
    eta0_c: float


class RuleLowerBound(_Frozen):
    """A switching signal that destabilises a periodic rule's own sampled loop (docs/petc.md §7): no certificate
    of that rule can claim stability for a tau_a at which the signal is admissible."""

    bound: float = Field(description="the largest tau_a at which the signal is admissible: for n0, or for every N0 "
                                     "(n0 null: the average dwell), which bounds the rule's N0-uniform claim")
    n0: float | None
    modes: list[str]
    dwells: list[float] = Field(description="one period: modes[k] is active for dwells[k] (s); the period is a "
                                            "whole number of ticks")
    phase: float = Field(description="clock phase of the first switch: time since the last tick (s)")
    rho: float = Field(description="spectral radius of the loop's monodromy over one period (> 1)")


class PeriodicPeriod(_Frozen):
    """A certified periodic sampler: both channels sampled every ``h`` (clock restarted at each switch)."""

    h: float
    tau_a_bound: float = Field(description="GUES for every ADT signal with tau_a above it (any N0); 0 for one mode")
    decay_rate: float = Field(description="a: V decays as exp(-a t) between switches")
    jump_gain: float = Field(description="mu: V_q <= mu V_p at a switch (sound sup over the sampling clock)")
    lower: list[RuleLowerBound] = Field(default_factory=list, description="destabilising signals of this "
                                        "sampler's loop (clock restarted at each switch, so phase 0), the lower "
                                        "end of its bracket (docs/periodic_sampling.md §P5)")


#: a switch gain within this of 1 makes the ADT bound the size of the verification's rounding allowance
ROUNDING_LEVEL = 1e-6


def rounding_level(gain: float | None) -> bool:
    """Whether an ADT bound ln(gain) / rate is rounding-level: the switch gain is above 1 by less than
    ROUNDING_LEVEL, so the modes nearly share one Lyapunov function ("switch at any rate")."""
    return gain is not None and 1.0 < gain < 1.0 + ROUNDING_LEVEL


#: h*_p by monodromy scans periods up to this (certgen.bounds.periodic_sampling.hstar's h_max): a mode stable
#: there is reported at this value, a lower bound of its h*_p
HSTAR_SCAN_LIMIT = 20.0


class PeriodicBaseline(_Frozen):
    """What plain periodic sampling of the same loop achieves (docs/periodic_sampling.md)."""

    h_star: float | None = Field(description="min_p h*_p, the largest period below which periodic sampling of both "
                                             "channels keeps every mode's loop stable; null if a mode is nonlinear")
    h_star_modes: dict[str, float | None]
    h_star_estimates: dict[str, float | None] = Field(
        default_factory=dict, description="nonlinear modes, with the comparisons: h*_p estimated by simulation "
        "(growth of the loop near the origin; evidence, not a certificate; docs/periodic_sampling.md)")
    method: str
    certified: list[PeriodicPeriod] = Field(description="certified periods, largest first")
    note: str

    def known(self) -> tuple[float | None, str]:
        """The smallest h*_p known, exact by monodromy or else the simulated estimate, and how each was obtained
        (the reference of every "fraction of h*" certgen prints)."""
        vals: list[float] = []
        how: list[str] = []
        for mode, exact in self.h_star_modes.items():
            est = self.h_star_estimates.get(mode)
            if exact is not None:
                vals.append(exact)
                how.append(f"{mode} {exact:.4g} s (monodromy)" if exact < HSTAR_SCAN_LIMIT else
                           f"{mode} >= {exact:.4g} s (monodromy: stable up to the scan's limit)")
            elif est is not None:
                vals.append(est)
                # over a parameter box: the smallest monodromy h* of its vertices and sampled points (evidence)
                how.append(f"{mode} {est:.4g} s (" + ("smallest over the box's vertices and sampled points"
                                                      if self.method.startswith("monodromy at the box") else
                                                      "simulated estimate") + ")")
            else:
                how.append(f"{mode} not computed")
        return (min(vals) if vals else None), "; ".join(how)


class RuleMode(_Frozen):
    """The thresholds of one mode of a fixed-rate rule (docs/petc.md)."""

    name: str
    sigma_o: float = Field(description="at a tick the output is sent iff |y - y_d| > sigma_o |y| (0: every tick)")
    sigma_c: float = Field(description="at a tick the input is sent iff |z - z_d| > sigma_c |z| (0: every tick)")


class Communication(_Frozen):
    """What a rule sent in the standard scenario (docs/petc.md §5): triggered transmissions only."""

    output_mean: float | None = Field(description="mean output inter-event time, (t_last - t_first) / (N - 1), "
                                                  "over triggered events after the first second (s)")
    input_mean: float | None = Field(description="the same for the input channel (s)")
    output_min: float | None
    input_min: float | None
    output_events: int
    input_events: int
    forced: int = Field(description="transmissions forced by switches (both channels), counted apart")
    runs: int
    converged: bool = Field(description="every run reached |x| <= 1e-2 |x0|")


class FrontPoint(_Frozen):
    """One point of the event rule's front: the spec certified with ``design.bound_factor = factor`` (1: the D1-D3
    floor, the smallest bound) and no proposed tau_a, and its event rule over the standard scenario."""

    factor: float
    verdict: str
    tau_a_bound: float | None = Field(description="that certificate's ADT bound (0 for one mode)")
    rate: float | None = Field(description="its certified flow-set decay rate lambda c0 (what one mode trades)")
    theta: float | None = Field(description="its smallest relative event threshold (sampling.thresholds.theta)")
    regional: bool = Field(False, description="that certificate holds on the spec's declared region only")
    communication: Communication | None = None
    note: str = Field("", description="why a figure is missing (not certified, the scenario failed)")


class EventFront(_Frozen):
    """``analyze --front``: the certified bound (for one mode, the decay rate) against what the event rule sends,
    one independent certificate per bound factor (certgen.pipeline.front; docs/event_front.md)."""

    points: list[FrontPoint]
    h_star: float | None = Field(description="the smallest h*_p known (the periodic baseline), for the fractions")
    h_star_from: str = Field(description="how h* was obtained, per mode")
    note: str = ""


class FixedRateRule(_Frozen):
    """A certified sampling rule with a guaranteed minimum inter-event time: periodic sampling or periodic
    event-triggered (PETC) on a fixed-rate loop (docs/petc.md), or time-regularised event triggering
    (docs/time_regularised.md).

    Periodic and PETC rules examine the channels only at the ticks k h of one clock; a time-regularised rule
    waits ``h`` after each transmission of a channel and then monitors it continuously. Either way triggered
    transmissions of each channel are at least ``h`` apart in every mode: ``min_inter_event = h`` is proved by
    construction."""

    kind: Literal["periodic", "petc", "time_regularised"]
    h: float = Field(description="tick period (periodic, petc) or waiting time after a transmission "
                                 "(time_regularised) (s)")
    modes: list[RuleMode]
    tau_a_bound: float = Field(description="GES for every ADT signal with tau_a above it (any N0); 0 for one mode")
    decay_rate: float = Field(description="a: V decays at least as exp(-a t) between switches, transmissions "
                                          "included")
    jump_gain: float = Field(description="mu: V_q <= mu V_p at a switch, at every clock value")
    tick_gain: float = Field(description="kappa: V after a transmission <= kappa V before it (<= 1 up to "
                                         "rounding)")
    min_inter_event: float = Field(description="guaranteed minimum time between triggered transmissions (s)")
    nodes: int = Field(description="clock segments of the piecewise-linear X_p(s) (per timer for "
                                   "time_regularised)")
    status: Literal["passed", "proved"]
    lyapunov: list[list[list[list[float]]]] = Field(description="X_p on v = (x, e, d_y, d_z) per mode (V_p = v'X_p v): "
                                                    "periodic and petc at the nodes s_i = i h / nodes, i = 0..nodes; "
                                                    "time_regularised at the timer nodes (i h / nodes, j h / nodes) "
                                                    "in row-major order, index i (nodes + 1) + j, i the output timer")
    multipliers: list[list[list[float]]] = Field(description="S-procedure multipliers per mode: periodic and petc "
                                                 "rows (hold, hold), (send, hold), (hold, send), (send, send), "
                                                 "columns (output, input); time_regularised one row per slot of "
                                                 "certgen.bounds.time_regularised.multiplier_slots, one column")
    selection: str = Field("", description="why this rule is the recommended one, or that it was requested")
    lower: list[RuleLowerBound] = Field(default_factory=list, description="destabilising signals of this rule's "
                                        "loop, the lower end of its bracket (periodic rules on linear modes)")
    lower_note: str = Field("", description="how the lower bounds were searched, or why there are none")
    communication: Communication | None = None
    region: RegionCert | None = Field(None, description="a spec with a declared region: the rule's regional claim "
                                      "(its level is for v'X_p(s)v at every clock phase; docs/petc.md §8); null: "
                                      "global")

    @property
    def requested(self) -> bool:
        """Certified on request (``certgen analyze --rule``) rather than found by the recommended rule's search."""
        return self.selection.startswith(REQUESTED)


class ChannelMinimum(_Frozen):
    """Guaranteed minimum times between triggered transmissions in one mode (transmissions forced by switches are
    counted apart; null: no positive minimum is guaranteed)."""

    mode: str
    output: float | None = Field(description="sensor channel (s)")
    input: float | None = Field(description="controller channel (s)")


class DefaultRule(_Frozen):
    """The rule certgen tells the engineer to implement (README, "Which rule to implement"): the fixed-rate
    or time-regularised rule of ``sampling.rules[0]`` when one is certified, since it has a guaranteed minimum
    inter-event time; otherwise the event rule of Theorem 2, which has none. A view of fields stated elsewhere
    in the certificate, gathered so that the question "what do I build?" has one answer."""

    source: Literal["sampling.rules[0]", "sampling.event_rule"]
    kind: Literal["periodic", "petc", "time_regularised", "event"]
    period: float | None = Field(description="tick period or waiting time (s); null for the event rule")
    tau_a_bound: float | None = Field(description="the ADT bound of this rule's certificate (0: one mode)")
    regional: bool
    guaranteed_minimum: list[ChannelMinimum]
    output_mean: float | None = Field(description="standard scenario: mean output inter-event time (s)")
    input_mean: float | None = Field(description="standard scenario: mean input inter-event time (s)")
    h_star: float | None = Field(description="the smallest h*_p known (exact or simulated), for the fractions")
    h_star_from: str = Field(description="how each h*_p was obtained")
    why: str = Field(description="why this rule is the default")


#: how a rule certified on request (``certgen analyze --rule``) starts its ``selection``; ``rules_note`` starts
#: with ``"the " + REQUESTED`` when the requested rule was not certified
REQUESTED = "requested"


def rule_requested(rules: list[FixedRateRule], note: str) -> bool:
    """Whether ``sampling.rules`` / ``rules_note`` answer a requested rule (certified or not)."""
    return rules[0].requested if rules else note.startswith(f"the {REQUESTED}")


class DwellWitness(_Frozen):
    """A destabilising periodic switching signal (one period), re-checkable by a matrix-exponential product."""

    bound: float = Field(description="its minimum dwell (MDT) or its largest admissible tau_a at n0 (ADT)")
    n0: float
    modes: list[str]
    dwells: list[float]
    rho: float = Field(description="spectral radius of the period's monodromy (> 1)")


class FamilyWitness(DwellWitness):
    """A destabilising periodic signal of one constant parameter value of a family: a lower bound for every claim
    over the box (docs/families.md)."""

    at: dict[str, float] = Field(description="the parameter value")


class DwellBlock(_Frozen):
    """One diagonal block of the triangular unforced cascade and its dwell-time certificate (docs/dwell_time.md)."""

    states: list[int] = Field(description="[start, stop): the block's coordinates in z = (x, e)")
    degree: int = Field(description="the lift: V_i(z_b) = w'P_i w, w = U' z_b^(x degree) (U: dwell.sym_basis)")
    bound: float = Field(description="the block's certified MDT, or its ADT bound ln(jump_gain) / rate")
    P: list[list[list[float]]] = Field(description="P_i per mode, on the lifted coordinates")
    rate: float | None = Field(None, description="ADT: the verified rate of every V_i")
    jump_gain: float | None = Field(None, description="ADT: the verified gain V_j(J x) <= jump_gain V_i(x)")


def common_kind(degrees: Iterable[int], short: bool = False) -> str:
    """What a common Lyapunov function of the modes is (docs/dwell_time.md §D8), from its blocks' lift degrees:
    quadratic (every degree 1), or a homogeneous polynomial of twice a lift's degree on the blocks that needed one."""
    ds = [int(d) for d in degrees]
    lifted = sorted({2 * d for d in ds if d > 1})
    if not lifted:
        return "quadratic Lyapunov function" if short else "quadratic Lyapunov function z'Pz"
    deg = " or ".join(map(str, lifted)) + (", quadratic on the other block" if 1 in ds or not ds else "")
    return (f"polynomial Lyapunov function (degree {deg})" if short else
            f"homogeneous polynomial Lyapunov function (degree {deg}; a quadratic form z'Pz on the monomials z "
            "of half that degree)")


class DwellBrackets(_Frozen):
    """How far the certified dwell-time bounds are from the truth (docs/dwell_time.md): linear cascades, and
    inclusions (nonlinear modes, parameter boxes) when one quadratic Lyapunov function serves every mode."""

    mdt: float | None = Field(description="certified minimum dwell time (Geromel & Colaneri with exact matrix "
                                          "exponentials, jump maps included); null when none was certified")
    mdt_method: str
    mdt_lower: DwellWitness | None = Field(description="an unstable signal whose dwells are all >= its bound")
    adt_lower: DwellWitness | None = Field(description="an unstable signal admissible for ADT(bound, N0) at "
                                                       "N0 = max(the spec's N0, 2)")
    mdt_blocks: list[DwellBlock] = Field(default_factory=list, description="the MDT certificate per diagonal block "
                                         "(mdt is the largest block bound)")
    adt: float | None = Field(None, description="certified ADT bound for every N0 of the unforced cascade (GUES; "
                                                "quadratic forms on lifts, per block); null when none")
    adt_method: str = ""
    adt_blocks: list[DwellBlock] = Field(default_factory=list, description="the ADT certificate per diagonal block")
    adt_lower_n0: list[DwellWitness] = Field(default_factory=list, description="analyze --full: the ADT witness "
                                             "found for each N0 = 2, 3, 4 (cycles of two and four switches, so "
                                             "bursts of up to three short dwells); empty otherwise")
    search: str = Field("", description="the lower-bound search that was run (cycle lengths, grid, starts)")
    common: bool = Field(False, description="one Lyapunov function z'Pz for every mode (and every vertex of an "
                         "inclusion) per diagonal block, not growing at any switch: every switching signal is GUES, "
                         "so mdt = adt = 0 for every N0 and there is no destabilising signal to search "
                         "(docs/dwell_time.md §D8); each block's P_i are then one matrix, with its rate and jump "
                         "gain, on the block's state (degree 1: quadratic) or on its lift of that degree (a "
                         "homogeneous polynomial of twice the degree)")
    common_level: float | None = Field(None, description="common on a spec with a declared region: the claim holds "
                                       "from {z : z'Pz <= common_level}, the largest sublevel set inside the box "
                                       "(the enclosures hold on the box only; the set is invariant because V "
                                       "decreases along every mode there); null for a global claim")
    note: str


class ThresholdDesign(_Frozen):
    """How the event rule's thresholds were chosen (``design.threshold_floor``; docs/derivations.md §8)."""

    floor: Literal["max", "d1-d3", "none"]
    theta: float = Field(description="the smallest relative threshold of the rule over modes and channels: near "
                         "the filters' steady state an output event fires when |y - y_d|^2 >= theta_o |y|^2, an "
                         "input event when |z - z_d|^2 >= theta_c |z|^2")
    target: float | None = Field(None, description="max: the largest bound the design was allowed (s)")
    target_from: str = Field("", description="max: dwell.tau_a (just below it), bound_factor (x smallest_bound), "
                             "slowest_time_constant (when factor x smallest_bound is below it) or rate (one mode) "
                             "(fastest_rate / factor)")
    factor: float | None = Field(None, description="max with bound_factor: the factor")
    smallest_bound: float | None = Field(None, description="the bound of the min-bound search of the same LMI with "
                                         "the D1-D3 floor (none when threshold_floor: none), what max gives up")
    rate_target: float | None = Field(None, description="max on a one-mode loop (no switch, bound 0): the decay "
                                      "rate lambda c0 the design keeps (1/s)")
    fastest_rate: float | None = Field(None, description="max on a one-mode loop: the rate of the floored design")


class EventRuleMdt(_Frozen):
    """A minimum dwell time of the certificate's event rule, unchanged, with a clock-dependent V
    (docs/derivations.md §8, "Minimum dwell time of the event rule"; certgen.bounds.sampled_mdt)."""

    T: float = Field(description="every switching signal whose dwells are all >= T makes the loop GES (with N0 = "
                     "1, every ADT signal with tau_a >= T is one)")
    rate: float = Field(description="verified decay rate of S = v'X_p(tau)v + eta_o + eta_c")
    X: list[list[Rows]] = Field(description="per mode, the node matrices on v = (x, e) at tau = k T / K, k = 0..K "
                                "(piecewise linear in the time tau since the last switch, X_p(T) beyond); T = 0: "
                                "one matrix, the same for every mode (no clock: every switching signal)")
    status: Literal["passed"] = Field("passed", description="floating-point verification at the nodes, the "
                                      "segments' ends and the vertex maps")
    level: float | None = Field(None, description="T = 0 on a spec with a declared region: the claim holds from "
                                "{v'Xv + eta_o + eta_c <= level}, the largest such set whose states and sampling "
                                "errors lie in the box (containment proved exactly in the checks); null: global")


class Sampling(_Frozen):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    lambda_: float = Field(alias="lambda")
    c0: float
    zeta_star: float | None = Field(description="ln(max(chi, 1)) / c0; null when c0 <= 0 (no bound)")
    chi: float
    chi_chisamp: float
    modes: list[SamplingMode]
    event_rule: str
    inter_event_lower_bound: str
    corollary1_tau_a_bound: float = Field(
        description="ln(max(chi, 1)) / min_p a_p: Corollary 1's bound for the same loop without sampling")
    periodic: PeriodicBaseline | None = None
    rules: list[FixedRateRule] = Field(default_factory=list, description="certified fixed-rate rules (periodic "
                                       "and PETC), the recommended one first")
    rules_note: str = Field("", description="how the recommended fixed-rate rule was chosen, or why there is none")
    thresholds: ThresholdDesign | None = Field(None, description="how the event thresholds were designed (the "
                                               "flow-set LMI designs; null for D1-D3)")
    communication: Communication | None = Field(None, description="what the event rule sent in the standard "
                                                "scenario (with the comparisons; forced = switches)")
    communication_note: str = Field("", description="why communication is missing when the scenario failed")
    event_lower: float | None = Field(None, description="the largest dwell found at which cyclic switching with "
                                      "equal dwells makes the event rule's own sampled loop grow (simulated, "
                                      "evidence; linear modes, with the comparisons): the lower end of its bracket")
    event_lower_note: str = Field("", description="how event_lower was searched, or why not")
    front: EventFront | None = Field(None, description="analyze --front only: the certified bound against "
                                     "communication over the bound factor")
    mdt: EventRuleMdt | None = Field(None, description="with the comparisons, global certificates with two modes "
                                     "or more: the event rule's certified minimum dwell time (a claim of its own)")
    default_rule: DefaultRule | None = Field(None, description="the rule to implement (null when neither the "
                                             "event rule nor a fixed-rate rule is certified)")


class BoundEntry(_Frozen):
    """The certified bound under one objective and construction, for the side-by-side comparison."""

    objective: str
    construction: str
    tau_a_bound: float | None
    status: Literal["proved", "passed", "failed", "error"]
    detail: str = ""


class GainCap(_Frozen):
    """The cap on the ISS gain of a bound-minimising cascade design (docs/derivations.md §8.4)."""

    factor: float = Field(description="cap on gamma_p / lambda_min(M_p) relative to the reference design's")
    reference: str = Field(description="the design the cap is relative to")
    reference_gain: dict[str, float] = Field(description="per mode: gamma_p / lambda_min(M_p) of the reference")
    gain: dict[str, float] = Field(description="per mode: gamma_p / lambda_min(M_p) of the certificate")
    uncapped_tau_a_bound: float | None = Field(
        None, description="the bound of the same search without the cap (with the comparisons): the price")
    uncapped_ratio: float | None = Field(None, description="the uncapped design's largest gain ratio to the reference")


class RegionCert(_Frozen):
    """What a regional certificate covers (issue 5; docs/derivations.md §9)."""

    box: dict[str, list[float]] = Field(description="the declared box, coordinate -> [lo, hi]")
    disturbance: float = Field(description="sup_t |d(t)| the claim allows (Euclidean norm)")
    level: float = Field(description="c*: {V_p <= c*} (cascade) or {V_p + eta_o + eta_c <= c*} (sampled) lies "
                         "inside the box for every mode")
    initial_level: float = Field(description="initial states below this level stay in {U <= c*}: c* chi^-N0")
    limiting_mode: str
    statement: str
    disturbance_limit: float | None = Field(None, description="cascade: the sup|d| below which some tau_a keeps "
                                            "{U <= c*} invariant for this design")


class ConstantParameterClaim(_Frozen):
    """A family's ADT certificate for CONSTANT parameters with a parameter-dependent quadratic V
    (docs/derivations.md §11, "Parameter-dependent V for constant parameters"; certgen.bounds.family_pdl)."""

    states: str = Field(description="the coordinates of V: '(x, e)' (the unforced cascade) or 'x' (when e never "
                        "acts on x)")
    parameters: list[str] = Field(description="theta, in this order")
    box: dict[str, list[float]] = Field(description="the box, parameter -> [lo, hi]")
    tau_a_bound: float = Field(description="ln(chi) / a (0 when chi <= 1): for every constant theta in the box, "
                               "every switching signal with average dwell time above it (every N0) is GUES")
    a: float = Field(description="verified rate: V_p' <= -a V_p in every mode, at every theta in the box")
    chi: float = Field(description="verified jump gain: V_q(J x; theta) <= chi V_p(x; theta)")
    P0: list[Rows] = Field(description="per mode: P_p0 of V_p(v; theta) = v'(P_p0 + sum_i theta_i P_pi) v")
    P: dict[str, list[Rows]] = Field(description="per parameter theta_i: P_pi per mode")
    curvature_charge: float = Field(description="the multi-convexity relaxation's charge per unit of V (at most "
                                    "this much of the rate is spent on it)")
    status: Literal["passed"] = Field("passed", description="floating-point verification at the box's vertices")
    mdt_lower: FamilyWitness | None = Field(None, description="the lower end at N0 = 1: a destabilising periodic "
                                            "signal of one parameter value of the box (its corners and centre are "
                                            "searched), the one with the largest minimum dwell; null when none found")
    adt_lower: FamilyWitness | None = Field(None, description="the same for the ADT bound, at N0 = max(the spec's "
                                            "N0, 2)")


class SpecRef(_Frozen):
    name: str
    path: str
    sha256: str


#: the version of the certificate JSON contract; CHANGELOG.md says what each one changed. Baselines stored
#: with an older version stay comparable: ``validate --baseline`` reads only verdict, tau_a_bound and regional,
#: which every version has.
SCHEMA_VERSION = 6


class Certificate(_Frozen):
    schema_version: int = Field(SCHEMA_VERSION, description="version of this JSON contract (CHANGELOG.md)")
    certgen_version: str
    spec: SpecRef
    kind: str
    verdict: Literal["certified", "not-certified"]
    reasons: list[str]
    modes: list[ModeCert]
    pairs: list[PairCert] = Field(default_factory=list)
    chi_bar: float | None
    chi_exact: float | None
    chi_defchibar: float | None
    chi_pair: list[str] | None
    rho: float | None
    epsilon: float | None
    a: float | None
    a_mode: str | None
    tau_a_bound: float | None
    tau_a: float | None
    N0: float
    theorem: str
    objective: str = ""
    bounds: list[BoundEntry] = Field(default_factory=list)
    tau_a_periodic_lower: float | None = Field(
        None, description="largest dwell at which a periodic switching signal is unstable (necessary condition; "
        "unsampled loop)")
    regional: bool = Field(False, description="true when the certificate holds only on a declared region")
    region: RegionCert | None = None
    guarantee: str = Field("", description="what the certificate guarantees, in one sentence, with the price")
    dwell: DwellBrackets | None = Field(None, description="minimum dwell-time certificate and worst-case lower "
                                                          "bounds (linear cascades, with the comparisons)")
    tau_a_bound_n0: float | None = Field(None, description="with the spec's N0 = 1 only: the certified minimum dwell "
                                         "time, which is then an ADT bound (every dwell >= tau_a), when it is below "
                                         "the N0-uniform tau_a_bound")
    gain_cap: GainCap | None = Field(None, description="cascade min-bound designs: the ISS gain cap and its price")
    mode_dependent_adt: dict[str, float] | None = Field(
        None, description="cascade kind, global certificates: a bound tau_p per mode; every signal with "
        "N_p(s, t) <= N0 + T_p(s, t) / tau_p for each mode p (N_p: switches out of p in (s, t], T_p: time in p) and "
        "tau_p above these makes the unforced cascade GUES (same V_p; docs/derivations.md §3)")
    time_unit: str | None = Field(None, description="the spec's units.time, when it declares one")
    parameters: dict[str, float] | None = Field(
        None, description="the spec's named parameters at the values this certificate holds for (only those values: "
        "a declared range is not covered unless parameter_box says so)")
    parameter_box: dict[str, list[float]] | None = Field(
        None, description="ROBUST: the certificate holds for every parameter value in this box, constant or varying "
        "in time (one V_p per mode at every vertex of an enclosing polytope, docs/derivations.md §11)")
    parameter_units: dict[str, str] | None = Field(
        None, description="the units the spec declares for its named parameters (parameters.NAME.unit), for display; "
        "a parameter without one is absent")
    constant_parameters: ConstantParameterClaim | None = Field(
        None, description="families: the ADT bound for constant parameters with a V_p that depends on them (often "
        "far below tau_a_bound, which also covers parameters varying in time); None when not certified")
    skipped: list[str] = Field(default_factory=list, description="what this run did not compute, with the option "
                               "that computes it (never the verdict or the certificate's own bound)")
    flags: list[str] = Field(default_factory=list, description="claims that hold but are practically empty, each "
                             "with its number and the stated relative threshold (certgen.pipeline.flags)")
    checks: list[Check]
    sampling: Sampling | None = None
    V: dict[str, str] = Field(default_factory=dict, description="V_p per mode, LaTeX")
    W: str | None = Field(None, description="W, LaTeX")
    solver: dict[str, str] = Field(default_factory=dict)

    def shown_parameter(self, name: str, text: str) -> str:
        """``text`` (a parameter's value or range) followed by the parameter's unit, when the spec declares one."""
        unit = (self.parameter_units or {}).get(name)
        return f"{text} {unit}" if unit else text

    def shown_box(self, spec: str = "exact") -> str:
        """The parameter box as ``k in [1.5, 3] N/m, c in [1.5, 2.5] N s/m``, '' without one: the one place every
        report, summary and emitted source writes it. The box is the claim's scope, so its ends are printed exactly by
        default (the shortest text of the float, without a trailing ``.0``: a rounded end could widen the box); ``"r"``
        is repr, any other ``spec`` a format."""
        def f(v: float) -> str:
            if spec == "exact":
                text = repr(float(v))
                return text[:-2] if text.endswith(".0") else text
            return repr(v) if spec == "r" else format(v, spec)

        return ", ".join(self.shown_parameter(k, f"{k} in [{f(lo)}, {f(hi)}]")
                         for k, (lo, hi) in (self.parameter_box or {}).items())

    def shown_parameters(self, spec: str = ".6g") -> str:
        """The parameters' values as ``m = 1 kg, k = 2 N/m`` (format ``spec``), '' without any."""
        return ", ".join(self.shown_parameter(k, f"{k} = {format(v, spec)}")
                         for k, v in (self.parameters or {}).items())

    def to_json(self) -> str:
        """Deterministic JSON: sorted keys, repr floats (round-trip), no timestamp."""
        return json.dumps(self.model_dump(mode="json", by_alias=True), indent=2, sort_keys=True,
                          allow_nan=False) + "\n"


def certificate_json_schema() -> dict[str, object]:
    schema = Certificate.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "certgen certificate"
    return schema
