"""Fixed-rate rules in the certificate: the recommended periodic sampler of both channels (docs/petc.md §4).

The policy, stated once (README, "Which rule to implement"): among the periods tried, largest first, the
recommended rule is the first one certified with an ADT bound at most ``design.bound_factor`` (default
``BOUND_FACTOR``) times the smallest event-rule bound, the same factor the event rule's own design may give up
(or at most the spec's ``dwell.tau_a`` when one is given). Its mean and minimum inter-event
times are both ``h`` on each channel, and ``h`` is guaranteed by construction in every mode.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from certgen.bounds.petc import PetcCertificate, PetcLmis, PetcMode, PetcRule, certify_petc, petc_modes
from certgen.bounds.rule_lower import RuleWitness, rule_lower_bounds
from certgen.bounds.time_regularised import TrCertificate, TrRule, certify_time_regularised
from certgen.certificate import (
    REQUESTED,
    ChannelMinimum,
    Communication,
    DefaultRule,
    FixedRateRule,
    RuleLowerBound,
    RuleMode,
    Sampling,
)
from certgen.errors import NumericalError
from certgen.model.core import Model
from certgen.pipeline.options import RuleRequest
from certgen.simulate.fixed_rate import Scenario
from certgen.spec.schema import BOUND_FACTOR

#: a recommended rule may cost at most this factor on the event rule's certified bound
RULE_FACTOR = BOUND_FACTOR  # one policy for both kinds of rule (certgen.spec.schema.BOUND_FACTOR)
#: periods tried, as fractions of the ceiling (min h* of the linear modes; 1 s when every mode is nonlinear)
H_FRACTIONS = (0.75, 0.5, 0.35, 0.25, 0.15)
NODES = 6
#: grid segments per timer of a time-regularised certificate ((TR_NODES + 1)^2 matrices per mode)
TR_NODES = 3


def _rule(c: PetcCertificate | TrCertificate, modes: list[PetcMode], selection: str) -> FixedRateRule:
    if isinstance(c, TrCertificate):
        return FixedRateRule(
            kind="time_regularised", h=c.rule.wait,
            modes=[RuleMode(name=m.name, sigma_o=c.rule.sigma_o[i], sigma_c=c.rule.sigma_c[i])
                   for i, m in enumerate(modes)],
            tau_a_bound=c.tau_a_bound, decay_rate=c.a, jump_gain=c.mu, tick_gain=c.kappa,
            min_inter_event=c.rule.wait, nodes=c.nodes, status="passed",
            lyapunov=[[X.tolist() for X in row] for row in c.X],
            multipliers=[[[float(v)] for v in t] for t in c.tau], selection=selection)
    return FixedRateRule(
        kind="periodic" if c.rule.periodic else "petc", h=c.rule.h,
        modes=[RuleMode(name=m.name, sigma_o=c.rule.sigma_o[i], sigma_c=c.rule.sigma_c[i])
               for i, m in enumerate(modes)],
        tau_a_bound=c.tau_a_bound, decay_rate=c.a, jump_gain=c.mu, tick_gain=c.kappa, min_inter_event=c.rule.h,
        nodes=c.nodes, status="passed",
        lyapunov=[[X.tolist() for X in row] for row in c.X],
        multipliers=[t.tolist() for t in c.tau], selection=selection)


_MEMO: dict[tuple[object, ...], tuple[list[FixedRateRule], str]] = {}


def _key(modes: list[PetcMode], *rest: object) -> tuple[object, ...]:
    arrays = tuple((m.name, tuple(F.tobytes() for F in m.flow_vertices()), m.C.tobytes()) for m in modes)
    return (arrays, *rest)


def recommended_rule(model: Model, event_bound: float | None, tau_a: float | None,
                     h_star: float | None, n0: float = 1.0, factor: float = RULE_FACTOR
                     ) -> tuple[list[FixedRateRule], str]:
    """The recommended fixed-rate rule (a list of zero or one) and a note on the search.

    Parameters
    ----------
    model : Model
        The sampled-data model.
    event_bound : float or None
        The smallest certified ADT bound of the event rule (the reference of ``factor``; None when it has none).
    tau_a : float or None
        The spec's proposed ``dwell.tau_a``, which then is the target.
    h_star : float or None
        The ceiling of the periods tried: the smallest h*_p of the linear modes. None computes it here (by
        monodromy, as :func:`certgen.pipeline.sampled.periodic_baseline` does; over a parameter box the smallest
        h*_p at its vertices and sampled points, :func:`certgen.bounds.periodic_sampling.box_hstar_estimates`), or
        1 s when every mode is nonlinear.
    n0 : float
        The spec's chatter bound, for the lower end of the rule's bracket (:func:`bracket`).
    factor : float
        The rule's bound may be this many times ``event_bound`` (``design.bound_factor``).
    """
    modes = petc_modes(model, regional=True)
    if isinstance(modes, str):
        return [], f"no fixed-rate rule: {modes}"
    lin = [m for m, sm in zip(modes, model.sampled, strict=True) if sm.linear is not None]
    ceiling = h_star
    if ceiling is None and lin:
        from certgen.bounds import periodic_sampling as ps

        hs = [ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0] for sm in model.sampled if sm.linear is not None]
        ceiling = min(hs)
    if ceiling is None and model.sampled_family:
        from certgen.bounds.periodic_sampling import box_hstar_estimates

        # the smallest h*_p over the box's vertices and sampled points: only where the periods tried start
        est = [h for h in box_hstar_estimates(model).values() if h is not None]
        ceiling = min(est) if est else None
    if ceiling is None:
        ceiling = 1.0
    if not ceiling > 0:
        return [], "no fixed-rate rule: a mode's loop is unstable for every sampling period (h* = 0)"
    if len(modes) == 1:
        target, why = math.inf, "one mode: no switching, so no ADT bound to trade"
    elif tau_a is not None:
        target, why = tau_a, f"tau_a = {tau_a:.4g} proposed by the spec"
    elif event_bound is not None and math.isfinite(event_bound):
        from certgen.pipeline.flags import slowest_time_constant, trade_target

        target, floored = trade_target(event_bound, factor, slowest_time_constant(model))
        why = (f"the slowest time constant of the modes, {target:.4g}, above {factor:g} x the event rule's "
               f"smallest bound {event_bound:.4g}" if floored else
               f"{factor:g} x the event rule's smallest bound {event_bound:.4g}")
    else:
        target, why = math.inf, "no event-rule bound to compare with"
    key = _key(modes, ceiling, target, n0, None if model.region is None else model.region.describe())
    if key in _MEMO:
        # the same loop in the same process (validate, tests): the search is deterministic
        return _MEMO[key]
    rules, note = _search(modes, ceiling, target, why, lambda r: with_region(model, modes, r, n0))
    if rules:
        rules = [bracket(modes, rules[0].model_copy(update={"communication": communication(model, rules[0])}), n0)]
    _MEMO[key] = out = (rules, note)
    return out


def default_rule(s: Sampling, event_bound: float | None, event_regional: bool) -> DefaultRule:
    """The rule to implement (README, "Which rule to implement"), stated once for both kinds of rule.

    Among the certified rules whose bound is within ``design.bound_factor`` of the smallest event-rule bound
    (or below the spec's ``dwell.tau_a``), an implementable one comes first: the rule of ``sampling.rules[0]``
    (recommended or requested), whose triggered transmissions are at least its period apart on both channels in
    every mode by construction. Without one the default is the event rule of Theorem 2, and its guaranteed
    minimum is null (docs/inter_event_time.md).

    Parameters
    ----------
    s : Sampling
        The certificate's sampling block, with ``rules``, ``communication`` and ``periodic`` filled in.
    event_bound, event_regional : the certificate's ``tau_a_bound`` and ``regional`` (the event rule's claim).
    """
    h_star, how = s.periodic.known() if s.periodic is not None else (None, "no periodic baseline")
    if s.rules:
        r = s.rules[0]
        c = r.communication
        why = ("requested on the command line (--rule)" if r.requested else
               "the recommended fixed-rate rule (a guaranteed minimum inter-event time, and a bound within "
               f"the policy's target): {r.selection}")
        return DefaultRule(source="sampling.rules[0]", kind=r.kind, period=r.h, tau_a_bound=r.tau_a_bound,
                           regional=r.region is not None,
                           guaranteed_minimum=[ChannelMinimum(mode=m.name, output=r.min_inter_event,
                                                              input=r.min_inter_event) for m in r.modes],
                           output_mean=c.output_mean if c else None, input_mean=c.input_mean if c else None,
                           h_star=h_star, h_star_from=how, why=why)
    c = s.communication
    return DefaultRule(source="sampling.event_rule", kind="event", period=None, tau_a_bound=event_bound,
                       regional=event_regional,
                       guaranteed_minimum=[ChannelMinimum(mode=m.name, output=None, input=None) for m in s.modes],
                       output_mean=c.output_mean if c else None, input_mean=c.input_mean if c else None,
                       h_star=h_star, h_star_from=how,
                       why=f"no fixed-rate rule in this certificate ({s.rules_note}); the event rule, monitored "
                           "continuously, has no guaranteed minimum inter-event time (docs/inter_event_time.md)")


def with_region(model: Model, modes: list[PetcMode], r: FixedRateRule, n0: float) -> FixedRateRule | str:
    """The rule with its regional claim when the spec declares a region (docs/petc.md §8), unchanged without
    one, or why the claim fails (then there is no certificate: the enclosures hold on the region only)."""
    if model.region is None:
        return r
    if r.kind == "time_regularised":
        return "a region is declared: the time-regularised certificate is global only"
    from certgen.bounds.regional import rule_names, rule_region

    X = [[np.asarray(x, dtype=float) for x in row] for row in r.lyapunov]
    claim, why = rule_region(model.region, [m.name for m in modes], X, rule_names(modes[0].n, modes[0].ny),
                             r.jump_gain, r.tick_gain, n0, r.tau_a_bound, r.h)
    return why if claim is None else r.model_copy(update={"region": claim})


def communication(model: Model, r: FixedRateRule) -> Communication:
    """The rule over the standard scenario (docs/petc.md §5), simulated with each mode's own maps."""
    from certgen.model.core import nominal_model, sampled_functions
    from certgen.simulate.fixed_rate import scenario

    so, sg = tuple(m.sigma_o for m in r.modes), tuple(m.sigma_c for m in r.modes)
    rule = TrRule(r.h, so, sg) if r.kind == "time_regularised" else PetcRule(r.h, so, sg)
    # a family's communication is that of its member at the spec's values (evidence, as simulate runs it)
    fns = [sampled_functions(sm) for sm in nominal_model(model).sampled]
    return communication_of(scenario(fns, model.n_c, rule, r.tau_a_bound))


