"""The cascade analysis (Sections 2-3): design, Prop. 2 constants, Corollary 1 / Theorem 1, checks, proofs,
the regional claim and the side-by-side bounds, assembled into a Certificate."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

import certgen
from certgen.bounds.cascade import ModeGains, SwitchBound, mode_dependent_adt
from certgen.certificate import (
    Certificate,
    Check,
    DwellBlock,
    DwellBrackets,
    DwellWitness,
    GainCap,
    PairCert,
    RegionCert,
    SpecRef,
    common_kind,
)
from certgen.design.min_bound import GAIN_CAP, GAIN_CAP_MARGIN, normalised_gain
from certgen.design.objectives import OBJECTIVES
from certgen.errors import NumericalError, SpecError
from certgen.model.core import Model
from certgen.numeric import fmt_down, fmt_up
from certgen.pipeline import progress
from certgen.pipeline.flags import claim_flags
from certgen.pipeline.modes import (
    ModeStage,
    design_modes,
    failed_check_reasons,
    min_bound_gains,
    mode_cert,
    solver_info,
)
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec, plain_stage


def _direct_bound(model: Model) -> float | None:
    """The comparison construction: one full quadratic V_p on (x, e) per mode (not the paper's cascade
    construction); its rate is verified by a generalised eigenvalue, its chi likewise (identity-type jumps)."""
    import math

    from certgen.bounds.cascade import jump_gain, worst_pair
    from certgen.design.min_bound import design_min_bound
    from certgen.numeric import round_up

    d = design_min_bound(model, full=True)
    assert d.M_full is not None
    a = min(d.a_p)
    Ms = {m.name: M for m, M in zip(model.modes, d.M_full, strict=True)}
    chi, _ = worst_pair([((p, q), jump_gain(Ms[p], Ms[q], jump.J)) for (p, q), jump in sorted(model.jumps.items())])
    return round_up(math.log(chi) / a) if chi > 1 else 0.0


def _gain_cap(loaded: LoadedSpec, model: Model, stage: ModeStage, ref: ModeStage, compare: bool,
              eps: float | None) -> GainCap | None:
    """The cap record of a capped min-bound certificate, with the uncapped bound as its price."""
    if stage.objective != "min-bound" or ref.reasons or any(m.given is not None for m in model.modes):
        return None
    uncapped, ratio = None, None
    reference = {g.name: normalised_gain(g.gamma_p, g.M()) for g in ref.gains}
    if compare:
        from certgen.bounds.cascade import switch_bound

        try:
            ugains, _ = min_bound_gains(model)
            usb = switch_bound(model, ugains, eps)
            uncapped = (usb.tau_a_bound if model.region is None or usb.tau_a_bound is None
                        else _cascade_region(loaded, model, ugains, usb)[3])
            ratio = max(normalised_gain(g.gamma_p, g.M()) / reference[g.name] for g in ugains)
        except NumericalError:
            uncapped = None
    return GainCap(factor=GAIN_CAP, reference="max-decay", reference_gain=reference,
                   gain={g.name: normalised_gain(g.gamma_p, g.M()) for g in stage.gains},
                   uncapped_tau_a_bound=uncapped, uncapped_ratio=ratio)


def _cascade_design(loaded: LoadedSpec, model: Model, objective: str,
                    per_block: Callable[[str], ModeStage]) -> tuple[ModeStage, SwitchBound | None]:
    from certgen.bounds.cascade import switch_bound

    has_given = any(m.given is not None for m in model.modes)
    if OBJECTIVES[objective].searches_bound and not has_given:
        pre = per_block("lyapunov")  # Hurwitz checks and their messages
        if pre.reasons:
            return pre, None
        from certgen.errors import NumericalError

        ref = per_block("max-decay")
        cap = None if ref.reasons else tuple(GAIN_CAP * GAIN_CAP_MARGIN * normalised_gain(g.gamma_p, g.M())
                                             for g in ref.gains)
        try:
            gains, _ = min_bound_gains(model, gamma_cap=cap)
            stage = ModeStage(gains, [], [], "min-bound", "" if cap is None else (
                f"ISS gain capped at {GAIN_CAP:g} x the max-decay design's (gamma_p / lambda_min(M_p) per mode, "
                "docs/derivations.md §8)"))
        except NumericalError as exc:
            # the bound search can fail on hard systems where the per-block design still works
            fb = per_block("max-decay")
            stage = ModeStage(fb.gains, fb.reasons, fb.checks, "max-decay",
                              f"min-bound failed ({exc}); fell back to max-decay")
    else:
        stage = per_block(OBJECTIVES[objective].per_block)
    if stage.reasons:
        return stage, None
    eps = getattr(loaded.spec.design, "epsilon", None)
    return stage, switch_bound(model, stage.gains, eps)


def analyze_cascade(loaded: LoadedSpec, model: Model, options: Options) -> Certificate:
    from certgen.bounds.periodic import periodic_lower_bound
    from certgen.certificate import BoundEntry
    from certgen.check.cascade import cascade_checks
    from certgen.check.proofs import prove_cascade
    from certgen.errors import NumericalError
    from certgen.report.symbolic import build_symbolic

    spec = loaded.spec
    unit = spec.units.time if spec.units is not None else None
    objective = options.objective or spec.design.objective
    tau_a = options.tau_a if options.tau_a is not None else spec.dwell.tau_a
    eps = getattr(spec.design, "epsilon", None)
    if model.jumps_carry_d and eps is None:
        raise SpecError("design.epsilon", "required when a jump map has J_d != 0 (Theorem 1's epsilon)",
                        loaded.file, loaded.yaml.line("design"))
    # Each design is computed once per analysis and asked for up to three times (the regional choice, the
    # certificate, the comparison); the per-block designs are shared too (min-bound's Hurwitz pre-check is
    # the lyapunov design, its fallback the max-decay one).
    stages: dict[str, ModeStage] = {}
    designs: dict[str, tuple[ModeStage, SwitchBound | None]] = {}

    def per_block(obj: str) -> ModeStage:
        if obj not in stages:
            stages[obj] = design_modes(loaded, model, obj, sampled=False)
        return stages[obj]

    def design(obj: str) -> tuple[ModeStage, SwitchBound | None]:
        if obj not in designs:
            designs[obj] = _cascade_design(loaded, model, obj, per_block)
        return designs[obj]

    if model.region is not None and options.objective is None and "objective" not in spec.design.model_fields_set:
        objective = _best_regional_objective(loaded, model, design)
    progress.stage("Lyapunov design and bound search")
    stage, sb_obj = design(objective)
    if stage.objective:
        objective = stage.objective
    reasons = list(stage.reasons)
    proposed_at: int | None = None  # the index of the refusal of a proposed tau_a, when there is one
    checks = list(stage.checks)
    ref = SpecRef(name=spec.name, path=loaded.file, sha256=loaded.sha256)
    theorem = ("Corollary 1 (linear cascade, quadratic V_p, psi(s) = a s)" if not model.jumps_carry_d
               else "Theorem 1 with quadratic V_p, psi(s) = a s, and Young's split of the jump's d term")
    if stage.note:
        theorem += f"; {stage.note}"
    f_plain = plain_stage(loaded)
    if f_plain is not None:
        theorem += (f"; plain switched linear modes x' = A_p x: certgen added the decoupled stage e' = "
                    f"-{f_plain:.4g} e + d (B = 0, so e and d never act on x; every claim holds for "
                    "x' = A_p x with e = 0, and the ISS gains are those of the added stage)")
    gains = stage.gains
    if reasons or sb_obj is None:
        return Certificate(
            certgen_version=certgen.__version__, spec=ref, kind=model.kind, verdict="not-certified",
            reasons=reasons, modes=[mode_cert(g) for g in gains], chi_bar=None, chi_exact=None,
            chi_defchibar=None, chi_pair=None, rho=None, epsilon=eps, a=None, a_mode=None, tau_a_bound=None,
            tau_a=tau_a, N0=spec.dwell.N0, theorem=theorem, objective=objective, checks=checks,
            solver=solver_info())
    assert isinstance(sb_obj, SwitchBound)
    sb = sb_obj
    with np.errstate(over="ignore", invalid="ignore"):  # overflow on absurd scales becomes a failed check
        progress.stage("grid checks")
        checks += cascade_checks(model, gains, sb, options.points)
    progress.stage("exact proofs")
    proofs = prove_cascade(model, gains, sb, loaded.family)
    checks += proofs
    region_cert, region_checks, region_reason, tau_regional = _cascade_region(loaded, model, gains, sb)
    checks += region_checks
    proofs += [c for c in region_checks if c.method == "exact"]
    if region_reason:
        reasons.append(region_reason)
    if region_cert is not None:
        sb = replace(sb, tau_a_bound=tau_regional)
        theorem += "; regional: the invariance argument of docs/derivations.md §9 on the declared region"
    elif region_reason:
        # the global formula's number is no bound of a regional spec: report none (the reason says why)
        sb = replace(sb, tau_a_bound=None)
    reasons += failed_check_reasons(checks)
    if sb.tau_a_bound is None:
        if not region_reason:
            reasons.append("no ADT bound: a = min_p a_p is not positive")
    elif tau_a is not None and not tau_a > sb.tau_a_bound:
        pair = f"{sb.chi_pair[0]}->{sb.chi_pair[1]}" if sb.chi_pair else "-"
        proposed_at = len(reasons)
        reasons.append(
            f"proposed tau_a = {tau_a:.6g} is not above the certified bound {fmt_up(sb.tau_a_bound, 6)} "
            f"({theorem}: tau_a > ln(chi_bar)/a with chi_bar = {fmt_up(sb.chi_bar, 6)} set by switch {pair}, "
            f"a = {fmt_down(sb.a, 6)} set by mode '{sb.a_mode}')")
    all_proved = bool(proofs) and all(c.status == "proved" for c in proofs)
    chosen_status = "failed" if reasons and sb.tau_a_bound is not None and any(
        c.status == "failed" for c in checks) else ("proved" if all_proved else "passed")
    bounds = [BoundEntry(objective=objective, construction=_construction(objective), tau_a_bound=sb.tau_a_bound,
                         status=chosen_status, detail="the certificate's objective")]
    if options.compare:
        progress.stage("comparisons (other objectives, uncapped and direct searches)")
    for other in OBJECTIVES:
        if other == objective or not options.compare:
            continue
        try:
            st, sbo = design(other)
            val = sbo.tau_a_bound if isinstance(sbo, SwitchBound) and not st.reasons else None
            if model.region is not None and isinstance(sbo, SwitchBound) and val is not None:
                val = _cascade_region(loaded, model, st.gains, sbo)[3]
            bounds.append(BoundEntry(objective=other, construction=_construction(other), tau_a_bound=val,
                                     status="passed", detail="P verified by eigenvalues; not grid-checked"))
        except NumericalError as exc:
            bounds.append(BoundEntry(objective=other, construction=_construction(other), tau_a_bound=None,
                                     status="error", detail=str(exc)))
    gcap = _gain_cap(loaded, model, stage, per_block("max-decay"), options.compare, eps)
    if gcap is not None and gcap.uncapped_tau_a_bound is not None:
        bounds.append(BoundEntry(objective="min-bound", construction="cascade (block-diagonal V_p), ISS gain "
                                 f"uncapped: the same search without the cap, with gamma_p up to "
                                 f"{gcap.uncapped_ratio:.3g} x the max-decay design's (normalised)",
                                 tau_a_bound=gcap.uncapped_tau_a_bound, status="passed",
                                 detail="eigenvalue-verified; not part of the certificate"))
    if options.compare and not model.jumps_carry_d and model.region is None:
        try:
            bounds.append(BoundEntry(objective="min-bound", construction="direct: one full quadratic V_p on (x, e) "
                                     "per mode (comparison, not the paper's cascade construction)",
                                     tau_a_bound=_direct_bound(model), status="passed",
                                     detail="eigenvalue-verified; not part of the certificate"))
        except NumericalError as exc:
            bounds.append(BoundEntry(objective="min-bound", construction="direct", tau_a_bound=None, status="error",
                                     detail=str(exc)))
    known = [b.tau_a_bound for b in bounds if b.tau_a_bound is not None]
    t_max = max(known + [1.0]) * 2
    progress.stage("periodic lower bound")
    lower = periodic_lower_bound(model, t_max, simulate=options.compare, key=loaded.key)
    sym = build_symbolic([g.name for g in gains], [g.weight for g in gains], [g.P_o for g in gains],
                         [g.P_c for g in gains], sb.a, sampled=False)
    if options.compare:
        progress.stage("dwell-time brackets (MDT, ADT, destabilising signals)")
    brackets = dwell_brackets(model, float(spec.dwell.N0), options.full) if options.compare else None
    # ISS from d under every switching signal needs jumps that do not carry d: x+ = Jx + Ed at arbitrarily many
    # switches piles up E d (a review's reproducer), so a common V then gives GUES of the unforced cascade only
    n0_bound, n0_clause = _n0_claim(brackets, sb, float(spec.dwell.N0), region_cert is not None, bool(reasons),
                                    _linear_in_state(model) and not model.jumps_carry_d, _coords(model))
    if (proposed_at is not None and brackets is not None and brackets.mdt is not None and float(spec.dwell.N0) == 1
            and region_cert is None and tau_a is not None and tau_a > brackets.mdt):
        # the proposed tau_a is checked against the bound for every N0 (the V_p below); say that the separate
        # minimum-dwell claim covers it for N0 = 1, so that the refusal does not read as "no certificate at all"
        reasons[proposed_at] += (f"; with N0 = 1 every dwell is >= tau_a, and the certified minimum dwell time "
                                 f"dwell.mdt = {fmt_up(brackets.mdt)} is below it: that separate claim (Geromel & "
                                 "Colaneri, d = 0) covers this tau_a, but the certificate's bound and its V_p do not")
    return Certificate(
        certgen_version=certgen.__version__, spec=ref, kind=model.kind,
        verdict="not-certified" if reasons else "certified", reasons=reasons,
        modes=[mode_cert(g) for g in gains],
        pairs=[PairCert(source=pg.source, target=pg.target, chi_exact=pg.chi_exact, chi_defchibar=pg.chi_ratio,
                        rho=pg.rho) for pg in sb.pairs],
        chi_bar=sb.chi_bar, chi_exact=sb.chi_exact, chi_defchibar=sb.chi_defchibar,
        chi_pair=list(sb.chi_pair) if sb.chi_pair else None, rho=sb.rho, epsilon=sb.epsilon, a=sb.a,
        a_mode=sb.a_mode, tau_a_bound=sb.tau_a_bound, tau_a=tau_a, N0=spec.dwell.N0, theorem=theorem,
        guarantee=n0_clause + _guarantee(model, gains, sb, float(spec.dwell.N0), region_cert is not None,
                                         bool(reasons), unit)
        + ("" if f_plain is None or reasons else
           "; for these plain modes x' = A_p x every claim is GUES of x (the e and d of the cascade belong to the "
           "decoupled stage certgen added, which never acts on x, so the disturbance term concerns only that stage)"
           + _every_signal_estimate(brackets, region_cert is not None, unit))
        + ("" if f_plain is not None or reasons or region_cert is not None or not _linear_in_state(model) else
           _coupled_estimate(model, brackets, unit)),
        objective=objective, bounds=bounds, tau_a_periodic_lower=lower, regional=region_cert is not None,
        region=region_cert, dwell=brackets, tau_a_bound_n0=n0_bound,
        gain_cap=gcap, time_unit=unit,
        mode_dependent_adt=(mode_dependent_adt(sb, gains) if not reasons and region_cert is None
                            and not (brackets is not None and brackets.common)
                            and sb.tau_a_bound is not None and len(gains) > 1 else None),
        flags=[] if reasons else claim_flags(model, sb.tau_a_bound, sb.a, unit),
        checks=checks, V=sym.V, W=sym.W, solver=solver_info())


def _best_regional_objective(loaded: LoadedSpec, model: Model,
                             design: Callable[[str], tuple[ModeStage, SwitchBound | None]]) -> str:
    """The objective with the smallest regional bound (the bound-minimising design can have a large ISS
    gain, which the disturbance term of the regional claim punishes); min-bound when none has a claim."""
    from certgen.errors import NumericalError

    best, best_tau = "min-bound", math.inf
    # the bound-minimising design first, so that it keeps a tie
    for obj in sorted((o for o, s in OBJECTIVES.items() if s.regional_candidate),
                      key=lambda o: not OBJECTIVES[o].searches_bound):
        try:
            st, sbo = design(obj)
        except NumericalError:
            continue
        if st.reasons or not isinstance(sbo, SwitchBound):
            continue
        tau = _cascade_region(loaded, model, st.gains, sbo)[3]
        if tau is not None and tau < best_tau:
            best, best_tau = st.objective or obj, tau
    return best


def _cascade_region(loaded: LoadedSpec, model: Model, gains: Sequence[ModeGains],
                    sb: SwitchBound) -> tuple[RegionCert | None, list[Check], str | None, float | None]:
    """The regional claim of a cascade spec (certgen.model.region): its JSON block, its exact containment
    proofs, the reason when there is none, and the regional ADT bound. All empty without a region."""
    from certgen.bounds.regional import cascade_claim, containment_checks

    region = model.region
    if region is None:
        return None, [], None, sb.tau_a_bound
    if model.jumps_carry_d and region.disturbance > 0:
        raise SpecError("region.disturbance", "a regional certificate with a disturbance needs jump maps without "
                        "J_d (the jump's d term would need its own invariance argument); set it to 0 or drop J_d")
    gs = list(gains)
    names = model.coords
    if sb.a is None or not sb.a > 0:
        return None, [], "regional certificate: a = min_p a_p is not positive", None
    claim, why = cascade_claim(region, [(g.name, g.M()) for g in gs], names, sb.a, sb.chi_bar,
                               max(g.gamma_p for g in gs), float(loaded.spec.dwell.N0))
    if claim is None:
        return None, [], f"regional certificate: {why}", None
    checks: list[Check] = []
    for g in gs:
        checks += containment_checks(g.name, g.M(), names, region, claim.level)
    cert = RegionCert(box={k: [lo, hi] for k, (lo, hi) in region.box.items()}, disturbance=region.disturbance,
                      level=claim.level, initial_level=claim.initial_level, limiting_mode=claim.limiting,
                      statement=claim.statement, disturbance_limit=claim.disturbance_limit)
    return cert, checks, None, claim.tau_a_bound


def _construction(objective: str) -> str:
    return OBJECTIVES[objective].cascade_construction


#: dwell_brackets results by (model numbers, N0): they depend on nothing else, and one process (validate over
#: specs that share modes, the test suite) asks for the same ones repeatedly; the results are frozen
_BRACKETS_MEMO: dict[tuple[str, float, tuple[bool, ...], bool], DwellBrackets | None] = {}

#: the lower-bound search of the default (two-dwell cycles on a coarse grid, about 1.5 s per notion) and of
#: ``--full`` (cycles of two and four switches, a finer grid, more starts, and the ADT witness for each N0 = 2, 3, 4:
#: 5-10 s per notion). Measured on cascade_two_mode and the three published pairs, the full search raised no lower
#: bound by more than 1e-4 relative (docs/dwell_time.md, "Measured"); it is there to show that, not by default.
@dataclass(frozen=True)
class LowerSearch:
    """The destabilising-signal search of a bracket (:func:`certgen.bounds.dwell.mdt_lower_bound`)."""

    lengths: tuple[int, ...]
    grid: int
    starts: int

    def describe(self) -> str:
        return (f"cycles of {' and '.join(map(str, self.lengths))} switches over the mode sequences, grid "
                f"{self.grid}, {self.starts} random starts per cycle")

    def mdt(self, As: Any, Js: Any) -> Any:
        """:func:`certgen.bounds.dwell.mdt_lower_bound` with this search."""
        from certgen.bounds import dwell

        return dwell.mdt_lower_bound(As, Js, lengths=self.lengths, grid=self.grid, starts=self.starts)

    def adt(self, As: Any, Js: Any, n0: float) -> Any:
        """:func:`certgen.bounds.dwell.adt_lower_bound` at ``n0`` with this search."""
        from certgen.bounds import dwell

        return dwell.adt_lower_bound(As, Js, n0, lengths=self.lengths, grid=self.grid, starts=self.starts)


DEFAULT_SEARCH = LowerSearch((2,), 16, 4)
FULL_SEARCH = LowerSearch((2, 4), 24, 8)
FULL_N0 = (2.0, 3.0, 4.0)


def dwell_brackets(model: Model, n0: float, full: bool = False) -> DwellBrackets | None:
    """Memoised :func:`compute_dwell_brackets`."""
    from certgen.design.min_bound import model_key

    # a nonlinear mode gets no G&C bracket, whatever its enclosure's numbers
    key = (model_key(model), float(n0), tuple(bool(m.nonlinear or m.exprs is not None) for m in model.modes), full)
    if key not in _BRACKETS_MEMO:
        _BRACKETS_MEMO[key] = compute_dwell_brackets(model, n0, full)
    return _BRACKETS_MEMO[key]


def compute_dwell_brackets(model: Model, n0: float, full: bool = False) -> DwellBrackets | None:
    """The dwell-time certificates and the worst-case lower bounds of a linear cascade (docs/dwell_time.md).

    On the unforced cascade (d = 0), per diagonal block when the jumps keep it triangular: Geromel &
    Colaneri's MDT and Hespanha & Morse's ADT bound for every N0, each with quadratic forms on the best of a
    few lifts; and destabilising periodic signals found by search on the stacked system (MDT, and ADT at
    N0 = max(the spec's N0, 2)). None for a nonlinear or one-mode spec.
    """
    from certgen.bounds import dwell

    vblocks = dwell.vertex_blocks(model)
    # the quadratic form first; the lifts (one SDP each where they fail) only where no destabilising signal
    # already shows that none can exist, or where there is no exact monodromy to search for one (an inclusion)
    tried: dict[tuple[int, int], Any] = {}
    common = dwell.common_blocks(vblocks, (1,), tried) if vblocks is not None else None
    if vblocks is not None and common is not None:
        return _common_brackets(vblocks, common)
    rblock = dwell.region_block(model)
    if rblock is not None:
        from certgen.bounds.regional import LEVEL_BACKOFF, level_in_box

        assert model.region is not None  # region_block needs one
        c = dwell.common_certificate(rblock[0], rblock[1])
        coords = _coords(model)
        level = level_in_box(c.P, coords, model.region) * (1 - LEVEL_BACKOFF) if c is not None else 0.0
        if c is not None and 0 < level < math.inf:
            # scaled so that the set is {z'Pz <= 1}: the level of an unscaled P (about 1e5) tells a reader nothing
            c = replace(c, P=c.P / level)
            return _common_brackets([rblock], [c], 1.0, _reach(c.P, coords, 1.0))
    stack, blocks = dwell.cascade_stack(model), dwell.cascade_blocks(model)
    if stack is None or blocks is None:
        lifted = dwell.common_blocks(vblocks, tried=tried) if vblocks is not None else None
        return _common_brackets(vblocks, lifted) if vblocks is not None and lifted is not None else None
    As, Js, names = stack

    def witness(w: dwell.Witness | None) -> DwellWitness | None:
        if w is None:
            return None
        return DwellWitness(bound=w.bound, n0=w.n0, modes=[names[i] for i in w.modes], dwells=list(w.dwells),
                            rho=w.rho)

    import warnings

    # a comparison never fails the analysis: on badly scaled systems (overflowing exponentials) it is omitted
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            how = FULL_SEARCH if full else DEFAULT_SEARCH
            mdt_w, adt_w = how.mdt(As, Js), how.adt(As, Js, max(n0, 2.0))
            lifted = (dwell.common_blocks(vblocks, tried=tried) if vblocks is not None and mdt_w is None
                      and adt_w is None else None)
            if vblocks is not None and lifted is not None:
                return _common_brackets(vblocks, lifted)
            mdt_res, adt_res = dwell.mdt_blocks(blocks), dwell.adt_blocks(blocks)
            per_n0 = [how.adt(As, Js, k) for k in FULL_N0] if full else []
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, NumericalError):
        return None
    finite = [v for w in (mdt_w, adt_w, *per_n0) if w is not None for v in (w.bound, w.rho, *w.dwells)]
    if not all(math.isfinite(v) for v in finite if v != math.inf):
        return None
    mdts = [(b, c, d) for b, (c, d) in zip(blocks, mdt_res, strict=True)] if mdt_res is not None else []
    adts = [(b, c) for b, c in zip(blocks, adt_res, strict=True)] if adt_res is not None else []
    mdt_ok, adt_ok = bool(mdts), bool(adts)
    mdt_blocks = [DwellBlock(states=list(b[2]), degree=d, bound=c.T, P=[p[0].tolist() for p in c.P])
                  for b, c, d in mdts]
    adt_blocks = [DwellBlock(states=list(b[2]), degree=c.degree, bound=c.T, P=[p.tolist() for p in c.P],
                             rate=c.a, jump_gain=c.mu) for b, c in adts]
    split = "per diagonal block (x, e)" if len(blocks) > 1 else "on the stacked (x, e)"
    note = ("MDT: every signal whose dwells are all >= mdt is GUES (Geromel & Colaneri with exact matrix "
            "exponentials); ADT: every signal with average dwell time > adt, for every N0, is GUES (Hespanha & "
            f"Morse, ln(jump gain) / rate). Both {split}, with quadratic forms on the best lift that fits "
            f"{dwell.MAX_LIFT_DIM} coordinates (MDT degree {', '.join(map(str, dwell.LIFT_DEGREES))}; ADT degree "
            f"{', '.join(map(str, dwell.ADT_DEGREES))}); P verified by eigenvalues in floating point, not proved. "
            "With N0 = 1 an ADT signal is exactly an MDT signal, so mdt is then also an ADT bound. Lower bounds: "
            "destabilising periodic signals found by a local search (spectral radius of the monodromy > 1); the "
            "true critical values lie between.")
    return DwellBrackets(
        mdt=max(c.T for _, c, _ in mdts) if mdt_ok else None,
        mdt_method="; ".join(f"states {b[2][0]}-{b[2][1] - 1}: gc" + (f"-lifted(degree={d})" if d > 1 else "")
                             for b, _, d in mdts),
        mdt_lower=witness(mdt_w), adt_lower=witness(adt_w), note=note, mdt_blocks=mdt_blocks,
        adt_lower_n0=[w for w in map(witness, per_n0) if w is not None],
        search=how.describe() + (", ADT witnesses at N0 = 2, 3, 4" if full else ""),
        adt=max(c.T for _, c in adts) if adt_ok else None,
        adt_method="; ".join(f"states {b[2][0]}-{b[2][1] - 1}: degree {c.degree}" for b, c in adts),
        adt_blocks=adt_blocks)


def _every_signal_estimate(brackets: DwellBrackets | None, regional: bool, unit: str | None) -> str:
    """For plain modes with a common Lyapunov function of the x block (docs/dwell_time.md §D8): the estimate that
    holds under every switching signal, |x(t)| <= kappa e^(-lambda t) |x(0)| with kappa = (lambda_max(P) /
    lambda_min(P))^(1/(2k)) and lambda = rate / (2k), V = z'Pz of degree 2k (|z| = |x|^k); kappa rounded up and
    lambda down. "" otherwise."""
    if brackets is None or not brackets.common or regional or not brackets.mdt_blocks:
        return ""
    b = brackets.mdt_blocks[0]
    if b.states[0] != 0 or b.rate is None or not b.rate > 0:
        return ""
    kappa, lam, _ = _block_decay(b, b.rate)
    t = "" if not unit else f"time in {unit}; "
    return (f"; under every switching signal |x(t)| <= {fmt_up(kappa, 3)} e^(-{fmt_down(lam, 3)} t) |x(0)| ({t}"
            f"from the common {'quadratic' if b.degree == 1 else f'degree-{2 * b.degree} polynomial'} V of x: "
            "(lambda_max / lambda_min of its P)^(1/degree) and its rate / degree)")


def _block_decay(b: DwellBlock, rate: float) -> tuple[float, float, float]:
    """A common V = z'Pz of degree 2k (|z| = |state|^k) decaying at ``rate``: (kappa, lambda, lambda_min(P)) with
    |state(t)| <= kappa e^(-lambda t) |state(0)|, kappa = (lambda_max / lambda_min)^(1/(2k)) and lambda the rate
    verify proves (``rate`` less COMMON_PROOF_BACKOFF) over 2k, so that a stated estimate is the proved one."""
    from certgen.bounds.dwell import COMMON_PROOF_BACKOFF

    ev = np.linalg.eigvalsh(0.5 * (np.array(b.P[0]) + np.array(b.P[0]).T))
    k2 = 2 * b.degree
    return float((ev.max() / ev.min()) ** (1.0 / k2)), rate * (1 - COMMON_PROOF_BACKOFF) / k2, float(ev.min())


def _coupled_estimate(model: Model, brackets: DwellBrackets | None, unit: str | None) -> str:
    """The estimate of the unforced triangular cascade (d = 0) under every switching signal, from quadratic common
    V_x = x'P_x x and V_e = e'P_e e (docs/dwell_time.md §D8, "An estimate for every signal"): |e(t)| <= k_e
    e^(-l_e t) |e(0)|, and along x' = Ax + Be, d/dt sqrt(V_x) <= -l_x sqrt(V_x) + b |e| with b the largest
    ||P_x^(1/2) B|| over the modes' vertices, so that |z(t)| <= K e^(-l t) |z(0)| with l = min(l_x, l_e) and
    K = k_x + k_e + b k_e / (sqrt(lambda_min(P_x)) |l_x - l_e|) (the convolution of two exponentials); where the
    rates are within 10 % of each other, l/2 and t e^(-l t) <= 2 e^(-l t / 2) / (e l) instead. Rates at the proved
    rate (the stored one less COMMON_PROOF_BACKOFF), K rounded up, l down; "" unless both blocks are quadratic."""
    import scipy.linalg as sla

    if brackets is None or not brackets.common or len(brackets.mdt_blocks) != 2:
        return ""
    bx, be = brackets.mdt_blocks
    if bx.degree != 1 or be.degree != 1 or bx.rate is None or be.rate is None or bx.states != [0, model.n_c]:
        return ""
    (kx, lx, px_min), (ke, le, _) = _block_decay(bx, bx.rate), _block_decay(be, be.rate)
    root = np.real(sla.sqrtm(0.5 * (np.array(bx.P[0]) + np.array(bx.P[0]).T)))
    bgain = max(float(np.linalg.norm(root @ B, 2)) for m in model.modes for B in m.vertices("B"))
    lam = min(lx, le)
    if abs(lx - le) >= 0.1 * lam:
        K, rate = kx + ke + bgain * ke / (math.sqrt(px_min) * abs(lx - le)), lam
    else:
        K, rate = kx + ke + 2 * bgain * ke / (math.sqrt(px_min) * math.e * lam), lam / 2
    t = "" if not unit else f"time in {unit}; "
    return (f"; and, for d = 0, under every switching signal |(x, e)(t)| <= {fmt_up(K, 3)} e^(-{fmt_down(rate, 3)} t) "
            f"|(x, e)(0)| ({t}from the common quadratic V of each block and the coupling B, docs/dwell_time.md §D8)")


def _linear_in_state(model: Model) -> bool:
    """Every mode linear in the state: matrices, or a family's matrices over its box (``samples``: the hull of its
    vertices holds A(theta(t)), so GUES of the unforced cascade gives ISS from d for parameters varying in time);
    not a nonlinear mode's enclosure, which holds on the enclosed field only."""
    return not any(m.exprs is not None or (m.nonlinear and m.samples is None) for m in model.modes)


def _coords(model: Model) -> list[str]:
    """The names of the cascade's coordinates z = (x, e), as a region's box names them."""
    return [f"x{i + 1}" for i in range(model.n_c)] + [f"e{i + 1}" for i in range(model.n_o)]


def _reach(P: Any, coords: Sequence[str], level: float) -> dict[str, float]:
    """How far {z'Pz <= level} reaches along each coordinate: sqrt(level (P^-1)_ii)."""
    Pinv = np.linalg.inv(0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T))
    return {k: math.sqrt(level * float(Pinv[i, i])) for i, k in enumerate(coords)}


