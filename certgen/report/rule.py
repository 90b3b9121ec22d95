"""The event rule in words (terminal, reports) and what the certificate says about inter-event times."""

from __future__ import annotations

from certgen.bounds.filters import FilterGains
from certgen.certificate import (
    HSTAR_SCAN_LIMIT,
    Communication,
    DefaultRule,
    FixedRateRule,
    PeriodicBaseline,
    Sampling,
    rounding_level,
    rule_requested,
)
from certgen.numeric import fmt_down, fmt_up


def event_rule_text(fg: list[FilterGains], eta0: float = 1.0, regional: bool = False) -> str:
    lines = ["Event rule (monitored continuously), per active mode p:"]
    for f in fg:
        lines.append(
            f"  mode {f.name}: eta_o' = -{f.beta_o:.6g} eta_o + {f.rho_o:.6g} |y|^2 + {f.gammaf_o:.6g} |y - y_d|^2;"
            f" send y when |y - y_d| >= {f.mu_o:.6g} sqrt(eta_o)")
        lines.append(
            f"  {' ' * (len(f.name) + 5)} eta_c' = -{f.beta_c:.6g} eta_c + {f.rho_c:.6g} |z|^2/4 + "
            f"{f.gammaf_c:.6g} |z - z_d|^2; send u when |z - z_d| >= {f.mu_c:.6g} sqrt(eta_c)")
    init = ("(any positive value)" if not regional else
            "(regional certificate: V(x0, e0) + eta_o(0) + eta_c(0) must lie below the initial level)")
    lines.append(f"  initial filter states eta_o(0) = eta_c(0) = {eta0:g} {init}; at a switch "
                 "resample both channels (y_d = h_q(x), z_d = z), keep eta_o, eta_c.")
    # the certificate is about the exact coefficients, not these rounded ones, which a reader might copy
    lines.append("  (coefficients shown to 6 digits; implement the certified ones, in full precision: sampling.modes "
                 "in the JSON, or the trigger sources that analyze --format code writes)")
    return "\n".join(lines)


INTER_EVENT = ("No guaranteed positive lower bound on inter-event times is derived for this filter in the "
               "quadratic case (the paper defers to Tanwani & Teel 2015, Thm. 2, under extra assumptions); "
               "certgen simulate reports the observed minimum.")


def periodic_text(pb: PeriodicBaseline) -> str:
    """The periodic baseline in words: h* per mode and the certified periodic samplers with their bounds."""
    def one(v: float | None) -> str:
        # a mode stable up to the scan's limit is reported at the limit: a lower bound of its h*_p
        return "not computed" if v is None else f"{v:.4g} s" if v < HSTAR_SCAN_LIMIT else f">= {v:.4g} s"

    modes = ", ".join(f"{k} {one(v)}" for k, v in pb.h_star_modes.items())
    if pb.h_star is None:
        return f"Periodic sampling of both channels: h*_p = {modes}; {pb.note}."
    head = f"Periodic sampling of both channels: h* = {pb.h_star:.4g} s (per mode: {modes}; {pb.method})."
    if not pb.certified:
        return f"{head} No periodic sampler certified: {pb.note}."
    # a certified period in full (repr): a rounded one is another rule, which the certificate does not cover
    rows = "; ".join(f"every {c.h!r} s ({c.h / pb.h_star:.2g} h*): tau_a > {fmt_up(c.tau_a_bound)}"
                     for c in pb.certified)
    # the newcomer trial read these beside the recommended rule's larger bound at the same period: the clock differs
    return (f"{head} Certified periodic samplers, with the clock restarted at each switch (another implementation "
            f"than the recommended fixed-rate rule's one global clock, so another bound at the same h): {rows} "
            f"({pb.note}).")


def _bracket_text(r: FixedRateRule) -> str:
    """The lower end of the rule's bracket (docs/petc.md §7), or nothing when none was searched or found."""
    if not r.lower:
        return ""
    w = max(r.lower, key=lambda x: x.bound)
    # a lower end, from a floating-point spectral radius: printed rounded down
    parts = [f"{fmt_down(b.bound)} for {'every N0' if b.n0 is None else f'N0 = {b.n0:g}'}" for b in r.lower]
    ratio = f" ({r.tau_a_bound / w.bound:.2g}x)" if w.bound > 0 and r.tau_a_bound > 0 else ""
    return (f"Bracket: switching {w.modes[0]} {w.dwells[0]:.4g} s / {w.modes[1]} {w.dwells[1]:.4g} s (first switch "
            f"{w.phase:.4g} s after a tick) destabilises this rule's loop (spectral radius {w.rho:.6g}), so no "
            f"certificate of this rule can go below tau_a {' or '.join(parts)}; certified {fmt_up(r.tau_a_bound)}"
            f"{ratio}. ")