def communication_of(sc: Scenario) -> Communication:
    """The certificate's record of a standard-scenario run (docs/petc.md §5)."""
    return Communication(output_mean=sc.output_mean, input_mean=sc.input_mean, output_min=sc.output_min,
                         input_min=sc.input_min, output_events=sc.output_events, input_events=sc.input_events,
                         forced=sc.forced, runs=sc.runs, converged=sc.converged)


def _search(modes: list[PetcMode], ceiling: float, target: float, why: str,
            accept: Callable[[FixedRateRule], FixedRateRule | str] | None = None) -> tuple[list[FixedRateRule], str]:
    """The first (largest) period tried that certifies within ``target``; ``accept`` may complete the rule (its
    regional claim) or refuse it with a reason, and the search then goes on with the next period."""
    tried: list[str] = []
    lmis = PetcLmis(modes, NODES)  # one compile per SDP structure for every period tried
    for f in H_FRACTIONS:
        h = f * ceiling
        rule = PetcRule(h, (0.0,) * len(modes), (0.0,) * len(modes))
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                c = certify_petc(modes, rule, nodes=NODES, tau_a_max=target, lmis=lmis)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError, NumericalError) as exc:
            tried.append(f"h = {h:.4g} s: {exc}")
            continue
        if c.ok and c.tau_a_bound <= target:
            sel = (f"the largest period tried ({', '.join(f'{g:g}' for g in H_FRACTIONS)} x {ceiling:.4g} s) that "
                   + (f"certifies with tau_a bound <= {target:.4g} ({why})" if math.isfinite(target) else
                      f"certifies ({why})"))
            r = _rule(c, modes, sel)
            done = accept(r) if accept is not None else r
            if isinstance(done, str):
                tried.append(f"h = {h:.4g} s: {done}")
                continue
            return [done], sel
        tried.append(f"h = {h:.4g} s: " + (f"bound {c.tau_a_bound:.4g} > {target:.4g}" if c.ok else c.reason))
    return [], "no fixed-rate rule certified: " + "; ".join(tried)