def _common_brackets(blocks: Sequence[Any], common: Sequence[Any], level: float | None = None,
                     extent: dict[str, float] | None = None) -> DwellBrackets:
    """The bracket of a cascade with one Lyapunov function (quadratic or lifted) per diagonal block (§D8):
    MDT = ADT = 0 for every N0, closed from below by 0, so no destabilising signal is searched. ``level``: a spec
    with a region, where the claim holds from the sublevel set {z'Pz <= level} inside the box."""
    rows = [DwellBlock(states=list(b[2]), degree=c.degree, bound=0.0, P=[c.P.tolist()] * len(b[0]), rate=c.a,
                       jump_gain=c.mu) for b, c in zip(blocks, common, strict=True)]
    split = "per diagonal block (x, e)" if len(blocks) > 1 else "on the stacked (x, e)"
    inclusion = any(len(vs) > 1 for b in blocks for vs in b[0])
    lifted = [f"states {b[2][0]}-{b[2][1] - 1}: degree {2 * c.degree}" for b, c in zip(blocks, common, strict=True)
              if c.degree > 1]
    note = (f"one {common_kind(c.degree for c in common)} for every mode {split}"
            + (" and every vertex of the modes' inclusions" if inclusion else "")
            + ", decreasing along every mode and not growing at any switch (jumps other than the identity checked "
            "with a margin): every switching signal is GUES, so the minimum dwell time and the ADT bound are 0 for "
            "every N0 and no destabilising signal exists"
            + ("" if not lifted else " (" + "; ".join(lifted) + ": V = z'Pz on the monomials z of half that "
               "degree, docs/dwell_time.md §D8; a block's rate is V's, that degree times the rate of the bound on "
               "the block's state)")
            + (" (the vertices hold for parameters varying in time too: the lifted flow is linear in the matrix)"
               if inclusion and lifted else "")
            + "; P verified here by eigenvalues in floating point"
            + ("" if level is not None else " (certgen verify proves it in rational arithmetic where the vertices "
               "are exact data: not a nonlinear mode's enclosure)")
            + ("" if level is None else f"; REGIONAL: the enclosures hold on the declared box, so the claim is made "
               f"from {{z'Pz <= {fmt_down(level, 6)}}}, the largest sublevel set inside the box (it reaches "
               + ", ".join(f"|{k}| <= {fmt_down(v, 3)}" for k, v in (extent or {}).items())
               + "), which V's decrease keeps invariant under every switching signal"))
    kind = common_kind((c.degree for c in common), short=True)
    method = f"common {kind} ({split}{'' if level is None else ', regional'})"
    return DwellBrackets(mdt=0.0, mdt_method=method, mdt_lower=None, adt_lower=None, note=note, mdt_blocks=rows,
                         adt=0.0, adt_method=method, adt_blocks=rows, common=True, common_level=level,
                         search="not run: with one Lyapunov function for every mode no destabilising signal exists")


