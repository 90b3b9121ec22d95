"""The library API: ``analyze(path)`` runs every stage and returns a Certificate.

spec -> model -> lmi -> bounds -> (sampling) -> symbolic -> check -> Certificate. The CLI and the
tests call this module; nothing here prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import certgen
from certgen.certificate import Certificate, Check, ModeCert, PairCert, SpecRef
from certgen.errors import SpecError
from certgen.spec.load import LoadedSpec, load_spec


@dataclass(frozen=True)
class Options:
    """Knobs of one analysis.

    Attributes
    ----------
    objective:
        Overrides ``design.objective`` of the spec (``lyapunov`` or ``max-decay``).
    points:
        Sampled points per grid check.
    tau_a:
        Overrides ``dwell.tau_a`` of the spec.
    compare:
        Also compute the bound under the other objectives and constructions (``bounds`` in the JSON).
    """

    objective: str | None = None
    points: int = 20_000
    tau_a: float | None = None
    compare: bool = True


def analyze(path: str | Path, options: Options | None = None) -> Certificate:
    """Load ``path`` and certify it. Raises SpecError (exit 2) or NumericalError (exit 3)."""
    return analyze_loaded(load_spec(path), options or Options())


def analyze_loaded(loaded: LoadedSpec, options: Options) -> Certificate:
    """Run the stages on a loaded spec; spec errors found past loading get the file and line too."""
    from certgen.spec.schema import CascadeSpec

    try:
        if isinstance(loaded.spec, CascadeSpec):
            return _analyze_cascade(loaded, options)
        from certgen.pipeline.sampled import analyze_sampled

        return analyze_sampled(loaded, options)
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None


@dataclass(frozen=True)
class ModeStage:
    """Result of the LMI and bounds stages for all modes (``gains`` empty when a mode failed)."""

    gains: list[object]
    reasons: list[str]
    checks: list[Check]
    objective: str = ""  # the objective actually used (min-bound falls back to max-decay)
    note: str = ""


def design_modes(loaded: LoadedSpec, objective: str, sampled: bool) -> ModeStage:
    """P_o, P_c per mode (designed, or verified when ``given``) and the ISS constants of Prop. 2."""
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import Infeasible, LyapunovSolution, NotHurwitz, solve_lyapunov, verify
    from certgen.model.core import build_model

    model = build_model(loaded.spec)
    gains: list[object] = []
    reasons: list[str] = []
    checks: list[Check] = []
    matrix_names = ("A - L C", "A - B K") if sampled else ("F", "A")
    for i, mode in enumerate(model.modes):
        sols = []
        nonlin = sampled and model.sampled[i].nonlinear
        names = (("the Jacobian enclosure of e' (at d_y = 0)", "the Jacobian enclosure of x' (at w = 0)")
                 if nonlin else matrix_names)
        reasons += list(model.sampled[i].reasons) if sampled else []
        for which, A, mname in (("o", mode.F, names[0]), ("c", mode.A, names[1])):
            verts = mode.vertices("F" if which == "o" else "A")
            given = getattr(mode.given, f"P_{which}", None) if mode.given is not None else None
            sol: LyapunovSolution | None
            if given is not None:
                P = np.array(given, dtype=float)
                if not np.allclose(P, P.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(P).max()))):
                    raise SpecError(f"modes[{i}].given.P_{which}", "must be symmetric").located(
                        loaded.file, loaded.yaml.line(f"modes[{i}].given.P_{which}"))
                sol = verify(verts, P, "given", "given")
                if sol.min_eig_P <= 0 or sol.min_eig_Q <= 0:
                    reasons.append(
                        f"mode '{mode.name}': given P_{which} fails: lambda_min(P_{which}) = {sol.min_eig_P:.6g}, "
                        f"lambda_min(-({mname})'P_{which} - P_{which}({mname})) = {sol.min_eig_Q:.6g} "
                        "(both must be > 0)")
                    checks.append(Check(name=f"given P_{which} > 0 and Q_{which} > 0", mode=mode.name,
                                        method="lmi", status="failed",
                                        worst_margin=min(sol.min_eig_P, sol.min_eig_Q), points=0))
                    sol = None
            else:
                try:
                    sol = solve_lyapunov(A, objective, verts)
                except NotHurwitz as exc:
                    ev = ", ".join(f"{complex(v):.4g}" for v in exc.eigenvalues)
                    what = (f"a vertex of {mname} is not Hurwitz (eigenvalues {ev}); no common quadratic "
                            f"Lyapunov function V_{which} exists for the enclosure") if len(verts) > 1 else (
                            f"{mname} is not Hurwitz (eigenvalues {ev}); no quadratic Lyapunov function "
                            f"V_{which} exists")
                    reasons.append(f"mode '{mode.name}': {what}")
                    checks.append(Check(name=f"{mname} Hurwitz", mode=mode.name, method="lmi", status="failed",
                                        worst_margin=-float(np.max(exc.eigenvalues.real)), points=0))
                    sol = None
                except Infeasible as exc:
                    reasons.append(f"mode '{mode.name}': no common quadratic Lyapunov function V_{which} for the "
                                   f"{len(verts)} vertices of {mname} ({exc})")
                    checks.append(Check(name=f"common P_{which} for {mname}", mode=mode.name, method="lmi",
                                        status="failed", worst_margin=None, points=0))
                    sol = None
                if sol is None and nonlin:
                    from certgen.check.evidence import instability_evidence

                    ev_reasons, ev_checks = instability_evidence(model.sampled[i], which)
                    reasons += ev_reasons
                    checks += ev_checks
            sols.append(sol)
        if sols[0] is None or sols[1] is None:
            continue
        weight = mode.given.weight if mode.given is not None else None
        B_z = model.sampled[i].B_z if sampled else None
        B_z_set = model.sampled[i].B_z_set if sampled else None
        g = mode_gains(mode, sols[0], sols[1], weight, B_z, B_z_set)
        if not g.a_p > 0:
            reasons.append(f"mode '{mode.name}': weight {g.weight:.6g} must exceed nu_bar = {g.nu_bar:.6g} "
                           "(otherwise a_p <= 0)")
            continue
        gains.append(g)
    return ModeStage(gains, reasons, checks)


def mode_cert(g: object, sampled: bool = False) -> ModeCert:
    from certgen.bounds.cascade import ModeGains
    from certgen.report.symbolic import as_rows

    assert isinstance(g, ModeGains)
    return ModeCert(
        name=g.name, P_o=as_rows(g.P_o), P_c=as_rows(g.P_c), Q_o=as_rows(g.lyap_o.Q), Q_c=as_rows(g.lyap_c.Q),
        a_o=g.a_o, gamma_o=g.gamma_o, a_c=g.a_c, gamma_c=g.gamma_c, gamma_c_d=g.gamma_c_d, nu_bar=g.nu_bar,
        weight=g.weight, a_p=g.a_p, gamma_p=g.gamma_p, objective=g.lyap_o.objective, solver=g.lyap_o.solver,
    )


def solver_info() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"certgen": certgen.__version__}
    for pkg in ("cvxpy", "clarabel", "casadi", "sympy", "numpy", "scipy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover
            out[pkg] = "absent"
    return out


def failed_check_reasons(checks: list[Check]) -> list[str]:
    out = []
    for c in checks:
        if c.status == "failed":
            where = f"mode '{c.mode}'" if c.mode and "->" not in c.mode else f"switch {c.mode}"
            wit = ""
            if c.witness:
                wit = " at " + ", ".join(f"{k} = {v:.6g}" for k, v in c.witness.items())
            margin = f"{c.worst_margin:.6g}" if c.worst_margin is not None else "n/a"
            out.append(f"{where}: {c.name} fails ({c.method}): worst margin {margin}{wit}")
    return out


def min_bound_gains(model: object, full: bool = False) -> tuple[list[object], object]:
    """ModeGains from the min-bound design (block-diagonal V_p, gains from one LMI; certgen.design.min_bound)."""
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import verify
    from certgen.model.core import Model
    from certgen.design.min_bound import certified_rate, design_min_bound

    assert isinstance(model, Model)
    design = design_min_bound(model, full=full)
    gains: list[object] = []
    for mode, Pc, W in zip(model.modes, design.P_c, design.W, strict=True):
        lo = verify(mode.vertices("F"), W, "min-bound", "CLARABEL")
        lc = verify(mode.vertices("A"), Pc, "min-bound", "CLARABEL")
        a_p, gamma_p = certified_rate(mode, lc.P, lo.P)
        g = mode_gains(mode, lo, lc, weight=1.0)
        gains.append(replace(g, a_p=a_p, gamma_p=gamma_p))
    return gains, design


def _direct_bound(model: object) -> float | None:
    """The comparison construction: one full quadratic V_p on (x, e) per mode (not the paper's cascade
    construction); its rate is verified by a generalised eigenvalue, its chi likewise (identity-type jumps)."""
    import math

    from certgen.bounds.cascade import exact_chi, round_up
    from certgen.model.core import Model
    from certgen.design.min_bound import design_min_bound

    assert isinstance(model, Model)
    d = design_min_bound(model, full=True)
    assert d.M_full is not None
    a = min(d.a_p)
    Ms = {m.name: M for m, M in zip(model.modes, d.M_full, strict=True)}
    chi = 1.0
    for (p, q), jump in model.jumps.items():
        N = jump.J.T @ Ms[q] @ jump.J
        chi = max(chi, exact_chi(0.5 * (N + N.T), Ms[p]))
    return round_up(math.log(chi) / a) if chi > 1 else 0.0


def _cascade_design(loaded: LoadedSpec, model: object, objective: str) -> tuple[ModeStage, object | None]:
    from certgen.bounds.cascade import switch_bound
    from certgen.model.core import Model

    assert isinstance(model, Model)
    has_given = any(m.given is not None for m in model.modes)
    if objective == "min-bound" and not has_given:
        pre = design_modes(loaded, "lyapunov", sampled=False)  # Hurwitz checks and their messages
        if pre.reasons:
            return pre, None
        from certgen.errors import NumericalError

        try:
            gains, _ = min_bound_gains(model)
            stage = ModeStage(gains, [], [], "min-bound")
        except NumericalError as exc:
            # the bound search can fail on hard systems where the per-block design still works
            fb = design_modes(loaded, "max-decay", sampled=False)
            stage = ModeStage(fb.gains, fb.reasons, fb.checks, "max-decay",
                              f"min-bound failed ({exc}); fell back to max-decay")
    else:
        stage = design_modes(loaded, objective if objective != "min-bound" else "max-decay", sampled=False)
    if stage.reasons:
        return stage, None
    eps = getattr(loaded.spec.design, "epsilon", None)
    return stage, switch_bound(model, stage.gains, eps)  # type: ignore[arg-type]


def _analyze_cascade(loaded: LoadedSpec, options: Options) -> Certificate:
    from certgen.bounds.cascade import ModeGains, SwitchBound
    from certgen.certificate import BoundEntry
    from certgen.check.cascade import cascade_checks
    from certgen.errors import NumericalError
    from certgen.model.core import build_model
    from certgen.bounds.periodic import periodic_lower_bound
    from certgen.check.proofs import prove_cascade
    from certgen.report.symbolic import build_symbolic

    spec = loaded.spec
    model = build_model(spec)
    objective = options.objective or spec.design.objective
    tau_a = options.tau_a if options.tau_a is not None else spec.dwell.tau_a
    eps = getattr(spec.design, "epsilon", None)
    if model.jumps_carry_d and eps is None:
        raise SpecError("design.epsilon", "required when a jump map has J_d != 0 (Theorem 1's epsilon)",
                        loaded.file, loaded.yaml.line("design"))
    designs: dict[str, tuple[ModeStage, object | None]] = {}

    def design(obj: str) -> tuple[ModeStage, object | None]:
        # each objective's design is used up to three times (regional choice, certificate, comparison)
        if obj not in designs:
            designs[obj] = _cascade_design(loaded, model, obj)
        return designs[obj]

    if model.region is not None and options.objective is None and "objective" not in spec.design.model_fields_set:
        objective = _best_regional_objective(loaded, model, design)
    stage, sb_obj = design(objective)
    if stage.objective:
        objective = stage.objective
    reasons = list(stage.reasons)
    checks = list(stage.checks)
    ref = SpecRef(name=spec.name, path=loaded.file, sha256=loaded.sha256)
    theorem = ("Corollary 1 (linear cascade, quadratic V_p, psi(s) = a s)" if not model.jumps_carry_d
               else "Theorem 1 with quadratic V_p, psi(s) = a s, and Young's split of the jump's d term")
    if stage.note:
        theorem += f"; {stage.note}"
    gains = [g for g in stage.gains if isinstance(g, ModeGains)]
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
        checks += cascade_checks(model, gains, sb, options.points)
    proofs = prove_cascade(model, gains, sb)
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
        reasons.append(
            f"proposed tau_a = {tau_a:.6g} is not above the certified bound {sb.tau_a_bound:.6g} "
            f"({theorem}: tau_a > ln(chi_bar)/a with chi_bar = {sb.chi_bar:.6g} set by switch {pair}, "
            f"a = {sb.a:.6g} set by mode '{sb.a_mode}')")
    all_proved = bool(proofs) and all(c.status == "proved" for c in proofs)
    chosen_status = "failed" if reasons and sb.tau_a_bound is not None and any(
        c.status == "failed" for c in checks) else ("proved" if all_proved else "passed")
    bounds = [BoundEntry(objective=objective, construction=_construction(objective), tau_a_bound=sb.tau_a_bound,
                         status=chosen_status, detail="the certificate's objective")]
    for other in ("lyapunov", "max-decay", "min-bound"):
        if other == objective or not options.compare:
            continue
        try:
            st, sbo = design(other)
            val = sbo.tau_a_bound if isinstance(sbo, SwitchBound) and not st.reasons else None
            if model.region is not None and isinstance(sbo, SwitchBound) and val is not None:
                val = _cascade_region(loaded, model, [g for g in st.gains if isinstance(g, ModeGains)], sbo)[3]
            bounds.append(BoundEntry(objective=other, construction=_construction(other), tau_a_bound=val,
                                     status="passed", detail="P verified by eigenvalues; not grid-checked"))
        except NumericalError as exc:
            bounds.append(BoundEntry(objective=other, construction=_construction(other), tau_a_bound=None,
                                     status="error", detail=str(exc)))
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
    lower = periodic_lower_bound(model, t_max, simulate=options.compare, key=loaded.sha256)
    sym = build_symbolic([g.name for g in gains], [g.weight for g in gains], [g.P_o for g in gains],
                         [g.P_c for g in gains], sb.a, sampled=False)
    return Certificate(
        certgen_version=certgen.__version__, spec=ref, kind=model.kind,
        verdict="not-certified" if reasons else "certified", reasons=reasons,
        modes=[mode_cert(g) for g in gains],
        pairs=[PairCert(source=pg.source, target=pg.target, chi_exact=pg.chi_exact, chi_defchibar=pg.chi_ratio,
                        rho=pg.rho) for pg in sb.pairs],
        chi_bar=sb.chi_bar, chi_exact=sb.chi_exact, chi_defchibar=sb.chi_defchibar,
        chi_pair=list(sb.chi_pair) if sb.chi_pair else None, rho=sb.rho, epsilon=sb.epsilon, a=sb.a,
        a_mode=sb.a_mode, tau_a_bound=sb.tau_a_bound, tau_a=tau_a, N0=spec.dwell.N0, theorem=theorem,
        objective=objective, bounds=bounds, tau_a_periodic_lower=lower, regional=region_cert is not None,
        region=region_cert, checks=checks, V=sym.V, W=sym.W, solver=solver_info())


def _best_regional_objective(loaded: LoadedSpec, model: object,
                             design: Callable[[str], tuple[ModeStage, object | None]]) -> str:
    """The objective with the smallest regional bound (the bound-minimising design can have a large ISS
    gain, which the disturbance term of the regional claim punishes); min-bound when none has a claim."""
    from certgen.bounds.cascade import ModeGains, SwitchBound
    from certgen.errors import NumericalError

    best, best_tau = "min-bound", math.inf
    for obj in ("min-bound", "max-decay"):
        try:
            st, sbo = design(obj)
        except NumericalError:
            continue
        if st.reasons or not isinstance(sbo, SwitchBound):
            continue
        tau = _cascade_region(loaded, model, [g for g in st.gains if isinstance(g, ModeGains)], sbo)[3]
        if tau is not None and tau < best_tau:
            best, best_tau = st.objective or obj, tau
    return best


def _cascade_region(loaded: LoadedSpec, model: object, gains: Sequence[object],
                    sb: object) -> tuple[object | None, list[Check], str | None, float | None]:
    """The regional claim of a cascade spec (certgen.model.region): its JSON block, its exact containment
    proofs, the reason when there is none, and the regional ADT bound. All empty without a region."""
    from certgen.bounds.cascade import ModeGains, SwitchBound
    from certgen.certificate import RegionCert
    from certgen.model.core import Model
    from certgen.model.region import Region, cascade_claim, containment_checks

    assert isinstance(model, Model) and isinstance(sb, SwitchBound)
    region = model.region
    if region is None:
        return None, [], None, sb.tau_a_bound
    assert isinstance(region, Region)
    if model.jumps_carry_d and region.disturbance > 0:
        raise SpecError("region.disturbance", "a regional certificate with a disturbance needs jump maps without "
                        "J_d (the jump's d term would need its own invariance argument); set it to 0 or drop J_d")
    gs = [g for g in gains if isinstance(g, ModeGains)]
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
    if objective == "min-bound":
        return "cascade (block-diagonal V_p = V_c + W_p-weighted V_o), ISS gains from one LMI, bound minimised"
    return "cascade, the paper's Prop. 2 construction (V_p = 4 nu_bar V_o + V_c, Section 3 constants)"