def requested_rule(model: Model, req: RuleRequest, tau_a: float | None,
                   n0: float = 1.0) -> tuple[list[FixedRateRule], str]:
    """Certify the rule the user asked for (``--rule``), with its communication over the standard scenario.

    Returns a list of zero or one rule and a note; the note says why a rule that was not certified failed.
    With a spec ``dwell.tau_a`` the search stops at the first verified bound at or below it.
    """
    modes = petc_modes(model, regional=req.kind != "time_regularised")
    label = (f"{req.kind} rule at {'T' if req.kind == 'time_regularised' else 'h'} = {req.period!r} s"
             + (f", sigma = {req.sigma!r}" if req.kind != "periodic" else ""))
    if isinstance(modes, str):
        return [], f"the {REQUESTED} {label} cannot be certified: {modes}"
    P = len(modes)
    sig = (0.0 if req.kind == "periodic" else req.sigma,) * P
    target = tau_a if tau_a is not None and P > 1 else None
    c: PetcCertificate | TrCertificate
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if req.kind == "time_regularised":
                c = certify_time_regularised(modes, TrRule(req.period, sig, sig), nodes=TR_NODES, tau_a_max=target)
            else:
                c = certify_petc(modes, PetcRule(req.period, sig, sig), nodes=NODES, tau_a_max=target)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, NumericalError) as exc:
        return [], f"the {REQUESTED} {label} was not certified: {exc}"
    if not c.ok:
        return [], f"the {REQUESTED} {label} was not certified: {c.reason}"
    r = with_region(model, modes, _rule(c, modes, f"{REQUESTED} on the command line (--rule): {label}"), n0)
    if isinstance(r, str):
        return [], f"the {REQUESTED} {label} was not certified: {r}"
    return [bracket(modes, r.model_copy(update={"communication": communication(model, r)}), n0)], r.selection