def _n0_claim(brackets: DwellBrackets | None, sb: SwitchBound, n0: float, regional: bool,
              failed: bool, linear: bool = True, coords: Sequence[str] = ()) -> tuple[float | None, str]:
    """The dwell-time claims that beat Corollary 1, stated first in the guarantee (issue #19; docs/dwell_time.md).

    With N0 = 1 an ADT signal has every dwell >= tau_a, so a certified minimum dwell time below the N0-uniform
    bound is the spec's ADT certificate (returned as the first value). A lifted ADT bound below Corollary 1's
    covers every N0 for the unforced cascade and is stated as such. A common quadratic Lyapunov function
    (``brackets.common``) is stated as what it is: every switching signal (``linear``: the modes are linear in the
    state and no jump carries d, so GUES gives ISS from d; otherwise the claim stops at the unforced cascade)."""
    if brackets is None or failed or sb.tau_a_bound is None:
        return None, ""
    if brackets.common and brackets.common_level is not None and sb.tau_a_bound > 0:
        P = np.array(brackets.mdt_blocks[0].P[0]) if brackets.mdt_blocks else None
        reach = ("" if P is None or len(coords) != P.shape[0] else " (it reaches " + ", ".join(
            f"|{k}| <= {fmt_down(v, 3)}" for k, v in _reach(P, coords, brackets.common_level).items()) + ")")
        return None, ("from the sublevel set {z'Pz <= " f"{brackets.common_level:g}" "} of one quadratic Lyapunov "
                      f"function for every mode{reach}, inside the declared box (dwell.mdt_blocks; "
                      "docs/dwell_time.md §D8), every switching "
                      "signal, whatever its dwell times, keeps the unforced cascade (d = 0) in that set and makes it "
                      "exponentially stable; and ")
    if regional:
        return None, ""
    if brackets.common and sb.tau_a_bound > 0:
        # an inclusion's claim stops at the unforced cascade, so it does not replace the spec's ISS bound
        kind = common_kind((b.degree for b in brackets.mdt_blocks), short=True)
        return (0.0 if n0 == 1 and linear else None), (
            "every switching signal, whatever its dwell times and for every N0, makes the unforced cascade globally "
            "uniformly exponentially stable"
            + (", hence ISS from d (linear modes" if linear else " (d = 0: a nonlinear mode's enclosure, or jumps "
               "that carry d") + f"; one {kind} for every mode, docs/dwell_time.md §D8; the ISS Lyapunov "
            "functions V_p below need the bound of the next clause); and ")
    clause, T1 = "", None
    if n0 == 1 and brackets.mdt is not None and brackets.mdt < sb.tau_a_bound:
        T1 = brackets.mdt
        clause += (f"with N0 = 1 (the spec's), every switching signal with average dwell time tau_a > {fmt_up(T1)}, "
                   f"i.e. every dwell >= {fmt_up(T1)}, makes the unforced cascade globally uniformly exponentially "
                   "stable, hence ISS from d (linear modes; minimum dwell time, Geromel & Colaneri); and ")
    if brackets.adt is not None and brackets.adt < sb.tau_a_bound:
        clause += (f"every switching signal with average dwell time tau_a > {fmt_up(brackets.adt)} (for every N0) "
                   "makes the unforced cascade globally uniformly exponentially stable, hence ISS from d (linear "
                   "modes; homogeneous polynomial Lyapunov functions, Hespanha & Morse; the ISS Lyapunov functions "
                   "V_p below need the larger bound); and ")
    return T1, clause