def _communication_text(r: FixedRateRule, h_star: float | None) -> str:
    """The rule's figures over the standard scenario (docs/petc.md §5), as fractions of h* when known."""
    return scenario_text(r.communication, h_star)


def scenario_text(c: Communication | None, h_star: float | None) -> str:
    """Standard-scenario figures of any rule (docs/petc.md §5), as fractions of h* when known."""
    if c is None:
        return ""

    def t(v: float | None) -> str:
        if v is None:
            return "none"
        return f"{v:.4g} s" + (f" ({v / h_star:.2f} h*)" if h_star else "")

    return (f"Standard scenario ({c.runs} runs, docs/petc.md §5): mean time between triggered transmissions "
            f"{t(c.output_mean)} output, {t(c.input_mean)} input; minimum {t(c.output_min)} / {t(c.input_min)}; "
            f"{c.forced} forced at switches; " + ("every run converged. " if c.converged else
                                                  "NOT every run reached |x| <= 1e-2 |x0|. "))


def fixed_rate_text(rules: list[FixedRateRule], note: str, h_star: float | None = None) -> str:
    """The recommended (or requested) rule in words (docs/petc.md §4, docs/time_regularised.md), with its
    communication over the standard scenario (as fractions of ``h_star`` when given), or why there is none."""
    if not rules:
        if rule_requested(rules, note):
            return f"Requested sampling rule: not certified ({note})."
        return f"Recommended rule for a fixed-rate loop: none ({note})."
    r = rules[0]
    bound = f"tau_a > {fmt_up(r.tau_a_bound)}" if r.tau_a_bound > 0 else "the single mode"
    scope = (f"REGIONAL: exponential stability for initial states with v0' X(s) v0 < "
             f"{fmt_down(r.region.initial_level)}, which stay inside the declared region; sampling.rules[0].region"
             if r.region is not None else "global exponential stability")
    certified = (f"Certified for {bound} ({scope}, decay rate {fmt_down(r.decay_rate, 3)}/s of V, "
                 f"switch gain {fmt_up(r.jump_gain)}); guaranteed minimum time between triggered transmissions "
                 f"{fmt_down(r.min_inter_event)} s on both channels in every mode (forced ones at switches apart). ")
    if len(r.modes) > 1 and rounding_level(r.jump_gain):
        certified += (f"The bound is rounding-level (switch gain 1 + {r.jump_gain - 1:.2g}, at the scale of the "
                      "verification's rounding allowance): read it as 'switch at any rate'. ")
    certified += _bracket_text(r) + _communication_text(r, h_star)
    if r.kind == "time_regularised":
        return (f"Time-regularised rule: each channel waits T = {r.h!r} s after its last transmission, then "
                "sends y as soon as |y - y_d| > sigma_o |y| (u as soon as |z - z_d| > sigma_c |z|), monitored "
                "continuously; a switch sends both channels and restarts both timers. "
                + certified + f"Chosen as {r.selection}.")
    what = ("sample both channels every tick" if r.kind == "periodic" else
            "at each tick send y iff |y - y_d| > sigma_o |y| and u iff |z - z_d| > sigma_c |z|")
    head = "Requested" if r.requested else "Recommended"
    return (f"{head} rule for a fixed-rate loop: ticks every h = {r.h!r} s, {what}; a switch sends both "
            "channels and does not restart the clock. " + certified + f"Chosen as {r.selection}.")