#: the bracket's search: signal periods up to this multiple of the rule's bound (and at most RULE_LOWER_TICKS
#: ticks), dwells and phase on a grid of h / RULE_LOWER_SUB
RULE_LOWER_SPAN = 2.0
RULE_LOWER_TICKS = 80
RULE_LOWER_SUB = 4


def lower_bounds(ws: Sequence[RuleWitness], modes: Sequence[PetcMode]) -> list[RuleLowerBound]:
    """The certificate's form of the witnesses of :mod:`certgen.bounds.rule_lower` (mode names for indices)."""
    return [RuleLowerBound(bound=w.bound, n0=w.n0, modes=[modes[i].name for i in w.modes], dwells=list(w.dwells),
                           phase=w.phase, rho=w.rho) for w in ws]


def bracket(modes: list[PetcMode], r: FixedRateRule, n0: float) -> FixedRateRule:
    """The rule with the lower end of its bracket (docs/petc.md §7): destabilising two-mode signals of its own
    loop, for the spec's ``n0`` and for every N0, found by exact monodromy (periodic rules on linear modes)."""
    if len(modes) < 2:
        return r.model_copy(update={"lower_note": "one mode: no switching signal to search"})
    if r.kind != "periodic":
        return r.model_copy(update={"lower_note": f"not searched: a {r.kind} rule's loop is not linear "
                                    "(its transmissions depend on the state)"})
    if any(m.joint is not None for m in modes):
        return r.model_copy(update={"lower_note": "not searched: a mode ranges over a parameter box (one member's "
                                    "destabilising signal would bound the family's claim from below, but each "
                                    "member's monodromy is not searched)"})
    if any(len(m.flow_vertices()) != 1 for m in modes):
        return r.model_copy(update={"lower_note": "not searched: a mode is nonlinear (its loop has no exact "
                                    "monodromy)"})
    span = RULE_LOWER_SPAN * max(r.tau_a_bound, r.h)
    if not math.isfinite(span):
        return r.model_copy(update={"lower_note": "not searched: the rule has no finite bound"})
    with np.errstate(all="ignore"):
        ws, count, _ = rule_lower_bounds(modes, r.h, n0, span, sub=RULE_LOWER_SUB, max_periods=RULE_LOWER_TICKS)
    L = min(span, RULE_LOWER_TICKS * r.h)
    how = (f"two-mode periodic signals with period a whole number of ticks up to {L:.4g} s, dwells and the phase "
           f"of the first switch on a grid of h/{RULE_LOWER_SUB}, {count} signals, spectral radius of the exact "
           "monodromy > 1 + 1e-9")
    lower = lower_bounds(ws, modes)
    return r.model_copy(update={"lower": lower, "lower_note": how if lower else f"none found ({how})"})


