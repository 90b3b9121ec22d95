"""Sampling stage: dynamic filters, event thresholds (D1-D3) and the ADT bound of Theorem 2.

Quadratic instantiation (derivation and the table of printed-vs-derived formulas:
docs/derivations.md §4-§5). Per mode, with V_p = w V_o + V_c and S = V_p + eta_o + eta_c:

    eta_o' = -beta_o eta_o + rho_o |y|^2   + gamma_o^f |y - y_d|^2,   event |y - y_d| >= mu_o sqrt(eta_o)
    eta_c' = -beta_c eta_c + rho_c |z|^2/4 + gamma_c^f |z - z_d|^2,   event |z - z_d| >= mu_c sqrt(eta_c)

On the flow set S' <= -k_o V_o - k_c V_c - k_eo eta_o - k_ec eta_c with

    k_o  = w a_o - gamma_c - rho_c / (2 lambda_min(P_o))
    k_c  = a_c - rho_o ||C||^2 / lambda_min(P_c) - rho_c / (2 lambda_min(P_c))
    k_eo = beta_o - (w gamma_o + gamma_o^f) mu_o^2
    k_ec = beta_c - (gamma_c_d + gamma_c^f) mu_c^2

so S' <= -r_p S with r_p = min(k_o / w, k_c, k_eo, k_ec). Theorem 2 with psi(s) = c0 s and
r = lambda c0 = min_p r_p: zeta* = ln(max(chi, 1)) / c0 and the condition lambda tau_a > zeta*,
i.e. tau_a > ln(max(chi, 1)) / r. D2-D3 (quadratic, errata fixed) choose
mu_o^2 = (1 - lambda) beta_o / ((w + 1) gamma_o), mu_c^2 = (1 - lambda) beta_c / (2 gamma_c_d),
rho_o = (1 - lambda) a_c lambda_min(P_c) / (2 ||C||^2),
rho_c = (1 - lambda) min(a_c lambda_min(P_c), 2 gamma_c lambda_min(P_o)), with beta_o = a_o, beta_c = a_c and
the filters using the ISS gains gamma_o (of L4) and gamma_c_d (the gain of |d_z|^2 in L5).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np

import certgen
from certgen.bounds.cascade import ModeGains, identity_switch_gains, worst_pair
from certgen.bounds.filters import ETA0, FilterGains, filter_coefficients
from certgen.bounds.petc import PetcMode, petc_modes
from certgen.bounds.theorem2 import Theorem2, theorem2, theorem2_bound
from certgen.certificate import (
    BoundEntry,
    Certificate,
    Check,
    FixedRateRule,
    PeriodicBaseline,
    PeriodicPeriod,
    RuleLowerBound,
    Sampling,
    SamplingMode,
    SpecRef,
    ThresholdDesign,
)
from certgen.check.sampled import sampled_checks
from certgen.design.min_bound_sampled import ISS_BACKOFF, SampledDesign
from certgen.design.objectives import OBJECTIVES
from certgen.errors import NumericalError
from certgen.model.core import Model, build_model, nominal_model
from certgen.numeric import fmt_down, fmt_up, round_up
from certgen.pipeline import progress
from certgen.pipeline.flags import claim_flags, slowest_time_constant, trade_target
from certgen.pipeline.options import Options
from certgen.pipeline.rules import communication_of
from certgen.report.rule import INTER_EVENT, event_rule_text
from certgen.spec.load import LoadedSpec
from certgen.spec.schema import BOUND_FACTOR

# --- checks ---------------------------------------------------------------------------------------


# --- the whole sampled analysis -------------------------------------------------------------------


D13 = "Theorem 2, quadratic V_p = 4 nu_bar V_o + V_c with D1-D3 filters (derived, errata fixed)"
LMI_FLOOR = ("Theorem 2, flow-set decrease as one LMI per mode (filters from the LMI, not from D1-D3), relative "
             "thresholds floored at the D1-D3 rule's")
LMI_FREE = "Theorem 2, flow-set decrease as one LMI per mode, no threshold floor"
LMI_MAX = ("Theorem 2, flow-set decrease as one LMI per mode, relative thresholds raised to the largest uniform value "
           "whose bound stays within the target (design.threshold_floor: max)")
#: what a certificate over a parameter box leaves out, and why (docs/derivations.md §11)
BOX_SKIPPED = ("not computed over a parameter box: h* and the certified periodic samplers (clock restarted at each "
               "switch) rest on e^{A h}, which the box's vertices do not cover; certgen sweep --compare computes them "
               "value by value (the fixed-rate rule search, whose conditions are affine in the flow matrix, covers "
               "the box)")
#: the event rule's own-loop lower bound is scanned from this fraction of the smallest bound upwards
LOWER_START = 0.5
#: the target is this much below a proposed tau_a, so that tau_a > bound holds with room for rounding
TARGET_MARGIN = 1e-3
DIRECT_MAX = ("direct: one full quadratic form on (x, e) per mode in S, largest uniform thresholds at the same "
              "target (comparison, not the paper's cascade construction)")
DIRECT = ("direct: one full quadratic form on (x, e) per mode in S, same flow-set LMI and threshold floor "
          "(comparison, not the paper's cascade construction)")
#: how every theorem line of a flow-set LMI design begins
LMI_THEOREM = ("Theorem 2 (quadratic V_p, linear filters, psi(s) = c0 s), with the flow-set decrease certified "
               "directly as one LMI per mode")


def comm_target(smallest: float, tau_a: float | None, factor: float, d13_bound: float | None,
                tau_slow: float | None = None) -> tuple[float | None, bool]:
    """The bound the largest-threshold design may reach: just below ``tau_a`` when the spec proposes one, else
    :func:`certgen.pipeline.flags.trade_target` (``factor`` x the smallest bound with the D1-D3 floor, at least
    the slowest time constant ``tau_slow``); never above the D1-D3 design's own bound (whose rule would then be
    at least as good a choice). None when that leaves nothing to trade. The flag says the floor set it."""
    t, floored = (tau_a * (1 - TARGET_MARGIN), False) if tau_a is not None else trade_target(smallest, factor,
                                                                                               tau_slow)
    if d13_bound is not None:
        t = min(t, d13_bound * (1 - TARGET_MARGIN))
    return (t if t > smallest * (1 + TARGET_MARGIN) else None), floored


def _thresholds_text(t2: Theorem2) -> str:
    from certgen.design.min_bound_sampled import floors_of

    th = [v for pair in floors_of(t2.filters) for v in pair]
    mus = [min(f.mu_o, f.mu_c) for f in t2.filters]
    return f"min mu = {fmt_down(min(mus), 3)}, min relative threshold theta = {fmt_down(min(th), 3)}"


def _side_by_side(loaded: LoadedSpec, model: Model, objective: str, lam: float, t2: Theorem2, lmi_used: bool,
                  d13: Theorem2, floors: tuple[tuple[float, float], ...], checks: list[Check], proofs: list[Check],
                  compare: bool = True, floored: bool = True, max_used: bool = False,
                  target: float | None = None, rate_target: float | None = None, full: bool = False
                  ) -> tuple[list[BoundEntry], float | None]:
    """Theorem 2's bound under every objective and construction, and the periodic lower bound of the
    unsampled loop. ``t2`` is the certificate's design, ``d13`` the D1-D3 design of the per-block objective
    (the same as ``t2`` unless the LMI design was chosen) and ``floors`` the relative thresholds of ``d13``.
    Without ``full`` the searches that only price the design are left out (:data:`FULL_ONLY`): the direct
    constructions and the design with no threshold floor, each a bound search of its own."""
    from certgen.bounds.periodic import periodic_lower_bound
    from certgen.design.min_bound_sampled import direct_bound
    from certgen.errors import NumericalError
    from certgen.pipeline.modes import design_modes

    status = "failed" if any(c.status == "failed" for c in checks) else (
        "proved" if proofs and all(c.status == "proved" for c in proofs)
        and not any(sm.nonlinear for sm in model.sampled) else "passed")
    own = (LMI_MAX if max_used else LMI_FLOOR if floored else LMI_FREE) if lmi_used else D13
    out: list[BoundEntry] = [BoundEntry(objective=objective, construction=own,
                                    tau_a_bound=t2.tau_bound, status=status,
                                    detail="the certificate's objective" + (f"; {_thresholds_text(t2)}"
                                                                            if lmi_used else ""))]
    nonlinear = any(sm.nonlinear for sm in model.sampled)
    for other in (o for o, s in OBJECTIVES.items() if not s.searches_bound):
        if not compare or other == objective or (nonlinear and other == "lyapunov"):
            continue
        if other == "max-decay" and lmi_used:  # the fallback design, already computed
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=d13.tau_bound, status="passed",
                                  detail="P verified by eigenvalues; not grid-checked"))
            continue
        try:
            st = design_modes(loaded, model, other, sampled=True)
            gains = st.gains
            val = None if st.reasons else theorem2(model, gains, lam).tau_bound
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=val, status="passed",
                                  detail="P verified by eigenvalues; not grid-checked"))
        except NumericalError as exc:
            out.append(BoundEntry(objective=other, construction=D13, tau_a_bound=None, status="error",
                                  detail=str(exc)))
    if compare and not any(m.given is not None for m in model.modes):
        runs: list[tuple[str, str, tuple[tuple[float, float], ...] | None]] = []
        if not lmi_used or not floored or max_used:
            # beside the largest-threshold design: the bound it gave up (the price of its communication)
            runs.append(("min-bound" + (", D1-D3 floor" if max_used else ""), LMI_FLOOR, floors))
        if full and (not lmi_used or floored):
            runs.append(("min-bound, no threshold floor", LMI_FREE, None))
        for name, construction, fl in runs:
            try:
                _, t2o = _min_bound_design(model, lam, fl)
                warn = ("; the bound and the communication trade off: this rule samples far more often"
                        if fl is None else "")
                out.append(BoundEntry(objective=name, construction=construction, tau_a_bound=t2o.tau_bound,
                                      status="passed", detail="verified by generalised eigenvalues, not grid-checked "
                                      f"here; {_thresholds_text(t2o)}{warn}"))
            except NumericalError as exc:
                out.append(BoundEntry(objective=name, construction=construction, tau_a_bound=None, status="error",
                                      detail=str(exc)))
        if full and max_used and (target is not None or rate_target is not None):
            from certgen.design.min_bound_sampled import direct_max_threshold, floors_of

            theta_own = min(v for pair in floors_of(t2.filters) for v in pair)
            try:
                val, theta, _ = direct_max_threshold(model, floors, target or 0.0, rate_target)
                out.append(BoundEntry(objective="min-bound, largest thresholds", construction=DIRECT_MAX,
                                      tau_a_bound=val, status="passed",
                                      detail=f"theta = {theta:.3g} at the certificate's target, against its "
                                      f"{theta_own:.3g} ({theta / theta_own:.2f}x): what the cascade form of V_p "
                                      "costs; rate by generalised eigenvalues, chi exact; not part of the "
                                      "certificate"))
            except NumericalError as exc:
                out.append(BoundEntry(objective="min-bound, largest thresholds", construction=DIRECT_MAX,
                                      tau_a_bound=None, status="error", detail=str(exc)))
        if full:
            try:
                val, _ = direct_bound(model, floors)
                out.append(BoundEntry(objective="min-bound", construction=DIRECT, tau_a_bound=val, status="passed",
                                      detail="rate by generalised eigenvalues, chi exact; not part of the "
                                      "certificate"))
            except NumericalError as exc:
                out.append(BoundEntry(objective="min-bound", construction=DIRECT, tau_a_bound=None, status="error",
                                      detail=str(exc)))
    # the scan's horizon leaves out what only --full computes, so that --full adds entries and moves nothing else
    priced = {LMI_FREE, DIRECT, DIRECT_MAX} - {own}
    known = [b.tau_a_bound for b in out if b.tau_a_bound is not None and b.construction not in priced]
    lower = periodic_lower_bound(model, 2 * max(known + [1.0]), simulate=compare, key=loaded.key)
    return out, lower


def _min_bound_design(model: Model, lam: float, floors: tuple[tuple[float, float], ...] | None
                      ) -> tuple[list[ModeGains], Theorem2]:
    """Gains, filters, rate and chi from certgen.design.min_bound_sampled, verified, in Theorem 2's terms; ``floors``
    are the per-mode (theta_o*, theta_c*) the final relative thresholds must reach (None: no floor)."""
    from certgen.design.min_bound_sampled import design_sampled_min_bound

    progress.stage("bound search (flow-set LMI)")
    return _in_theorem2_terms(model, lam, design_sampled_min_bound(model, floors))


def _max_threshold_design(model: Model, lam: float, base: tuple[tuple[float, float], ...], target: float,
                          rate: float | None = None) -> tuple[list[ModeGains], Theorem2]:
    """As :func:`_min_bound_design`, for the largest uniform relative threshold (at least ``base``) whose bound is at
    most ``target``, or (one mode) at the decay rate ``rate``
    (certgen.design.min_bound_sampled.search_sampled_max_threshold)."""
    from certgen.design.min_bound_sampled import design_sampled_max_threshold

    progress.stage("threshold search (flow-set LMI, bound within the target)")
    return _in_theorem2_terms(model, lam, design_sampled_max_threshold(model, base, target, rate=rate))


def _in_theorem2_terms(model: Model, lam: float, d: SampledDesign) -> tuple[list[ModeGains], Theorem2]:
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import verify
    from certgen.design.min_bound import certified_rate

    gains: list[ModeGains] = []
    filters: list[FilterGains] = []
    for sm, Pc, W, gk, r in zip(model.sampled, d.P_c, d.W, d.gains, d.rates, strict=True):
        c = sm.cascade
        lo = verify(c.vertices("F"), W, "min-bound", "CLARABEL")
        lc = verify(c.vertices("A"), Pc, "min-bound", "CLARABEL")
        if lo.min_eig_P <= 0 or lc.min_eig_P <= 0 or lo.min_eig_Q <= 0 or lc.min_eig_Q <= 0:
            raise NumericalError(f"mode '{sm.name}': the LMI design's P fails verification")
        g = mode_gains(c, lo, lc, 1.0, sm.B_z, sm.B_z_set)
        # V_p's own ISS pair along the unsampled cascade, ISS_BACKOFF below its exact rate (informational)
        a_p, gamma_p = certified_rate(c, lc.P, lo.P, backoff=ISS_BACKOFF)
        gains.append(replace(g, a_p=a_p, gamma_p=gamma_p))
        f = filter_coefficients(sm, g, gk["beta_o"], gk["rho_o"], gk["gamma_o"], gk["mu_o"], gk["beta_c"],
                                gk["rho_c"], gk["gamma_c"], gk["mu_c"], "min-bound LMI")
        filters.append(replace(f, rate=r))
    chi_exact, pair = worst_pair(identity_switch_gains([(g.name, g.M()) for g in gains]))
    # the LMI design reports the exact gain only; (chiSamp) is a statement about Prop. 2's weight
    return gains, theorem2_bound(filters, chi_exact, chi_exact, pair, lam)


def _verify_design(model: Model, gains: list[ModeGains], t2: Theorem2, lam: float, points: int,
                   lmi: bool) -> tuple[list[Check], list[Check], list[str]]:
    """The checks and proofs of one design (D1-D3 inequalities only when the filters come from them), with
    the proofs separately, and the reasons a D1-D3 flow-set decrease coefficient gives."""
    from certgen.check.proofs import prove_sampled

    reasons = []
    for f in [] if lmi else t2.filters:
        for k, label in (("k_o", "V_o"), ("k_c", "V_c"), ("k_eo", "eta_o"), ("k_ec", "eta_c")):
            if getattr(f, k) <= 0:
                reasons.append(f"mode '{f.name}': flow-set decrease fails: the coefficient of {label} in "
                               f"-d/dt(V_p + eta_o + eta_c) is {getattr(f, k):.6g} (must be > 0)")
    progress.stage("grid checks and exact proofs")
    checks = sampled_checks(model, gains, t2.filters, lam, t2.rate, t2.chi, points, design_checks=not lmi)
    proofs = prove_sampled(model, gains, t2.filters, t2.rate, t2.chi)
    return checks + proofs, proofs, reasons


def analyze_sampled(loaded: LoadedSpec, model: Model, options: Options) -> Certificate:
    """Theorem 2 for linear sampled-output-feedback modes (see the module docstring)."""
    if options.compare:
        from certgen.pipeline.background import prestart

        prestart(options.parallel)  # its children search the fixed-rate rule and run the event rule's scenario
    from certgen.pipeline.modes import design_modes, failed_check_reasons, mode_cert, solver_info
    from certgen.report.symbolic import build_symbolic

    spec = loaded.spec
    lam = float(spec.design.lambda_)  # type: ignore[union-attr]
    objective = options.objective or spec.design.objective
    want_min_bound = OBJECTIVES[objective].searches_bound
    # the per-block designs below serve as the fallback and for the comparison
    objective = OBJECTIVES[objective].per_block
    tau_a = options.tau_a if options.tau_a is not None else spec.dwell.tau_a
    progress.stage("Lyapunov design")
    stage = design_modes(loaded, model, objective, sampled=True)
    reasons = list(stage.reasons)
    checks = list(stage.checks)
    gains = stage.gains
    ref = SpecRef(name=spec.name, path=loaded.file, sha256=loaded.sha256)
    theorem = "Theorem 2 (quadratic V_p, linear filters, psi(s) = c0 s)"
    unit = spec.units.time if spec.units is not None else None
    base = dict(certgen_version=certgen.__version__, spec=ref, kind=model.kind, tau_a=tau_a, N0=spec.dwell.N0,
                theorem=theorem, solver=solver_info(), epsilon=None, rho=0.0, time_unit=unit)
    if reasons:
        return Certificate(verdict="not-certified", reasons=reasons, modes=[mode_cert(g) for g in gains],
                           chi_bar=None, chi_exact=None, chi_defchibar=None, chi_pair=None, a=None, a_mode=None,
                           tau_a_bound=None, checks=checks, **base)
    # objective selection (issue 8): the threshold-floored LMI design when its bound is smaller than the D1-D3
    # design's and it passes every check; otherwise D1-D3 of the per-block objective, and the theorem says why
    from certgen.design.min_bound_sampled import floors_of

    d13_gains, d13 = gains, theorem2(model, gains, lam)
    floors = floors_of(d13.filters)
    floor_mode = getattr(spec.design, "threshold_floor", "max")
    floored = floor_mode != "none"
    factor = float(getattr(spec.design, "bound_factor", BOUND_FACTOR))
    tau_slow = slowest_time_constant(model)
    lmi_design: tuple[list[ModeGains], Theorem2] | None = None
    max_design: tuple[list[ModeGains], Theorem2] | None = None
    target: float | None = None
    slow_target = False  # the target is the slowest time constant, not factor x smallest (flags.trade_target)
    rate_target: float | None = None
    from certgen.pipeline.rules import PendingRule, start_recommended_rule

    pending: PendingRule | None = None
    pending_ref: float | None = None
    one_mode = len(model.sampled) == 1
    max_notes: list[str] = []
    if want_min_bound and not any(m.given is not None for m in model.modes):
        try:
            cand = _min_bound_design(model, lam, floors if floored else None)
            if (one_mode and floor_mode == "max") or d13.tau_bound is None or (
                    cand[1].tau_bound is not None and cand[1].tau_bound < d13.tau_bound):
                lmi_design = cand
            else:
                theorem += (f"; the min-bound design's bound {cand[1].tau_bound!r} is not below D1-D3's "
                            f"{d13.tau_bound!r}, so max-decay is used")
        except NumericalError as exc:
            theorem += f"; min-bound failed ({exc}), max-decay used"
        if floor_mode == "max" and lmi_design is not None and lmi_design[1].tau_bound is not None:
            if options.rule is None and options.rules and options.compare:
                # the fixed-rate rule's target needs only the smallest bound: its search starts now, beside the
                # threshold search and the comparisons (in a child process on two cores or more; docs/petc.md §4)
                pending_ref = lmi_design[1].tau_bound
                pending = start_recommended_rule((loaded.spec, loaded.family), model, pending_ref, tau_a,
                                                 float(spec.dwell.N0), options.parallel, factor)
            if one_mode:
                # no switch, so no bound to trade: the decay rate is what the thresholds cost
                rate_target = lmi_design[1].rate / factor if factor > 1 else None
            else:
                target, slow_target = comm_target(lmi_design[1].tau_bound, tau_a, factor, d13.tau_bound, tau_slow)
            if target is not None or rate_target is not None:
                try:
                    max_design = _max_threshold_design(model, lam, floors, target or 0.0, rate_target)
                except NumericalError as exc:
                    max_notes.append(f"; the threshold search failed ({exc}), so the smallest-bound design is used")
    new_checks: list[Check] = []
    proofs: list[Check] = []
    if max_design is not None:
        new_checks, proofs, new_reasons = _verify_design(model, max_design[0], max_design[1], lam, options.points,
                                                         lmi=True)
        bad = new_reasons + failed_check_reasons(new_checks)
        off_target = (max_design[1].rate < rate_target if rate_target is not None else
                      max_design[1].tau_bound is None or target is None or max_design[1].tau_bound > target)
        if bad or off_target:
            why = bad[0] if bad else "its bound or rate misses the target"
            max_notes.append(f"; the largest-threshold design failed a check ({why}), so the smallest-bound design "
                             "is used")
            max_design = None
    smallest = lmi_design[1].tau_bound if lmi_design is not None else None
    fastest = lmi_design[1].rate if lmi_design is not None else None
    if max_design is not None:
        lmi_design = max_design
    elif lmi_design is not None:
        gains, t2 = lmi_design
        new_checks, proofs, new_reasons = _verify_design(model, gains, t2, lam, options.points, lmi=True)
        bad = new_reasons + failed_check_reasons(new_checks)
        if bad:
            theorem += f"; the min-bound design failed a check ({bad[0]}), max-decay used"
            lmi_design = None
    thresholds = None
    if lmi_design is not None:
        objective = "min-bound"
        gains, t2 = lmi_design
        theta = min(v for pair in floors_of(t2.filters) for v in pair)
        if max_design is not None:
            assert smallest is not None and fastest is not None
            what = "bound" if rate_target is None else "certified decay rate"
            why = (f"at least 1/{factor:g} of the fastest with the D1-D3 floor ({fmt_down(fastest, 6)})"
                   if rate_target is not None else f"below the proposed tau_a = {tau_a:.6g}" if tau_a is not None
                   else f"within {factor:g} x the min-bound search's bound with the D1-D3 floor ({fmt_up(smallest, 6)})"
                   if not slow_target else f"within the slowest time constant of the modes ({tau_slow:.4g}; "
                   f"{factor:g} x the min-bound search's bound with the D1-D3 floor, {fmt_up(smallest, 6)}, is "
                   "below it)")
            theorem = (f"{LMI_THEOREM} and the relative event thresholds mu_o^2 rho_o / beta_o, mu_c^2 rho_c / "
                       f"(4 beta_c) raised to the largest uniform value, theta = {fmt_down(theta, 3)}, whose {what} "
                       f"stays {why}: the rule that sends least for that {what}")
        else:
            theorem = LMI_THEOREM + (
                " (D1-D3 are a sufficient condition for it) and the relative event thresholds mu_o^2 rho_o / beta_o, "
                "mu_c^2 rho_c / (4 beta_c) floored per mode at those of the D1-D3 design, so the rule is never finer "
                "than D1-D3's in that sense" if floored else
                " and NO threshold floor (design.threshold_floor: none): the smallest bound, with event thresholds "
                "far finer than D1-D3's, so this rule samples far more often") + "".join(max_notes)
        used = max_design is not None
        thresholds = ThresholdDesign(
            floor=floor_mode, theta=theta, target=target if used else None,
            target_from=("" if not used else "rate (one mode)" if rate_target is not None else
                         "dwell.tau_a" if tau_a is not None else "slowest_time_constant" if slow_target
                         else "bound_factor"),
            factor=factor if used and tau_a is None else None, smallest_bound=smallest,
            rate_target=rate_target if used else None, fastest_rate=fastest if used and one_mode else None)
    else:
        gains, t2 = d13_gains, d13
        new_checks, proofs, new_reasons = _verify_design(model, gains, t2, lam, options.points, lmi=False)
    reasons += new_reasons
    checks += new_checks
    base["theorem"] = theorem
    filters, rate, rate_mode, chi, chi_exact, chi_samp, pair = (t2.filters, t2.rate, t2.rate_mode, t2.chi,
                                                                t2.chi_exact, t2.chi_samp, t2.pair)
    c0, zeta_star, tau_bound = t2.c0, t2.zeta_star, t2.tau_bound
    a_min = min(g.a_p for g in gains)
    from certgen.bounds.regional import sampled_region

    region_cert, region_checks, region_reason = sampled_region(model, gains, filters, chi, tau_bound,
                                                               float(spec.dwell.N0))
    checks += region_checks
    if region_reason:
        reasons.append(region_reason)
    reasons += failed_check_reasons(checks)
    from certgen.pipeline.background import Background
    from certgen.pipeline.rules import default_rule, requested_rule

    if tau_bound is None:
        reasons.append(f"no ADT bound: the flow-set decrease rate lambda c0 = {rate:.6g} (mode '{rate_mode}') "
                       "is not positive")
    elif tau_a is not None and not tau_a > tau_bound:
        reasons.append(f"proposed tau_a = {tau_a:.6g} is not above the certified bound {fmt_up(tau_bound, 6)} "
                       f"(Theorem 2: lambda tau_a > zeta* = ln(chi)/c0 with chi = {fmt_up(chi, 6)}, c0 = "
                       f"{fmt_down(c0, 6)}, "
                       f"lambda = {lam:g})")
    if options.rule is None and options.rules and options.compare:
        refused = bool(reasons) or tau_bound is None
        # the reference is the smallest event-rule bound, as for the event rule's own threshold design
        reference = None if refused else smallest if max_design is not None else tau_bound
        if pending is None or pending_ref != reference:
            if pending is not None:
                pending.cancel()
            pending = start_recommended_rule((loaded.spec, loaded.family), model, reference, tau_a,
                                             float(spec.dwell.N0), options.parallel, factor)
    # a regional claim counts the initial filter states in its initial set: start them well inside it
    eta0 = ETA0 if region_cert is None else min(ETA0, region_cert.initial_level / 4)
    sampling = Sampling(
        lambda_=lam, c0=c0, zeta_star=zeta_star if math.isfinite(zeta_star) else None, chi=chi, chi_chisamp=chi_samp,
        modes=[SamplingMode(name=f.name, beta_o=f.beta_o, rho_o=f.rho_o, gamma_o=f.gammaf_o, mu_o=f.mu_o,
                            beta_c=f.beta_c, rho_c=f.rho_c, gamma_c=f.gammaf_c, mu_c=f.mu_c, c0_p=f.rate / lam,
                            eta0_o=eta0, eta0_c=eta0) for f in filters],
        event_rule=event_rule_text(filters, eta0, region_cert is not None), inter_event_lower_bound=INTER_EVENT,
        corollary1_tau_a_bound=round_up(math.log(chi) / a_min) if chi > 1 else 0.0, thresholds=thresholds)
    sym = build_symbolic([g.name for g in gains], [g.weight for g in gains], [g.P_o for g in gains],
                         [g.P_c for g in gains], c0, sampled=True)
    a_mode = min(gains, key=lambda g: g.a_p)
    # everything the event rule's simulation reads; the comparisons and the fixed-rate rule are added below
    draft = Certificate(
        verdict="not-certified" if reasons else "certified", reasons=list(reasons),
        modes=[mode_cert(g) for g in gains], chi_bar=chi, chi_exact=chi_exact, chi_defchibar=chi_samp,
        chi_pair=list(pair) if pair else None, a=a_mode.a_p, a_mode=a_mode.name, tau_a_bound=tau_bound,
        checks=checks, sampling=sampling, V=sym.V, objective=objective, regional=region_cert is not None,
        region=region_cert, W=sym.W, **base)
    # the scan for the event rule's own destabilising dwells starts below the smallest bound (docs §8)
    # (the default design only: a D1-D3-floored rule makes 10^2-10^3 times more events to simulate)
    lower_start = (LOWER_START * smallest if max_design is not None and smallest is not None and smallest > 0
                   else None)
    scenario = (Background(_scenario_task, (loaded, draft, lower_start), options.parallel)
                if options.compare and not reasons else None)
    if options.compare:
        progress.stage("comparisons (other objectives and constructions, periodic lower bound)")
    bounds, lower = _side_by_side(loaded, model, objective, lam, t2, lmi_design is not None, d13, floors, checks,
                                  proofs, options.compare, floored, max_design is not None, target, rate_target,
                                  options.full)
    progress.stage("periodic baseline (h* by monodromy, certified periods)")
    periodic = periodic_baseline(model, certify=options.compare, n0=float(spec.dwell.N0))
    rules: list[FixedRateRule] = []
    rules_note = "not searched in this run (--no-compare or validate; analyze searches it)"
    if options.rule is not None:
        progress.stage(f"certifying the requested {options.rule.kind} rule")
        rules, rules_note = requested_rule(model, options.rule, tau_a, float(spec.dwell.N0))
        if not rules:
            # the user asked whether this rule is certified, as with --tau-a: a refusal is a failed claim (exit 1)
            hs = ", ".join(f"{k} {v:.4g} s" for k, v in periodic.h_star_modes.items() if v is not None)
            rules_note += f" (h* by monodromy: {hs})" if hs else ""
            reasons.append(rules_note)
    elif pending is not None:
        progress.stage("fixed-rate rule search (docs/petc.md)")
        # the ceiling is the baseline's h* of the linear modes, computed above (not again by the search)
        # over a box the ceiling is the baseline's smallest h* at the vertices and sampled points (computed once)
        rules, rules_note = pending.result(periodic.h_star_estimates if model.sampled_family
                                           else periodic.h_star_modes)
    communication: dict[str, object] = {}
    if scenario is not None:
        progress.stage("the event rule over the standard scenario")
        communication = scenario.result(lambda: _event_communication(loaded, draft, model, lower_start))
        if reasons:
            communication = {}
    sampling = sampling.model_copy(update={"periodic": periodic, "rules": rules, "rules_note": rules_note,
                                           **communication})
    if rules or (not reasons and tau_bound is not None):
        # a certified fixed-rate rule is a certificate of its own: it is the rule to implement even when the event
        # rule's claim fails (a proposed tau_a below the event rule's bound but above the rule's)
        sampling = sampling.model_copy(update={"default_rule": default_rule(sampling, tau_bound,
                                                                            region_cert is not None)})
    return draft.model_copy(update=dict(
        verdict="not-certified" if reasons else "certified", reasons=reasons, sampling=sampling,
        flags=[] if reasons else claim_flags(model, tau_bound, rate, unit),
        guarantee=("nothing is certified (see the reasons)" if reasons or tau_bound is None else
                   f"with the event rule monitored continuously, every switching signal with average dwell time "
                   f"tau_a > {fmt_up(tau_bound)} (for every N0) makes the closed loop globally asymptotically stable "
                   "(Theorem 2: stability, not ISS; no minimum inter-event time is guaranteed)"
                   + (", on the declared region only" if region_cert is not None else "")
                   + _mdt_clause(communication.get("mdt"), float(spec.dwell.N0))
                   + (_rule_clause(rules[0]) if rules else "")),
        bounds=bounds, tau_a_periodic_lower=lower))


def _scenario_task(arg: tuple[LoadedSpec, Certificate, float | None]) -> dict[str, object]:
    """:func:`_event_communication` from the spec and the draft certificate alone (in a child process)."""
    loaded, draft, start = arg
    return _event_communication(loaded, draft, build_model(loaded.spec, loaded.family), start)


def _modes_key(model: Model) -> tuple[object, ...]:
    """The numbers of a sampled model's modes: matrices of linear modes, parsed expressions of nonlinear ones."""
    return tuple((sm.name, repr(sm.symbolic)) if sm.nonlinear else
                 (sm.name, *((M.shape, np.ascontiguousarray(M, dtype=float).tobytes())
                             for M in (sm.A, sm.B, sm.C, sm.K, sm.L)))
                 for sm in model.sampled)