def event_design_text(s: Sampling, tau_bound: float | None = None) -> str:
    """How the event rule's thresholds were designed, its price in bound (``tau_bound``: the certificate's), and its
    standard-scenario figures."""
    h_star = s.periodic.known()[0] if s.periodic is not None else None
    th = s.thresholds
    out = ""
    if th is not None:
        out = (f"Event thresholds: smallest relative threshold theta = {fmt_down(th.theta, 3)} (|y - y_d|^2 >= "
               "theta |y|^2 near the filters' steady state)")
        if th.target is not None:
            why = (f"within {th.factor:g} x the min-bound search's bound" if th.target_from == "bound_factor" else
                   "within the slowest time constant of the modes" if th.target_from == "slowest_time_constant"
                   else "below the proposed tau_a")
            out += f", the largest uniform value whose bound stays {why} (target {th.target:.4g} s)"
        if th.rate_target is not None and th.fastest_rate is not None:
            out += (f", the largest uniform value that keeps the decay rate {fmt_down(th.rate_target)}/s (one mode: no "
                    f"bound to trade; 1/{th.factor:g} of the floored design's {fmt_down(th.fastest_rate)}/s)")
        elif th.smallest_bound is not None:
            out += f"; that search, the same LMI with the D1-D3 floor, gave {th.smallest_bound:.4g} s"
            if th.target_from == "bound_factor" and tau_bound is not None and tau_bound < th.smallest_bound:
                # both at chi ~ 1: the search's bisection on chi does not resolve what the final re-solve finds
                out += " (the default's own bound is below it: both are near chi = 1)"
        out += ". "
    if s.event_lower is not None:
        out += (f"On its own sampled loop, cyclic switching with every dwell {fmt_down(s.event_lower)} s makes the "
                "event rule's loop grow (simulated evidence, not a certificate): as far as that simulation shows, no "
                "bound below that is true for this rule. ")
    sc = scenario_text(s.communication, h_star)
    if sc:
        out += "Event rule, " + sc[0].lower() + sc[1:]
    elif s.communication_note:
        out += f"Event rule: {s.communication_note}. "
    return out.strip()


_KIND = {"periodic": "periodic sampling of both channels every tick of a fixed-rate loop",
         "petc": "a tick rule on a fixed-rate loop (each channel examined every tick)",
         "time_regularised": "time-regularised event triggering (each channel waits after its last transmission)",
         "event": "the event rule of Theorem 2, monitored continuously"}


def default_rule_text(d: DefaultRule) -> str:
    """The rule to implement in one sentence: kind, period, bound, guaranteed minima per mode and channel, and
    the standard scenario's means as fractions of h* (README, "Which rule to implement")."""
    # the period in full: the certificate covers exactly this value (a rounded one is another rule)
    period = "" if d.period is None else f", {'T' if d.kind == 'time_regularised' else 'h'} = {d.period!r} s"
    bound = ("no bound" if d.tau_a_bound is None else "one mode, no switching" if d.tau_a_bound == 0 else
             f"tau_a > {fmt_up(d.tau_a_bound)}") + (", REGIONAL" if d.regional else "")
    one_mode = len(d.guaranteed_minimum) == 1
    mins = {(m.output, m.input) for m in d.guaranteed_minimum}
    if all(o is None and i is None for o, i in mins):
        guaranteed = "no guaranteed minimum inter-event time"
    elif len(mins) == 1:
        o, i = next(iter(mins))
        guaranteed = (f"guaranteed minimum time between triggered transmissions {_t(o)} output / {_t(i)} input"
                      + ("" if one_mode else " in every mode"))
    else:
        guaranteed = "guaranteed minimum time between triggered transmissions " + "; ".join(
            f"{m.mode} {_t(m.output)} / {_t(m.input)}" for m in d.guaranteed_minimum)

    def frac(v: float | None) -> str:
        return "-" if v is None or not d.h_star else f"{v / d.h_star:.2f}"

    means = ("" if d.output_mean is None and d.input_mean is None else
             f"; standard scenario mean {_t(d.output_mean)} / {_t(d.input_mean)}"
             + (f" = {frac(d.output_mean)} / {frac(d.input_mean)} h* (h* = {d.h_star:.4g} s: {d.h_star_from})"
                if d.h_star else ""))
    # one mode: no switch, so no forced transmissions to set apart
    forced = "" if one_mode else "; forced transmissions at switches apart"
    return f"{_KIND[d.kind]}{period}; {bound}; {guaranteed}{means} ({d.source}{forced})"


def _t(v: float | None) -> str:
    return "none" if v is None else f"{fmt_down(v)} s"