def _ceiling(h_star_modes: dict[str, float | None]) -> float | None:
    """The search's ceiling: the smallest h*_p of the linear modes (``sampling.periodic.h_star_modes``)."""
    hs = [h for h in h_star_modes.values() if h is not None]
    return min(hs) if hs else None


def _search_task(args: tuple[object, float | None, float | None, float, float]) -> tuple[list[FixedRateRule], str]:
    """The recommended rule of a spec, from the spec alone (in a child process: the Model is rebuilt here, and
    its h* computed again, as the parent's periodic baseline does)."""
    from certgen.bounds.periodic_sampling import hstar_per_mode
    from certgen.model.core import build_model
    from certgen.spec.parameters import Family
    from certgen.spec.schema import Spec

    source, event_bound, tau_a, n0, factor = args
    assert isinstance(source, tuple) and len(source) == 2  # (the spec, its box or None): start_recommended_rule
    spec: Spec = source[0]
    family: Family | None = source[1]
    model = build_model(spec, family)
    return recommended_rule(model, event_bound, tau_a, _ceiling(hstar_per_mode(model)), n0, factor)


class PendingRule:
    """The recommended rule, being searched (:func:`start_recommended_rule`); :meth:`result` waits for it."""

    def __init__(self, model: Model, args: tuple[object, float | None, float | None, float, float],
                 parallel: bool) -> None:
        from certgen.pipeline.background import Background

        self._model, self._args = model, args
        self._task = Background(_search_task, args, parallel)

    def result(self, h_star_modes: dict[str, float | None]) -> tuple[list[FixedRateRule], str]:
        """The rules and the note, the same as the in-process search gives (the search is deterministic).
        ``h_star_modes`` is the baseline's h* per mode, the ceiling of an in-process search."""
        _, event_bound, tau_a, n0, factor = self._args
        out: tuple[list[FixedRateRule], str] = self._task.result(
            lambda: recommended_rule(self._model, event_bound, tau_a, _ceiling(h_star_modes), n0, factor))
        return out

    def cancel(self) -> None:
        """The answer is no longer wanted (the search's reference changed)."""
        self._task.cancel()


def start_recommended_rule(spec: tuple[object, object], model: Model, event_bound: float | None,
                           tau_a: float | None, n0: float, parallel: bool = False,
                           factor: float = RULE_FACTOR) -> PendingRule:
    """Start the search of :func:`recommended_rule` for ``spec``, the spec and its parameter box (or None), whose
    Model is ``model``: with ``parallel`` in a
    child process when :envvar:`CERTGEN_PARALLEL` allows and the machine has two cores or more, else at
    :meth:`PendingRule.result`.

    The child, forked from the fork server and not from this process (a fork of this one could inherit a lock held
    by a solver or BLAS thread), rebuilds the Model from the spec; both paths run the same deterministic search, so
    the certificate's bytes do not depend on it.
    """
    return PendingRule(model, (spec, event_bound, tau_a, n0, factor), parallel)