_COMM_MEMO: dict[tuple[object, ...], dict[str, object]] = {}


def _event_communication(loaded: LoadedSpec, cert: Certificate, model: Model,
                         lower_start: float | None = None) -> dict[str, object]:
    """``communication`` (or ``communication_note``) of the certificate's event rule over the standard scenario,
    and, from ``lower_start`` up to the bound, the lower end of its bracket on its own loop (``event_lower``).

    Deterministic (fixed initial states and seeds), so memoised on the spec, the draft certificate and
    ``lower_start``: a repeated analysis in one process (validate, the test suite) simulates once. The draft's
    ``checks`` are left out of the key (their counts follow ``--points``; the simulation reads the verdict,
    which is in the key, not the checks)."""
    import hashlib

    # the model is built from the spec (whose ranges determine its box) and whether the box was taken
    key = (hashlib.sha256(loaded.spec.model_dump_json().encode()).hexdigest(), loaded.family is not None,
           hashlib.sha256(cert.model_dump_json(exclude={"checks"}).encode()).hexdigest(), lower_start)
    if key not in _COMM_MEMO:
        _COMM_MEMO[key] = _simulate_communication(cert, model, loaded, lower_start)
    return dict(_COMM_MEMO[key])


def _simulate_communication(cert: Certificate, model: Model, loaded: LoadedSpec,
                            lower_start: float | None) -> dict[str, object]:
    """The event rule's standard scenario, its own-loop lower bound (both simulated) and its minimum dwell time
    (certgen.bounds.sampled_mdt, a certificate), all of which read only the draft certificate's rule."""
    from certgen.simulate.engine import SimulationError, event_lower_bound, event_scenario

    # a family's simulations run its member at the spec's values (evidence; one member's destabilising dwell is a
    # lower bound for the family's claim), its minimum dwell time is certified at the box's vertices
    member = nominal_model(model)
    out: dict[str, object] = {}
    try:
        with np.errstate(all="ignore"):
            out["communication"] = communication_of(event_scenario(loaded, cert, member))
    except SimulationError as exc:
        out["communication_note"] = f"the standard scenario did not complete: {exc}"
    bound = cert.tau_a_bound
    smp = cert.sampling
    if bound is not None and bound > 0 and smp is not None and len(model.sampled) > 1:
        from certgen.bounds.regional import common_level
        from certgen.bounds.sampled_mdt import sampled_common, sampled_mdt
        from certgen.certificate import EventRuleMdt

        by = {m.name: m for m in smp.modes}
        filters = [by[sm.name] for sm in model.sampled]
        if not cert.regional:
            res = sampled_mdt(model, filters, bound, smp.lambda_ * smp.c0)
            if res is not None:
                out["mdt"] = EventRuleMdt(T=res.T, rate=res.rate, X=[[M.tolist() for M in Xp] for Xp in res.X])
        elif model.region is not None:
            # regional: only the common form (docs/dwell_time.md §D8), from the largest sublevel set in the box;
            # the clock-dependent one would need its own invariance argument
            res = sampled_common(model, filters, smp.lambda_ * smp.c0)
            if res is not None:
                lvl = common_level(model, res.X[0][0], [(f.mu_o, f.mu_c) for f in filters])
                if 0 < lvl < math.inf:
                    out["mdt"] = EventRuleMdt(T=0.0, rate=res.rate, X=[[M.tolist() for M in Xp] for Xp in res.X],
                                              level=lvl)
    mdt = out.get("mdt")
    if mdt is not None and getattr(mdt, "T", None) == 0:
        # one S for every mode: no switching signal destabilises this rule's loop, so there is nothing to search
        out["event_lower_note"] = ("not searched: the rule's loop is GES under every switching signal (one quadratic "
                                   "form S for every mode, sampling.mdt.T = 0), so no destabilising signal exists")
    elif lower_start is not None and bound is not None and bound > lower_start:
        with np.errstate(all="ignore"):
            out["event_lower"], out["event_lower_note"] = event_lower_bound(loaded, cert, member, lower_start, bound)
    elif lower_start is not None and bound is not None:
        out["event_lower_note"] = (f"not searched: the bound {bound:.4g} s is below the scan's start "
                                   f"{lower_start:.4g} s ({LOWER_START:g} x the smallest bound of the D1-D3 floor)")
    return out




