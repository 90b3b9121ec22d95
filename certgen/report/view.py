"""The report view model: what the Markdown and LaTeX templates show, built once from a Certificate.

Both templates lay out this one model; every number in a report comes from here (from the
Certificate, or, for the system matrices, from the spec file the Certificate names), and templates
only format it. Formulas are LaTeX math (``Math``) that both formats embed between ``$`` signs;
``Prose`` is trusted text with inline math between ``$`` signs; any other string is untrusted
text that the renderer escapes.

References
----------
Zhang & Tanwani, "ISS Lyapunov functions for cascade switched systems and sampled-data control",
Automatica 2019: assumptions (L1)-(L5), (A1)-(A2), (D1)-(D3); Proposition 2, Theorem 1, Corollary 1,
Theorem 2. The corrected formulas are derived in docs/derivations.md.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from types import NoneType, UnionType
from typing import Any

from pydantic import BaseModel

from certgen.bounds.cascade import PROP2_LATEX
from certgen.certificate import Certificate, Check, DwellBrackets, Sampling
from certgen.model.core import Model
from certgen.numeric import fmt_down, fmt_up
from certgen.spec.schema import Spec

#: significant digits of the rounded display (the full-precision table and the JSON keep repr)
DISPLAY_DIGITS = 6
#: significant digits of matrix entries
MATRIX_DIGITS = 4
#: larger matrices are summarised by their shape (they stay in the spec and the JSON)
MATRIX_MAX = 8
#: modes per column group of the per-mode constants table (keeps the LaTeX table inside the page)
MODES_PER_TABLE = 4

# the sections of docs/derivations.md that derive each formula (keep in step with its headings)
MODE_SRC = "docs/derivations.md §2 (cascade constants)"
CASCADE_SRC = "docs/derivations.md §3 (jump gain and ADT bound)"
JUMP_D_SRC = "docs/derivations.md §3 (jumps that carry d)"
SAMPLED_SRC = "docs/derivations.md §4 (sampled-data model)"
FILTER_SRC = "docs/derivations.md §5 (sampling design D1-D3)"
THM2_SRC = "docs/derivations.md §5 (Theorem 2 with psi(s) = c0 s)"


class Math(str):
    """LaTeX math source built by certgen (valid in GitHub Markdown math and in amsmath)."""


class Prose(str):
    """Trusted text in which inline math stands between ``$`` signs; the rest is escaped on output."""


@dataclass(frozen=True)
class MatrixView:
    """One matrix for display: ``latex`` holds ``symbol = pmatrix`` (rounded), or ``None`` when too large."""

    symbol: Math
    shape: tuple[int, int]
    latex: Math | None


@dataclass(frozen=True)
class ModeSystem:
    """The dynamics of one mode as the spec gives them, with derived matrices."""

    name: str
    certified: bool
    lines: tuple[tuple[MatrixView, ...], ...]
    expressions: tuple[str, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class JumpView:
    """A non-identity jump map at the switch ``label`` (p->q)."""

    label: str
    lines: tuple[tuple[MatrixView, ...], ...]


@dataclass(frozen=True)
class SystemView:
    """Equations of the family, the modes' matrices and the jump maps (or why they are missing)."""

    equations: tuple[Math, ...]
    modes: tuple[ModeSystem, ...]
    jumps: tuple[JumpView, ...]
    jumps_note: Prose
    note: str


@dataclass(frozen=True)
class Assumption:
    label: str
    statement: Prose


@dataclass(frozen=True)
class FormulaRow:
    """A constant's symbol, formula and where the formula comes from."""

    key: str
    symbol: Math
    formula: Math
    source: str  # coerced to Prose

    def __post_init__(self) -> None:
        object.__setattr__(self, "source", Prose(self.source))


@dataclass(frozen=True)
class ModeTable:
    """Per-mode constants for a group of modes: ``rows[i] = (symbol, key, values per mode)``."""

    modes: tuple[str, ...]
    rows: tuple[tuple[Math, str, tuple[float | None, ...]], ...]


class Up(float):
    """A certified upper threshold or gain (a bound a dwell must exceed, chi, an ISS gain): the templates print it
    rounded up, so that a table never states less than is proved."""


class Down(float):
    """A certified lower bound (a decay rate): printed rounded down."""


#: the direction of every certified number the tables print, by its certificate key (the others, a spec's own values,
#: design coefficients and counts, are printed to nearest; the JSON and the reports' last section hold them in full)
_ROUND_UP = frozenset({"tau_a_bound", "tau_a_bound_n0", "corollary1_tau_a_bound", "chi_bar", "chi_exact",
                       "chi_defchibar", "chi", "chi_chisamp", "rho", "zeta_star", "gamma_o", "gamma_c", "gamma_c_d",
                       "gamma_p", "nu_bar"})
_ROUND_DOWN = frozenset({"a", "a_p", "a_o", "a_c", "c0", "c0_p", "tau_a_periodic_lower"})