SPEC_UNITS = "the spec's units"


def _guarantee(model: Model, gains: Sequence[ModeGains], sb: SwitchBound, n0: float, regional: bool,
               failed: bool, unit: str | None = None) -> str:
    """The certificate's claim in one sentence, with the ISS estimate it gives at twice the bound."""
    from certgen.bounds.cascade import iss_estimate

    if failed or sb.tau_a_bound is None or sb.a is None:
        return "nothing is certified (see the reasons)"
    T = sb.tau_a_bound
    head = (f"every switching signal with average dwell time tau_a > {fmt_up(T)} (for every N0) keeps the switched "
            "cascade ISS from d")
    if regional:
        # the region's initial level divides by chi^N0, so a regional claim is made for the spec's N0 only
        return (f"every switching signal with average dwell time tau_a > {fmt_up(T)} and chatter bound N0 = {n0:g} "
                "(the spec's) keeps the switched cascade ISS from d, on the declared region only (see the region "
                "statement)")
    if model.jumps_carry_d:
        return head + " (Theorem 1; the jumps carry d, so no closed-form estimate is given here)"
    tau = 2 * T if T > 0 else 1.0
    c, r, g = iss_estimate(gains, sb.chi_bar, sb.a, n0, tau)
    # the estimate's constants in their directions (c, g up, the rate r down), at an ADT printed up: it holds for
    # every larger tau_a too
    return (f"{head}; at tau_a = {fmt_up(tau)} with N0 = {n0:g}: |(x, e)(t)| <= {fmt_up(c, 3)} e^(-{fmt_down(r, 3)} t) "
            f"|(x, e)(0)| + {fmt_up(g, 3)} sup|d| (time in {unit or SPEC_UNITS}; the rate falls to 0 and the gain "
            "grows without bound as tau_a approaches the bound)")