def _mdt_clause(mdt: object, n0: float) -> str:
    """The guarantee's clause for the event rule's minimum dwell time (``sampling.mdt``), when there is one."""
    from certgen.certificate import EventRuleMdt

    if not isinstance(mdt, EventRuleMdt):
        return ""
    if mdt.T == 0 and mdt.level is not None:
        return ("; from {v'Xv + eta_o + eta_c <= " f"{fmt_down(mdt.level, 6)}" "} (sampling.mdt, inside the declared "
                "region with its sampling errors), so does every switching signal, whatever its dwell times (the same "
                "rule: one quadratic form S for every mode, which a switch keeps; REGIONAL)")
    if mdt.T == 0:
        return ("; so does every switching signal, whatever its dwell times (the same rule: one quadratic form S for "
                "every mode, which a switch keeps)")
    who = ("every switching signal of the spec's class (N0 = 1) with tau_a" if n0 == 1 else
           "every switching signal whose dwells are all")
    return f"; {who} >= {fmt_up(mdt.T)} already does (the same rule, minimum dwell time: no jump gain)"


def _rule_clause(r: FixedRateRule) -> str:
    bound = f"tau_a > {fmt_up(r.tau_a_bound)}" if r.tau_a_bound > 0 else "its single mode"
    if r.kind == "time_regularised":
        return (f"; {'requested' if r.requested else 'recommended'}: a time-regularised "
                f"rule (each channel waits T = {r.h!r} s after its last transmission, then is monitored "
                f"continuously), certified for {bound} (exponential stability), with a guaranteed minimum time of "
                "T between triggered transmissions on both channels in every mode (transmissions forced by "
                "switches apart)")
    what = "sampling both channels every" if r.kind == "periodic" else "a tick rule checked every"
    head = "requested" if r.requested else "recommended for implementation"
    scope = ("exponential stability, REGIONAL: from its own initial set, sampling.rules[0].region"
             if r.region is not None else "exponential stability")
    # the period in full: the certificate covers this h, not a rounded one
    return (f"; {head}: {what} h = {r.h!r} s on a fixed-rate loop, certified for "
            f"{bound} ({scope}), with a guaranteed minimum time of h between triggered transmissions "
            "on both channels in every mode (transmissions forced by switches apart)")


