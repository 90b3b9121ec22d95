"""The per-mode stage shared by both kinds: P_o, P_c per mode and the constants of Prop. 2, and the pieces of
a certificate every analysis fills the same way (mode blocks, solver versions, reasons from failed checks)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

import certgen
from certgen.bounds.cascade import ModeGains
from certgen.certificate import Check, ModeCert
from certgen.design.min_bound import BoundDesign
from certgen.errors import SpecError
from certgen.model.core import Model
from certgen.spec.load import LoadedSpec


@dataclass(frozen=True)
class ModeStage:
    """Result of the LMI and bounds stages for all modes (``gains`` empty when a mode failed)."""

    gains: list[ModeGains]
    reasons: list[str]
    checks: list[Check]
    objective: str = ""  # the objective actually used (min-bound falls back to max-decay)
    note: str = ""


def design_modes(loaded: LoadedSpec, model: Model, objective: str, sampled: bool) -> ModeStage:
    """P_o, P_c per mode (designed, or verified when ``given``) and the ISS constants of Prop. 2."""
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import Infeasible, LyapunovSolution, NotHurwitz, solve_lyapunov, verify

    gains: list[ModeGains] = []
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
                    if sampled:
                        fix = ("an observer gain L that makes A - L C Hurwitz" if which == "o"
                               else "a feedback gain K that makes A - B K Hurwitz")
                    else:
                        fix = f"a Hurwitz {mname} (Theorem 1 and Corollary 1 need every mode stable on its own)"
                    what = (f"a vertex of {mname} is not Hurwitz (eigenvalues {ev}); no common quadratic "
                            f"Lyapunov function V_{which} exists for the enclosure; {_enclosure_hint(loaded)}"
                            ) if len(verts) > 1 else (
                            f"{mname} is not Hurwitz (eigenvalues {ev}); no quadratic Lyapunov function "
                            f"V_{which} exists; try: {fix}")
                    reasons.append(f"mode '{mode.name}': {what}")
                    checks.append(Check(name=f"{mname} Hurwitz", mode=mode.name, method="lmi", status="failed",
                                        worst_margin=-float(np.max(exc.eigenvalues.real)), points=0))
                    sol = None
                except Infeasible as exc:
                    reasons.append(f"mode '{mode.name}': no common quadratic Lyapunov function V_{which} for the "
                                   f"{len(verts)} vertices of {mname} ({exc}); {_enclosure_hint(loaded)}")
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


def mode_cert(g: ModeGains, sampled: bool = False) -> ModeCert:
    from certgen.report.symbolic import as_rows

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


def _enclosure_hint(loaded: LoadedSpec) -> str:
    """What to try when the vertices of a Jacobian enclosure (or of a parameter box) admit no common quadratic
    Lyapunov function."""
    if loaded.family is not None:
        return ("try: a smaller parameter box (parameters.*.range; the vertices are taken over the box), entries "
                "affine in the ranged parameters (k/m with m ranged is enclosed by intervals, which loses the "
                "correlation between entries), or certgen sweep for a certificate per value")
    if loaded.spec.region is not None:
        return ("try: a smaller region.box (the enclosure is taken over the box, so a smaller box gives "
                "fewer and closer vertices), or weaker nonlinear terms")
    return ("try: a region (region.box) on which the nonlinear terms vary less (a regional certificate), or "
            "weaker nonlinear terms")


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


def min_bound_gains(model: Model, full: bool = False,
                    gamma_cap: tuple[float, ...] | None = None) -> tuple[list[ModeGains], BoundDesign]:
    """ModeGains from the min-bound design (block-diagonal V_p, gains from one LMI; certgen.design.min_bound);
    with ``gamma_cap`` the gains are those at the search's rate, which the cap holds at."""
    from certgen.bounds.cascade import mode_gains
    from certgen.design.lyapunov import verify
    from certgen.design.min_bound import certified_rate, design_min_bound

    design = design_min_bound(model, full=full, gamma_cap=gamma_cap)
    rate = design.a_target if gamma_cap is not None else None
    gains: list[ModeGains] = []
    for mode, Pc, W in zip(model.modes, design.P_c, design.W, strict=True):
        lo = verify(mode.vertices("F"), W, "min-bound", "CLARABEL")
        lc = verify(mode.vertices("A"), Pc, "min-bound", "CLARABEL")
        a_p, gamma_p = certified_rate(mode, lc.P, lo.P, rate=rate)
        g = mode_gains(mode, lo, lc, weight=1.0)
        gains.append(replace(g, a_p=a_p, gamma_p=gamma_p))
    return gains, design