def directed(key: str, value: float | None) -> float | None:
    """``value`` marked with the direction its certificate key asks for (:class:`Up`, :class:`Down`), or as it is."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return value
    return Up(value) if key in _ROUND_UP else Down(value) if key in _ROUND_DOWN else value


@dataclass(frozen=True)
class ValueRow:
    """A scalar constant with its value, formula, source and (when one exists) what sets it."""

    key: str
    symbol: Math
    value: float | None
    formula: Math
    source: str  # coerced to Prose
    note: str = ""  # coerced to Prose

    def __post_init__(self) -> None:
        # sources and notes are written in this module: inline math between $ signs, the rest escaped
        object.__setattr__(self, "source", Prose(self.source))
        object.__setattr__(self, "note", Prose(self.note))
        object.__setattr__(self, "value", directed(self.key, self.value))


@dataclass(frozen=True)
class PairRow:
    label: str
    chi_exact: float
    chi_defchibar: float | None
    rho: float
    sets_chi_bar: bool

    def __post_init__(self) -> None:
        for k in ("chi_exact", "chi_defchibar", "rho"):
            object.__setattr__(self, k, directed("chi" if k != "rho" else "rho", getattr(self, k)))


@dataclass(frozen=True)
class BoundRow:
    """The bound under one objective and construction (the side-by-side comparison); ``lower`` for the lower end of a
    bracket (a destabilising signal's dwell), printed rounded down, where a certified bound is printed up."""

    objective: str
    construction: str
    tau_a_bound: float | None
    status: str
    detail: str
    lower: bool = False

    def __post_init__(self) -> None:
        v = self.tau_a_bound
        if v is not None and math.isfinite(v):
            object.__setattr__(self, "tau_a_bound", Down(v) if self.lower else Up(v))


@dataclass(frozen=True)
class LyapunovView:
    name: str
    P_o: MatrixView
    P_c: MatrixView
    V: Math | None
    objective: str
    solver: str


@dataclass(frozen=True)
class CheckRow:
    name: str
    mode: str
    method: str
    status: str
    margin: float | None
    points: int
    witness: str
    detail: str


@dataclass(frozen=True)
class FullRow:
    """One scalar of the certificate JSON at full precision: key, scope and value (None for null)."""

    key: str
    where: str
    value: float | None


@dataclass(frozen=True)
class SamplingModeView:
    name: str
    filters: tuple[Math, ...]
    events: tuple[Math, ...]
    others: tuple[tuple[str, float | None], ...]


@dataclass(frozen=True)
class SamplingView:
    rows: tuple[ValueRow, ...]
    modes: tuple[SamplingModeView, ...]
    texts: tuple[tuple[str, str], ...]
    filter_source: Prose
    front: FrontView | None = None


@dataclass(frozen=True)
class FrontView:
    """``analyze --front``: the table (one row per bound factor), what h* is, and the figure (a path relative to the
    report without its extension: ``.svg`` beside the Markdown, ``.pdf`` beside the LaTeX), when one was written."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    lines: tuple[str, ...]
    figure: str | None


def _default_rule(cert: Certificate) -> str:
    from certgen.report.rule import default_rule_text

    d = cert.sampling.default_rule if cert.sampling is not None else None
    return default_rule_text(d) if d is not None else ""


#: the headline beside a common Lyapunov function of every mode (docs/dwell_time.md §D8): Corollary 1's bound
#: belongs to the ISS Lyapunov functions V_p of the paper's construction, not to the system
COMMON_BOUND_NOTE = ("(the bound of the ISS Lyapunov functions V_p below; the unforced cascade is stable under every "
                     "switching signal, whatever its dwell times: see the guarantee)")


@dataclass(frozen=True)
class ReportView:
    """Everything one report shows, in the order the templates show it."""

    name: str
    kind: str
    verdict: str
    certified: bool
    reasons: tuple[str, ...]
    tau_a_bound: float | None
    tau_a: float | None
    tau_a_certified: bool | None
    theorem: str
    guarantee: str
    bound_note: str  # what the headline bound is when a common Lyapunov function makes it moot, or ""
    default_rule: str  # the rule to implement in one sentence, or "" (no sampled certificate)
    flags: tuple[str, ...]
    skipped: tuple[str, ...]  # what the run did not compute, and the option that does
    parameters: str  # "m = 1, k = 2" at the values the certificate holds for, or ""
    condition: Math
    system: SystemView
    assumptions: tuple[Assumption, ...]
    formulas: tuple[FormulaRow, ...]
    mode_tables: tuple[ModeTable, ...]
    missing_modes: tuple[str, ...]
    hybrid: tuple[ValueRow, ...]
    pairs: tuple[PairRow, ...]
    bounds: tuple[BoundRow, ...]
    objective: str
    regional: bool
    region_statement: str | None
    region_facts: tuple[str, ...]
    chi_pair: str | None
    a_mode: str | None
    lyapunov: tuple[LyapunovView, ...]
    W: Math | None
    sampling: SamplingView | None
    checks: tuple[CheckRow, ...]
    check_counts: tuple[tuple[str, int], ...]
    full: tuple[FullRow, ...]
    solver: tuple[tuple[str, str], ...]
    spec_path: str
    spec_sha256: str
    certgen_version: str
    safety: float
    simulation: SimulationView | None = None
    grid_rate: str = ""


@dataclass(frozen=True)
class SimulationView:
    """``analyze --simulate``: the plots (paths relative to the report) and the statistics lines."""

    figures: tuple[tuple[str, str], ...]
    lines: tuple[str, ...]


# --- numbers and matrices -------------------------------------------------------------------------


def tex_number(v: float, digits: int) -> str:
    """``v`` rounded to ``digits`` significant digits as LaTeX math (``1.5 \\cdot 10^{-5}``)."""
    if math.isnan(v):
        return r"\mathrm{NaN}"
    if math.isinf(v):
        return r"\infty" if v > 0 else r"-\infty"
    s = f"{v:.{digits}g}"
    if s in ("-0", "0"):
        return "0"
    if "e" in s:
        mant, exp = s.split("e")
        return f"{mant} \\cdot 10^{{{int(exp)}}}"
    return s


def matrix_view(symbol: str, rows: Any) -> MatrixView:
    """A rounded pmatrix of ``rows`` (list of rows or 2-d array)."""
    data = [[float(v) for v in row] for row in rows]
    shape = (len(data), len(data[0]) if data else 0)
    if shape[0] > MATRIX_MAX or shape[1] > MATRIX_MAX or 0 in shape:
        return MatrixView(Math(symbol), shape, None)
    body = r" \\ ".join(" & ".join(tex_number(v, MATRIX_DIGITS) for v in row) for row in data)
    return MatrixView(Math(symbol), shape, Math(f"{symbol} = \\begin{{pmatrix}} {body} \\end{{pmatrix}}"))


def _lines(mats: list[MatrixView], width: int = MATRIX_MAX) -> tuple[tuple[MatrixView, ...], ...]:
    """Group matrices into display lines of at most ``width`` columns, so no line overflows the page."""
    out: list[list[MatrixView]] = []
    used = 0
    for m in mats:
        cols = m.shape[1] if m.latex is not None else 2
        if out and used + cols <= width:
            out[-1].append(m)
            used += cols
        else:
            out.append([m])
            used = cols
    return tuple(tuple(line) for line in out)


# --- the system, read back from the spec ----------------------------------------------------------


def _system(cert: Certificate, model: Model | None, spec: Spec | None) -> SystemView:
    from certgen.errors import CertgenError
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    sampled = cert.sampling is not None or cert.kind == "sampled-output-feedback"
    equations = (
        (Math(r"\dot x = A_p x + B_p u_d,\quad y = C_p x"),
         Math(r"\dot z = A_p z + B_p u_d + L_p (y_d - C_p z),\quad u = -K_p z"),
         Math(r"\dot e = (A_p - L_p C_p) e + L_p d_y,\quad \dot x = (A_p - B_p K_p) x - B_p K_p e - B_p K_p d_z"))
        if sampled else (Math(r"\dot x = A_p x + B_p e,\quad \dot e = F_p e + G_p d"),))
    certified = {m.name for m in cert.modes}
    if model is None or spec is None:
        try:
            loaded = load_spec(cert.spec.path)
        except (CertgenError, OSError) as exc:
            return SystemView(equations, (), (), Prose(""), f"the spec file {cert.spec.path} could not be read "
                              f"({type(exc).__name__}); the system matrices are omitted")
        if loaded.sha256 != cert.spec.sha256:
            return SystemView(equations, (), (), Prose(""), f"the spec file {cert.spec.path} changed since the "
                              "analysis (sha256 differs); the system matrices are omitted")
        spec, model = loaded.spec, build_model(loaded.spec, loaded.family)
    modes = []
    if model.sampled:
        for spec_mode, sm in zip(spec.modes, model.sampled, strict=True):
            modes.append(_sampled_mode(spec_mode, sm, sm.name in certified))
    else:
        for m in model.modes:
            mats = [matrix_view(s, M) for s, M in (("A_p", m.A), ("B_p", m.B), ("F_p", m.F), ("G_p", m.G))]
            note = ("at the nominal parameter values; the certificate covers every value in the parameter box "
                    f"({len(m.vertices('A'))} vertex matrices of A_p)" if m.samples is not None else "")
            modes.append(ModeSystem(m.name, m.name in certified, _lines(mats), note=note))
    jumps = tuple(
        JumpView(f"{p}->{q}", _lines([matrix_view("J", j.J), matrix_view("E", j.E)]))
        for (p, q), j in sorted(model.jumps.items()) if not j.identity)
    if sampled:
        note = Prose("At a switch $x$ and $z$ are kept and both channels are resampled "
                     "($y_d = h_q(x)$, $z_d = z$), as in the paper's $G_{sw}$.")
    elif not jumps:
        note = Prose("Every switch keeps the state: $x^+ = x$, $e^+ = e$.")
    else:
        note = Prose("At a switch $p \\to q$: $(x^+, e^+) = J (x, e) + E d$; switches not listed keep the state.")
    return SystemView(equations, tuple(modes), jumps, note, "")


def _sampled_mode(spec_mode: Any, sm: Any, certified: bool) -> ModeSystem:
    """Matrices the spec gives, expressions it gives (nonlinear modes), and the cascade-form matrices:
    exact for linear modes, the centres of the Jacobian enclosures for nonlinear ones."""
    given = [(sym, getattr(part, key)) for sym, part, key in (
        ("A_p", spec_mode.plant, "A"), ("B_p", spec_mode.plant, "B"), ("C_p", spec_mode.plant, "C"),
        ("L_p", spec_mode.observer, "L"), ("K_p", spec_mode.controller, "K"))]
    mats = [matrix_view(sym, M) for sym, M in given if M is not None]
    exprs: list[str] = []
    for lhs, values in (("x{}'", spec_mode.plant.f), ("y{}", spec_mode.plant.h), ("z{}'", spec_mode.observer.f),
                        ("u{}", spec_mode.controller.k)):
        exprs += [f"{lhs.format(i + 1)} = {v}" for i, v in enumerate(values or ())]
    note = ""
    if sm.nonlinear:
        count = len(sm.cascade.vertices("A"))
        mats += [matrix_view(r"\bar F_p", sm.cascade.F), matrix_view(r"\bar A_p", sm.cascade.A)]
        note = (f"nonlinear mode: the LMIs use a polytopic enclosure of the Jacobians ({count} vertices for the "
                "closed loop); shown are the centres, F for the error and A for the closed loop")
    else:
        mats += [matrix_view("A_p - L_p C_p", sm.cascade.F), matrix_view("A_p - B_p K_p", sm.cascade.A)]
        if sm.members is not None:
            note = (f"over the parameter box: shown at the spec's values; the LMIs and checks use the loops at the "
                    f"{len(sm.members)} vertex pairs (A_p, B_p) of the box")
    return ModeSystem(sm.name, certified, _lines(mats),
                      tuple(exprs), note)


# --- assumptions, formulas and sources ------------------------------------------------------------

_CASCADE_ASSUMPTIONS = (
    ("L1", "$V_{o,p}(e) = e^\\top P_{o,p} e$ with $F_p^\\top P_{o,p} + P_{o,p} F_p = -Q_{o,p}$, "
           "$Q_{o,p} > 0$, gives $\\dot V_{o,p} \\le -a_{o,p} V_{o,p} + \\gamma_{o,p} \\lvert d\\rvert^2$."),
    ("L2", "$V_{c,p}(x) = x^\\top P_{c,p} x$ with $A_p^\\top P_{c,p} + P_{c,p} A_p = -Q_{c,p}$, "
           "$Q_{c,p} > 0$, gives $\\dot V_{c,p} \\le -a_{c,p} V_{c,p} + \\gamma_{c,p} V_{o,p}(e)$."),
    ("L3", "$\\bar\\nu_p(s) = \\gamma_{c,p} s / (a_{o,p} s) = \\bar\\nu_p$ is constant, hence bounded as "
           "$s \\to 0^+$ (eq. defbarnu)."),
    ("A1", "The jump maps at switches are linear, $(x^+, e^+) = J (x, e) + E d$, hence bounded by "
           "class $\\mathcal{K}_\\infty$ functions."),
)

_SAMPLED_ASSUMPTIONS = (
    ("A2", "$\\lvert h_p(x)\\rvert = \\lvert C_p x\\rvert \\le \\lVert C_p\\rVert \\lvert x\\rvert$."),
    ("L3", "$\\bar\\nu_p = \\gamma_{c,p} / a_{o,p}$ is constant (eq. defbarnu)."),
    ("L4", "$V_{o,p}(e) = e^\\top P_{o,p} e$ for $\\dot e = (A_p - L_p C_p) e + L_p d_y$ gives "
           "$\\dot V_{o,p} \\le -a_{o,p} V_{o,p} + \\gamma_{o,p} \\lvert d_y\\rvert^2$ (eq. spdotvopbound)."),
    ("L5", "$V_{c,p}(x) = x^\\top P_{c,p} x$ for $\\dot x = (A_p - B_p K_p) x - B_p K_p (e + d_z)$ gives "
           "$\\dot V_{c,p} \\le -a_{c,p} V_{c,p} + \\gamma_{c,p} V_{o,p} + \\gamma_{c,d,p} \\lvert d_z\\rvert^2$ "
           "(eq. spdotvcpbound)."),
    ("D1", "$\\beta_{o,p}(s) = \\beta_{o,p} s$ and $\\beta_{c,p}(s) = \\beta_{c,p} s$ are linear with positive "
           "slopes."),
    ("D2", "The thresholds $\\mu_{o,p} \\sqrt{\\eta_o}$, $\\mu_{c,p} \\sqrt{\\eta_c}$ satisfy D2 for the "
           "$\\lambda$ below (quadratic form, square root restored)."),
    ("D3", "$\\rho_{o,p}$, $\\rho_{c,p}$ satisfy D3 (quadratic form, with the composition with the lower "
           "bound of $V_{o,p}$ that the proof needs)."),
)

#: where each per-mode constant comes from (its formula is :data:`certgen.bounds.cascade.PROP2_LATEX`)
_MODE_SOURCES: dict[str, str] = {
    "a_o": f"paper §3 Linear Case; {MODE_SRC}",
    "gamma_o": f"paper §3 Linear Case; {MODE_SRC}",
    "a_c": f"paper §3 Linear Case; {MODE_SRC}",
    "gamma_c": f"paper §3 Linear Case (erratum: factor $1/\\lambda_{{\\min}}(P_o)$); {MODE_SRC}",
    "gamma_c_d": f"eq. spdotvcpbound (L5); {SAMPLED_SRC}",
    "nu_bar": f"eq. defbarnu; {MODE_SRC}",
    "weight": f"Prop. 2, eq. defVp; {MODE_SRC}",
    "a_p": f"paper §3 Linear Case (any $\\nu_p > \\bar\\nu_p$); {MODE_SRC}",
    "gamma_p": f"paper §3 Linear Case; {MODE_SRC}",
}

#: per-mode constants: key, symbol, cascade formula, sampled formula, source
_MODE_CONSTANTS: tuple[tuple[str, str, str, str, str], ...] = tuple(
    (key, sym, f_c, f_s, _MODE_SOURCES[key]) for key, (sym, f_c, f_s) in PROP2_LATEX.items())


def _tt(key: str) -> str:
    """A JSON key as a math-mode typewriter symbol (for fields without a paper symbol)."""
    return "\\mathtt{" + key.replace("_", "\\_") + "}"


#: the constants a bound-searching design (min-bound) takes from its LMI instead of Prop. 2's formulas: with
#: M_p = blkdiag(P_c, W_p) the LMI's own matrix, P_o reported as W_p and weight 1 (certgen.pipeline.modes
#: min_bound_gains; docs/derivations.md §8); the other constants are Prop. 2's formulas on those matrices,
#: for information
_LMI_CONSTANTS: dict[str, tuple[str, str]] = {
    "weight": (r"1:\ W_p = P_{o,p} \text{ is the LMI's own block of } M_p = \mathrm{blkdiag}(P_{c,p}, W_p)",
               "the min-bound design (docs/derivations.md §8)"),
    "a_p": (r"\min_{\text{vertices}} \lambda_{\min}\big(-(\mathcal A_p^\top M_p + M_p \mathcal A_p),\ M_p\big)"
            r" \text{, backed off (} 10^{-6} \text{; sampled: } 10^{-2} \text{)}",
            "the min-bound design: V_p's own rate along the unforced cascade (docs/derivations.md §8)"),
    "gamma_p": (r"\text{the smallest } \gamma \text{ with } \dot V_p \le -a_p V_p + \gamma \lvert d\rvert^2"
                r" \text{ at every vertex (Schur complement)}",
                "the min-bound design (docs/derivations.md §8, \"The ISS gain cap\")"),
}


def _formulas(cert: Certificate, sampled: bool) -> tuple[FormulaRow, ...]:
    from certgen.design.objectives import OBJECTIVES

    present = {k for m in cert.modes for k, v in m.model_dump().items() if v is not None}
    lmi = bool(cert.modes) and all(m.objective in OBJECTIVES and OBJECTIVES[m.objective].searches_bound
                                   for m in cert.modes)
    rows = []
    for key, sym, f_c, f_s, src in _MODE_CONSTANTS:
        if cert.modes and key not in present:
            continue
        if lmi and key in _LMI_CONSTANTS:
            f, src = _LMI_CONSTANTS[key]
            rows.append(FormulaRow(key, Math(sym), Math(f"{sym} = {f}"), src))
            continue
        rows.append(FormulaRow(key, Math(sym), Math(f"{sym} = {(f_s or f_c) if sampled else f_c}"), src))
    return tuple(rows)


def _mode_tables(cert: Certificate) -> tuple[ModeTable, ...]:
    keys = [(k, s) for k, s, *_ in _MODE_CONSTANTS]
    known = {k for k, _ in keys}
    extra = [k for k, info in type(cert.modes[0]).model_fields.items()
             if k not in known and _is_number(info.annotation)] if cert.modes else []
    keys += [(k, _tt(k)) for k in extra]
    tables = []
    for i in range(0, len(cert.modes), MODES_PER_TABLE):
        group = cert.modes[i : i + MODES_PER_TABLE]
        rows = []
        for key, sym in keys:
            vals = tuple(directed(key, getattr(m, key)) for m in group)
            if all(v is None for v in vals):
                continue
            rows.append((Math(sym), key, vals))
        tables.append(ModeTable(tuple(m.name for m in group), tuple(rows)))
    return tuple(tables)


def _condition(cert: Certificate, sampled: bool, eps: bool) -> Math:
    if sampled:
        return Math(r"\lambda \tau_a > \zeta^* = \ln(\max\lbrace\bar\chi, 1\rbrace) / c_0")
    if cert.region is not None and cert.region.disturbance > 0:
        # the regional claim: the flow term chi^N0 gamma |d|^2 must lose against a (1 - zeta/tau_a) c* (§9)
        return Math(r"\tau_a > \frac{\ln\bar\chi / a}{1 - \bar\chi^{N_0}\gamma\bar d^2 / (a c^*)}")
    if eps:
        # Theorem 1 with psi(s) = a s: phi(s) = s^2, so its own split of phi may take any eps' > 0 and the
        # strict condition needs no second (1 + eps) factor (docs/derivations.md §3)
        return Math(r"\tau_a > \zeta^* = \ln(\bar\chi) / a")
    return Math(r"\tau_a > \ln(\bar\chi) / a")


def _hybrid(cert: Certificate, sampled: bool) -> tuple[ValueRow, ...]:
    eps = cert.epsilon is not None
    pair = "->".join(cert.chi_pair) if cert.chi_pair else ""
    if sampled:
        chi_def = ValueRow("chi_defchibar", Math(r"\chi_{\mathrm{chiSamp}}"), cert.chi_defchibar,
                           Math(r"\max_{p \ne q} \frac{\nu_q \lambda_{\max}(P_{o,q}) + \lambda_{\max}(P_{c,q})}"
                                r"{\min\lbrace \nu_p \lambda_{\min}(P_{o,p}), \lambda_{\min}(P_{c,p})\rbrace}"),
                           f"eq. chiSamp; {THM2_SRC}")
        chi_bar_f = Math(r"\bar\chi = \min\lbrace \chi_{\mathrm{exact}}, \chi_{\mathrm{chiSamp}}\rbrace")
        bound = ValueRow("tau_a_bound", Math(r"\tau_a^*"), cert.tau_a_bound, Math(r"\tau_a^* = \zeta^* / \lambda"),
                         f"Theorem 2, eq. condADTSamp; {THM2_SRC}")
        a_src = f"Prop. 2; {MODE_SRC} (reported; Theorem 2 uses $c_0$)"
    else:
        chi_def = ValueRow("chi_defchibar", Math(r"\chi_{\mathrm{defchibar}}"), cert.chi_defchibar,
                           Math(r"\max_{p \ne q} \max\left\lbrace \frac{\nu_q \lambda_{\max}(P_{o,q})}"
                                r"{\nu_p \lambda_{\min}(P_{o,p})}, \frac{\lambda_{\max}(P_{c,q})}"
                                r"{\lambda_{\min}(P_{c,p})}\right\rbrace"),
                           f"eq. defchibar (erratum: $p \\ne q$; identity jumps only); {CASCADE_SRC}")
        chi_bar_f = Math(r"\bar\chi = \max_{p \ne q} c_{pq} \min\lbrace \chi^{pq}_{\mathrm{exact}}, "
                         r"\chi^{pq}_{\mathrm{defchibar}}\rbrace,\ c_{pq} = 1 + \varepsilon \text{ if } E_{pq} \ne 0 "
                         r"\text{ else } 1" if eps
                         else r"\bar\chi = \min\lbrace \chi_{\mathrm{exact}}, \chi_{\mathrm{defchibar}}\rbrace")
        bound_f = r"\tau_a^* = \max\lbrace 0, \ln(\bar\chi) / a\rbrace \text{ (rounded up by a few ulps)}"
        src = f"{'Theorem 1, eq. condADT' if eps else 'Corollary 1'}; {CASCADE_SRC}"
        if cert.region is not None and cert.region.disturbance > 0:
            bound_f = (r"\tau_a^* = \frac{\ln(\bar\chi) / a}{1 - \bar\chi^{N_0}\gamma\bar d^2 / (a c^*)},\ "
                       r"\gamma = \max_p \gamma_p,\ \bar d = \sup\lvert d\rvert")
            src = "regional invariance; docs/derivations.md §9 (regional certificates)"
        bound = ValueRow("tau_a_bound", Math(r"\tau_a^*"), cert.tau_a_bound, Math(bound_f), src)
        a_src = f"§3 Linear Case ($\\psi(s) = a s$, eq. defPhi); {CASCADE_SRC}"
    rows = [
        ValueRow("chi_exact", Math(r"\chi_{\mathrm{exact}}"), cert.chi_exact,
                 Math(r"\max_{p \ne q} \lambda_{\max}(M_p^{-1} J^\top M_q J),\ "
                      r"M_p = \mathrm{blkdiag}(P_{c,p}, \nu_p P_{o,p})"),
                 f"eq. chiSamp (exact, quadratic case); {FILTER_SRC.replace('sampling design D1-D3', 'jumps')}"
                 if sampled else f"eq. VpJumpBound (quadratic case); {CASCADE_SRC}"),
        chi_def,
        ValueRow("chi_bar", Math(r"\bar\chi"), cert.chi_bar, chi_bar_f,
                 f"eq. VpJumpBound; {JUMP_D_SRC if eps else CASCADE_SRC}",
                 f"set by the switch {pair}" if pair else ""),
    ]
    if not sampled:
        rows.append(ValueRow("rho", Math(r"\rho"), cert.rho,
                             Math(r"(1 + 1/\varepsilon) \max_{p \ne q} \lambda_{\max}(E^\top M_q E)"),
                             f"eq. defrho; {JUMP_D_SRC}"))
        rows.append(ValueRow("epsilon", Math(r"\varepsilon"), cert.epsilon,
                             Math(r"\varepsilon \text{ from the spec (design)}"), "Theorem 1, eq. condADT"))
    rows += [
        ValueRow("a", Math("a"), cert.a, Math(r"a = \min_p a_p"), a_src,
                 f"set by the mode {cert.a_mode}" if cert.a_mode else ""),
        bound,
        ValueRow("tau_a", Math(r"\tau_a"), cert.tau_a, Math(r"\tau_a \text{ proposed in the spec (dwell)}"),
                 "eq. defADT"),
        ValueRow("N0", Math("N_0"), cert.N0, Math(r"N_0 \text{ from the spec (dwell)}"), "eq. defADT"),
    ]
    if "tau_a_periodic_lower" in type(cert).model_fields:
        rows.append(ValueRow("tau_a_periodic_lower", Math(r"\tau_{a,\mathrm{per}}"), cert.tau_a_periodic_lower,
                             Math(r"\sup\lbrace \tau : \text{a periodic signal of dwell } \tau"
                                  r" \text{ is unstable}\rbrace"),
                             "necessary condition: no smaller ADT is certifiable (unsampled loop; not in the paper)"))
    return tuple(rows)


# --- sampling -------------------------------------------------------------------------------------

_SAMPLING_SCALARS: dict[str, tuple[str, str, str]] = {
    "lambda": (r"\lambda", r"\lambda \in (0, 1) \text{ from the spec (design)}", "D2-D3, Theorem 2"),
    "c0": (r"c_0", r"c_0 = \min_p r_p / \lambda", f"eq. psiSamp; {THM2_SRC}"),
    "zeta_star": (r"\zeta^*", r"\zeta^* = \ln(\max\lbrace\bar\chi, 1\rbrace) / c_0", f"eq. condADTSamp; {THM2_SRC}"),
    "chi": (r"\bar\chi", r"\bar\chi = \min\lbrace \chi_{\mathrm{exact}}, \chi_{\mathrm{chiSamp}}\rbrace",
            f"eq. chiSamp; {THM2_SRC}"),
    "chi_chisamp": (r"\chi_{\mathrm{chiSamp}}", r"\text{eq. (chiSamp), quadratic form}", f"eq. chiSamp; {THM2_SRC}"),
    "corollary1_tau_a_bound": (r"\tau_{a,\mathrm{Cor.1}}^*", r"\ln(\max\lbrace\bar\chi, 1\rbrace) / \min_p a_p",
                               f"Corollary 1 (same loop, no sampling); {CASCADE_SRC}"),
}


_TEXT_TITLES = {"event_rule": "Event rule, as emitted", "inter_event_lower_bound": "Inter-event times"}


def _coef(v: Any) -> str:
    return tex_number(float(v), DISPLAY_DIGITS) if isinstance(v, int | float) else r"\,?\,"


def _sampling(cert: Certificate, front_figure: str | None = None) -> SamplingView | None:
    s = cert.sampling
    if s is None:
        return None
    data = s.model_dump(by_alias=True, exclude={"modes", "thresholds", "communication", "communication_note",
                                                "event_lower", "event_lower_note", "front", "default_rule"})
    rows, texts = [], []
    for key, value in data.items():
        if isinstance(value, str):
            texts.append((_TEXT_TITLES.get(key, key.replace("_", " ")), value))
        elif value is None or isinstance(value, int | float) and not isinstance(value, bool):
            sym, formula, src = _SAMPLING_SCALARS.get(key, (_tt(key),
                                                             r"\text{see the certificate JSON}", ""))
            note = ("no finite $\\zeta^*$ ($c_0 \\le 0$)" if key == "zeta_star" and (value is None or value < 0)
                    else "")
            rows.append(ValueRow(key, Math(sym), value, Math(formula), src, note))
    modes = []
    used = {"name", "beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c"}
    for m in s.modes:
        d = m.model_dump()
        g = {k: _coef(d.get(k)) for k in used - {"name"}}
        filters = (
            Math(f"\\dot\\eta_o = -{g['beta_o']}\\, \\eta_o + {g['rho_o']}\\, \\lvert y\\rvert^2 + "
                 f"{g['gamma_o']}\\, \\lvert y - y_d\\rvert^2"),
            Math(f"\\dot\\eta_c = -{g['beta_c']}\\, \\eta_c + {g['rho_c']}\\, \\lvert z\\rvert^2 / 4 + "
                 f"{g['gamma_c']}\\, \\lvert z - z_d\\rvert^2"),
        )
        events = (
            Math(f"\\text{{send }} y \\text{{ when }} \\lvert y - y_d\\rvert \\ge {g['mu_o']} \\sqrt{{\\eta_o}}"),
            Math(f"\\text{{send }} u \\text{{ when }} \\lvert z - z_d\\rvert \\ge {g['mu_c']} \\sqrt{{\\eta_c}}"),
        )
        others = tuple((k, v) for k, v in d.items() if k not in used and (v is None or isinstance(v, int | float)))
        modes.append(SamplingModeView(m.name, filters, events, others))
    from certgen.report.rule import event_design_text

    design = event_design_text(s, cert.tau_a_bound)
    if design:
        texts.append(("Event thresholds and communication", design))
    if s.periodic is not None:
        from certgen.report.rule import periodic_text

        texts.append(("Periodic baseline", periodic_text(s.periodic)))
    from certgen.certificate import rule_requested
    from certgen.report.rule import fixed_rate_text

    requested = rule_requested(s.rules, s.rules_note)
    texts.append(("Requested sampling rule" if requested else "Recommended rule for a fixed-rate loop",
                  fixed_rate_text(s.rules, s.rules_note,
                                  s.periodic.h_star if s.periodic else None)))
    source = Prose(f"D1 ($\\beta$), D2 ($\\mu$), D3 ($\\rho$), $\\gamma$ the ISS gains of L4-L5; {FILTER_SRC}")
    return SamplingView(tuple(rows), tuple(modes), tuple(texts), source, _front(s, front_figure))


def _front(s: Sampling, figure: str | None) -> FrontView | None:
    """The front's table: per bound factor the certificate's bound (or, for one mode, its rate), theta and what its
    event rule sent, in seconds and as fractions of h*."""
    f = s.front
    if f is None:
        return None
    one_mode = len(s.modes) == 1
    hs = f.h_star

    def t(v: float | None, digits: int = 4) -> str:
        return "-" if v is None else f"{v:.{digits}g}"

    def frac(v: float | None) -> str:
        return "-" if v is None or not hs else f"{v / hs:.3g}"

    rows = []
    for p in f.points:
        c = p.communication
        label = f"{p.factor:g}" + (" (threshold_floor d1-d3)" if p.factor == 1 else "")
        rows.append((label, fmt_down(p.rate, 4) if one_mode and p.rate is not None else t(p.rate) if one_mode
                     else fmt_up(p.tau_a_bound) if p.tau_a_bound is not None else "-",
                     fmt_down(p.theta, 3) if p.theta is not None else t(None),
                     f"{t(c.output_mean if c else None)} / {t(c.input_mean if c else None)}",
                     f"{frac(c.output_mean if c else None)} / {frac(c.input_mean if c else None)}",
                     f"{t(c.output_min if c else None, 3)} / {t(c.input_min if c else None, 3)}",
                     p.verdict + (" (declared region only)" if p.regional else "")
                     + (f": {p.note}" if p.note else "")))
    header = ("F", "certified decay rate [1/s]" if one_mode else "certified tau_a bound [s]", "theta",
              "mean inter-event output / input [s]", "as a fraction of h*", "minimum output / input [s]", "verdict")
    guaranteed = [f"periodic sampling of both channels at h = {pp.h!r} s ({frac(pp.h)} h*): "
                  + (f"decay rate {fmt_down(pp.decay_rate, 4)}" if one_mode else f"tau_a > {fmt_up(pp.tau_a_bound)} s")
                  for pp in (s.periodic.certified if s.periodic else [])]
    guaranteed += [f"the {'requested' if r.requested else 'recommended'} {r.kind.replace('_', '-')} rule, "
                   f"h = {r.h!r} s: "
                   + (f"decay rate {fmt_down(r.decay_rate, 4)}" if one_mode else f"tau_a > {fmt_up(r.tau_a_bound)} s")
                   + (f", mean output / input {frac(r.communication.output_mean)} / "
                      f"{frac(r.communication.input_mean)} h*" if r.communication else "") for r in s.rules[:1]]
    lines = (f"h* = {t(hs)} s ({f.h_star_from})." if hs else f"h* not known ({f.h_star_from}).",
             ("With a guaranteed minimum inter-event time (h), beside it: " + "; ".join(guaranteed) + "."
              if guaranteed else "No sampler with a guaranteed minimum inter-event time is in this certificate "
              "(periodic samplers are certified for linear modes, and they and the fixed-rate rule search come "
              "with the comparisons)."),
             f.note + (". The event rule's minima are simulated, not guaranteed." if f.points else "."))
    return FrontView(header, tuple(rows) if f.points else (), lines, figure if f.points else None)


# --- checks and the full-precision dump -----------------------------------------------------------


def _witness(c: Check) -> str:
    if not c.witness:
        return ""
    return ", ".join(f"{k} = {v!r}" for k, v in c.witness.items())


def _is_number(annotation: Any) -> bool:
    if annotation in (float, int):
        return True
    if isinstance(annotation, UnionType) or typing.get_origin(annotation) is typing.Union:
        args = set(typing.get_args(annotation)) - {NoneType}
        return bool(args) and args <= {float, int}
    return False


def _scalars(model: BaseModel, where: str) -> list[FullRow]:
    out = []
    for name, info in type(model).model_fields.items():
        if _is_number(info.annotation):
            v = getattr(model, name)
            out.append(FullRow(info.alias or name, where, None if v is None else float(v)))
    return out


def full_rows(cert: Certificate) -> tuple[FullRow, ...]:
    """Every scalar number of the certificate outside the checks, found from the field types (so new
    fields appear without a template change). Scopes: ``global``, a mode, ``p->q``, ``bounds[i]``,
    ``sampling``, ``sampling:<mode>``."""
    rows = _scalars(cert, "global")
    for m in cert.modes:
        rows += _scalars(m, m.name)
    for pc in cert.pairs:
        rows += _scalars(pc, f"{pc.source}->{pc.target}")
    for i, b in enumerate(getattr(cert, "bounds", None) or []):
        rows += _scalars(b, f"bounds[{i}]")
    if cert.sampling is not None:
        rows += _scalars(cert.sampling, "sampling")
        for sm in cert.sampling.modes:
            rows += _scalars(sm, f"sampling:{sm.name}")
    if cert.region is not None:
        rows += _scalars(cert.region, "region")
    return tuple(rows)


# --- the whole view -------------------------------------------------------------------------------


def _grid_rate(cert: Certificate) -> str:
    """Footer line: grid-check throughput of this run (timing, hence not in the JSON)."""
    rates = [c.rate for c in cert.checks if c.method == "grid" and c.rate]
    if not rates:
        return ""
    engines = sorted({c.detail.rsplit("engine ", 1)[-1].split(",")[0] for c in cert.checks
                      if c.method == "grid" and "engine " in c.detail})
    total = sum(c.points for c in cert.checks if c.method == "grid")
    return (f"Grid checks: {total} points in {len(rates)} checks, engine {', '.join(engines)}, "
            f"median {sorted(rates)[len(rates) // 2]:.3g} points/s (this run; not part of the certificate).")


def _region_facts(cert: Certificate) -> tuple[str, ...]:
    r = cert.region
    if r is None:
        return ()
    from certgen.model.region import Region

    box = Region({k: (v[0], v[1]) for k, v in r.box.items()}).describe()
    sampled = cert.sampling is not None
    facts = [f"declared box: {box}",
             # the invariant level in full (the set must lie in the box, and solutions stay below it: no rounding is
             # safe both ways); the initial level and the disturbance limit, upper ends of what is claimed, rounded down
             f"invariant level c* = {r.level!r} (set by mode {r.limiting_mode}); every state with "
             + ("V + eta_o + eta_c" if sampled else "V") + " at most c* lies in the box"
             + (" (sampling errors on the flow set included)" if sampled else "")
             + " (exact containment proofs in the checks)",
             f"initial states: level below {fmt_down(r.initial_level, 6)} = c* / max(chi, 1)^N0"]
    if not sampled:
        facts.append(f"disturbance allowed: sup |d| <= {r.disturbance!r}")
    if r.disturbance_limit is not None:
        facts.append(f"this design tolerates sup |d| < {fmt_down(r.disturbance_limit, 6)} (for large enough tau_a)")
    return tuple(facts)


def _dwell_rows(d: DwellBrackets) -> tuple[BoundRow, ...]:
    """The dwell-time bracket beside the ADT bounds: the certified MDT and the destabilising signals found."""
    if d.common:
        return (BoundRow("mdt, adt (every N0)", f"every switching signal: {d.mdt_method}, so the bracket is "
                         "closed at 0 (no destabilising signal exists)", 0.0, "passed",
                         "rate and jump gain verified by eigenvalues (floating point)"),)
    rows = [BoundRow("mdt", f"minimum dwell time, Geromel & Colaneri with exact matrix exponentials "
                     f"({d.mdt_method}; every dwell >= T; with N0 = 1 the same claim as ADT)", d.mdt,
                     "passed" if d.mdt is not None else "error", "P verified by eigenvalues (floating point)"),
            BoundRow("adt (every N0)", f"average dwell time of the unforced cascade, Hespanha & Morse ln(mu)/a with "
                     f"quadratic forms on lifts ({d.adt_method}; GUES, hence ISS for linear modes)", d.adt,
                     "passed" if d.adt is not None else "error", "rate and jump gain verified by eigenvalues "
                     "(floating point)")]
    extra = [("lower bound (ADT)", w) for w in d.adt_lower_n0 if d.adt_lower is None or w.n0 != d.adt_lower.n0]
    for label, w in (("lower bound (MDT)", d.mdt_lower), ("lower bound (ADT)", d.adt_lower), *extra):
        if w is not None:
            sig = ", ".join(f"{m} {t:.4g}" for m, t in zip(w.modes, w.dwells, strict=True))
            rows.append(BoundRow(label, f"unstable periodic signal (N0 = {w.n0:g}): dwells {sig}", w.bound,
                                 "passed", f"a lower bound: the monodromy has spectral radius {w.rho:.9g} > 1",
                                 lower=True))
    return tuple(rows)


def build_view(cert: Certificate, simulation: SimulationView | None = None, model: Model | None = None,
               spec: Spec | None = None, front_figure: str | None = None) -> ReportView:
    """The view model of ``cert``.

    Parameters
    ----------
    cert:
        A certificate from :func:`certgen.pipeline.analyze`.
    simulation:
        The embedded simulation, if any.
    front_figure:
        The front's figure beside the report, without its extension (``write_reports`` draws it), if any.
    model, spec:
        The analysis' own Model and spec, for the system matrices; without them the spec file
        ``cert.spec.path`` is read back (and must still have the certificate's sha256).

    Returns
    -------
    ReportView
        Frozen data; the templates format it and compute nothing.
    """
    from certgen.numeric import SAFETY

    sampled = cert.sampling is not None or cert.kind == "sampled-output-feedback"
    eps = cert.epsilon is not None
    tau_ok = None
    if cert.tau_a is not None:
        tau_ok = cert.tau_a_bound is not None and cert.tau_a > cert.tau_a_bound
    certified_names = {m.name for m in cert.modes}
    system = _system(cert, model, spec)
    missing = tuple(m.name for m in system.modes if m.name not in certified_names)
    lyap = tuple(
        LyapunovView(m.name, matrix_view("P_{o,p}", m.P_o), matrix_view("P_{c,p}", m.P_c),
                     Math(cert.V[m.name]) if m.name in cert.V else None, m.objective, m.solver)
        for m in cert.modes)
    pair = tuple(cert.chi_pair) if cert.chi_pair else None
    pairs = tuple(PairRow(f"{p.source}->{p.target}", p.chi_exact, p.chi_defchibar, p.rho,
                          pair == (p.source, p.target)) for p in cert.pairs)
    checks = tuple(CheckRow(c.name, c.mode or "all", c.method, c.status, c.worst_margin, c.points, _witness(c),
                            c.detail) for c in cert.checks)
    counts = tuple((s, sum(c.status == s for c in cert.checks)) for s in ("proved", "passed", "failed"))
    bounds = tuple(BoundRow(str(getattr(b, "objective", "")), str(getattr(b, "construction", "")),
                            getattr(b, "tau_a_bound", None), str(getattr(b, "status", "")),
                            str(getattr(b, "detail", ""))) for b in getattr(cert, "bounds", None) or [])
    if cert.dwell is not None:
        bounds += _dwell_rows(cert.dwell)
    if cert.constant_parameters is not None:
        for label, w in (("lower bound (MDT, family)", cert.constant_parameters.mdt_lower),
                         ("lower bound (ADT, family)", cert.constant_parameters.adt_lower)):
            if w is not None:
                sig = ", ".join(f"{m} {t:.4g}" for m, t in zip(w.modes, w.dwells, strict=True))
                at = ", ".join(f"{k} = {v:g}" for k, v in w.at.items())
                bounds += (BoundRow(label, f"unstable periodic signal at {at} (N0 = {w.n0:g}): dwells {sig}", w.bound,
                                    "passed", f"a lower bound for every claim over the box: the monodromy has "
                                    f"spectral radius {w.rho:.9g} > 1", lower=True),)
    assumptions = _SAMPLED_ASSUMPTIONS if sampled else _CASCADE_ASSUMPTIONS
    return ReportView(
        name=cert.spec.name, kind=cert.kind, verdict=cert.verdict, certified=cert.verdict == "certified",
        reasons=tuple(cert.reasons), tau_a_bound=cert.tau_a_bound, tau_a=cert.tau_a, tau_a_certified=tau_ok,
        guarantee=cert.guarantee, flags=tuple(cert.flags), skipped=tuple(cert.skipped),
        bound_note=COMMON_BOUND_NOTE if cert.dwell is not None and cert.dwell.common and cert.tau_a_bound else "",
        default_rule=_default_rule(cert),
        parameters=("ROBUST over the box " + cert.shown_box() + "; nominal " if cert.parameter_box else "")
        + cert.shown_parameters(),
        theorem=cert.theorem, condition=_condition(cert, sampled, eps), system=system,
        assumptions=tuple(Assumption(label, Prose(text)) for label, text in assumptions),
        formulas=_formulas(cert, sampled), mode_tables=_mode_tables(cert), missing_modes=missing,
        hybrid=_hybrid(cert, sampled), pairs=pairs, bounds=bounds,
        objective=str(getattr(cert, "objective", "") or ""), regional=bool(getattr(cert, "regional", False)),
        region_statement=cert.region.statement if cert.region is not None else None,
        region_facts=_region_facts(cert),
        chi_pair="->".join(pair) if pair else None,
        a_mode=cert.a_mode, lyapunov=lyap, W=Math(cert.W) if cert.W else None, sampling=_sampling(cert, front_figure),
        checks=checks, check_counts=counts, full=full_rows(cert), solver=tuple(sorted(cert.solver.items())),
        spec_path=cert.spec.path, spec_sha256=cert.spec.sha256, certgen_version=cert.certgen_version,
        safety=SAFETY, simulation=simulation, grid_rate=_grid_rate(cert))