#: fractions of h* at which a periodic sampler is certified (largest first; each costs about one second)
PERIODIC_FRACTIONS = (0.9, 0.75, 0.5, 0.25)


_HSTAR_MEMO: dict[tuple[int, str], float | None] = {}
_PERIODIC_MEMO: dict[tuple[object, ...], PeriodicBaseline] = {}


def _restart_lower(modes: list[PetcMode] | str, h: float, bound: float, n0: float) -> list[RuleLowerBound]:
    """The lower end of a certified periodic sampler's bracket (docs/periodic_sampling.md §P5): destabilising
    two-mode signals of its loop, dwells up to twice its bound on a grid of h/4 (at most 40 ticks each)."""
    from certgen.bounds.rule_lower import restart_lower_bounds
    from certgen.pipeline.rules import lower_bounds

    if isinstance(modes, str) or len(modes) < 2 or not math.isfinite(bound):
        return []
    with np.errstate(all="ignore"):
        ws, _, _ = restart_lower_bounds(modes, h, n0, 2.0 * max(bound, h))
    return lower_bounds(ws, modes)


def periodic_baseline(model: Model, certify: bool = True, n0: float = 1.0) -> PeriodicBaseline:
    """h*_p per mode by monodromy and, with ``certify``, the periodic samplers certified at fractions of h*
    (linear modes only; about a second per fraction, so ``--no-compare`` and ``validate`` skip them), or, for
    nonlinear modes, a simulated estimate of h*_p (docs/periodic_sampling.md §P4).

    The certified periods come from :func:`certgen.bounds.periodic_sampling.certify_periodic`: a clock-dependent
    quadratic V per mode, verified from its matrices in floating point (docs/periodic_sampling.md); each carries
    the lower end of its bracket for the chatter bound ``n0`` and for every N0 (§P5).
    """

    from certgen.bounds import periodic_sampling as ps

    if model.sampled_family:
        return _box_baseline(model, certify)
    per_mode = ps.hstar_per_mode(model)
    method = "monodromy of (x, z, y_d, z_d) per mode, scan every 1e-3 s then bisection (stable at scan points)"
    known = [h for h in per_mode.values() if h is not None]
    if len(known) < len(per_mode):
        estimates: dict[str, float | None] = {}
        if certify:
            from certgen.model.core import sampled_functions
            from certgen.simulate.fixed_rate import hstar_estimate

            for sm in model.sampled:
                if sm.nonlinear:
                    # deterministic (fixed seed): one estimate per mode and process (validate, the tests)
                    key = (model.n_c, repr(sm.symbolic))
                    if key not in _HSTAR_MEMO:
                        with np.errstate(all="ignore"):
                            _HSTAR_MEMO[key] = hstar_estimate(sampled_functions(sm), model.n_c)
                    estimates[sm.name] = _HSTAR_MEMO[key]
        shown = ", ".join(f"{k} {v:.4g} s" if v is not None else f"{k} none found" for k, v in estimates.items())
        return PeriodicBaseline(h_star=None, h_star_modes=per_mode, h_star_estimates=estimates, method=method,
                                certified=[],
                                note="a mode is given by expressions: h* and the periodic certificate need linear "
                                     "modes (the monodromy is a matrix exponential)" + (
                                         f"; simulated estimate of h*_p (evidence, not a certificate): {shown}"
                                         if estimates else ""))
    h_star = min(known)
    modes = [ps.Mode.make(sm.A, sm.B, sm.C, sm.K, sm.L, name=sm.name) for sm in model.sampled]
    certified: list[PeriodicPeriod] = []
    if not certify:
        return PeriodicBaseline(h_star=h_star, h_star_modes=per_mode, method=method, certified=[],
                                note="periodic samplers not certified in this run (--no-compare or validate; "
                                     "analyze certifies them)")
    # deterministic in the modes' matrices, N0 and whether a region is declared (a regional spec's samplers
    # carry no bracket: petc_modes refuses it): a repeated analysis in one process certifies them once
    memo = (_modes_key(model), n0, model.region is not None)
    if memo in _PERIODIC_MEMO:
        return _PERIODIC_MEMO[memo]
    rule_modes = petc_modes(model)
    for frac in PERIODIC_FRACTIONS:
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                cert = ps.certify_periodic(modes, frac * h_star, n_lmi=8, n_verify=2000, golden_iters=8)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError, NumericalError):
            continue  # a comparison never fails the analysis
        if cert.ok and all(math.isfinite(v) for v in (cert.h, cert.tau_a_bound, cert.a, cert.mu)):
            certified.append(PeriodicPeriod(h=cert.h, tau_a_bound=cert.tau_a_bound, decay_rate=cert.a,
                                            jump_gain=cert.mu, lower=_restart_lower(rule_modes, cert.h,
                                                                                    cert.tau_a_bound, n0)))
    note = (f"periodic sampling of both channels every h (clock restarted at each switch), certified at "
            f"{', '.join(f'{f:g}' for f in PERIODIC_FRACTIONS)} x h*; numerically verified from the Lyapunov "
            "matrices (floating point, relative margins 1e-9), not proved in rational arithmetic")
    _PERIODIC_MEMO[memo] = out = PeriodicBaseline(h_star=h_star, h_star_modes=per_mode, method=method,
                                                 certified=certified, note=note)
    return out


def _box_baseline(model: Model, estimate: bool) -> PeriodicBaseline:
    """The periodic baseline of a loop over a parameter box: no h* and no certified sampler (e^{A h} is not affine
    in the parameters); with ``estimate``, the smallest h*_p over the box's vertices and sampled parameter points,
    as evidence (an estimate from above of the h* of the whole box)."""
    from certgen.bounds import periodic_sampling as ps

    estimates = ps.box_hstar_estimates(model) if estimate else {}
    shown = ", ".join(f"{k} {v:.4g} s" if v is not None else f"{k} none" for k, v in estimates.items())
    return PeriodicBaseline(
        h_star=None, h_star_modes={sm.name: None for sm in model.sampled}, h_star_estimates=estimates,
        method="monodromy at the box's vertices and sampled parameter points (evidence)", certified=[],
        note=BOX_SKIPPED + (f"; the smallest h*_p at the vertices and sampled points (an estimate of the box's "
                            f"h* from above, not a certificate): {shown}" if estimates else ""))
