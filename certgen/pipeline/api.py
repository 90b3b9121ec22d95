"""The library API: ``analyze(path)`` runs every stage and returns a Certificate.

spec -> model -> design -> bounds -> checks -> Certificate. The spec is read once and the Model built once per
analysis (:func:`run_analysis`); every later stage, the reports and the simulation take them from the
:class:`Analysis`. The CLI and the tests call this module; nothing here prints.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import PrivateAttr

from certgen.certificate import Certificate
from certgen.errors import SpecError
from certgen.model.core import Model, build_model
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec, load_spec

if TYPE_CHECKING:
    from certgen.simulate.engine import SimResult


@dataclass(frozen=True)
class Analysis:
    """One analysis: the loaded spec, the Model built from it, and the certificate."""

    loaded: LoadedSpec
    model: Model
    certificate: Certificate
    #: "" when the certificate was computed in this run; else it came from the result cache, and this is the verdict
    #: line of its re-verification (:mod:`certgen.pipeline.result_cache`)
    cached: str = ""
    #: the result cache held an entry for this analysis that did not re-verify: it was computed again and replaced
    cache_rejected: bool = False


class Result(Certificate):
    """The certificate returned by :func:`certgen.analyze`, which also remembers its analysis.

    It is a :class:`certgen.certificate.Certificate` (same fields, same ``to_json()`` bytes); on top of it,
    :meth:`simulate` runs the certified closed loop and :meth:`report` renders a report; notebooks show an HTML
    card of the certificate (``_repr_html_``), and front ends without HTML the Markdown report
    (``_repr_markdown_``).
    """

    _analysis: Analysis | None = PrivateAttr(default=None)

    @classmethod
    def of(cls, analysis: Analysis) -> Result:
        """The certificate of ``analysis`` with the analysis attached."""
        out = cls.model_construct(**{k: getattr(analysis.certificate, k)
                                     for k in Certificate.model_fields})
        out._analysis = analysis
        return out

    def _need(self) -> Analysis:
        if self._analysis is None:
            raise ValueError("this certificate was not produced by certgen.analyze in this process (a Result "
                             "read back from JSON has no model to simulate)")
        return self._analysis

    def simulate(self, at: Mapping[str, float] | None = None, **options: Any) -> SimResult:
        """Simulate the certified hybrid closed loop (``certgen simulate``; keyword arguments are the fields
        of :class:`certgen.simulate.engine.SimOptions`, e.g. ``t_final=20.0``, ``x0=(1.0, 0.0)``).

        ``at``: for a family, the member to simulate (``{"b": 1.2}``, ranged parameters inside their ranges;
        ``certgen simulate --at``), with the certificate of the whole box; default the spec's values.

        Returns
        -------
        certgen.simulate.engine.SimResult
            Samples (``col("x1")``), events, the switching signal and the W checks along the solution.
        """
        from certgen.simulate.engine import SimOptions, simulate

        a = self._need()
        if not at:
            return simulate(a.loaded, a.certificate, SimOptions(**options), model=a.model)
        loaded, model, values = family_member(a.loaded, at)
        res = simulate(loaded, a.certificate, SimOptions(**options), model=model)
        res.stats["parameters"] = values
        return res

    def report(self, fmt: str = "md") -> str:
        """The report as text: ``md`` (Markdown) or ``tex`` (LaTeX), as ``certgen analyze --format`` writes it."""
        from certgen.report.render import render

        a = self._need()
        return render(a.certificate, fmt, model=a.model, spec=a.loaded.spec)

    def _repr_markdown_(self) -> str:
        return self.report("md") if self._analysis is not None else f"certgen certificate: **{self.verdict}**"

    def _repr_html_(self) -> str:
        """The notebook card (:func:`certgen.report.html.card`): verdict, guarantee, bounds, rule, flags, checks.
        Notebooks prefer it to the Markdown report, which :meth:`report` gives in full."""
        from certgen.report.html import card

        return card(self)


def family_member(loaded: LoadedSpec, at: Mapping[str, float]) -> tuple[LoadedSpec, Model, dict[str, float]]:
    """The member of ``loaded``'s family at ``at`` (the spec at those values, ranges dropped), its model and the
    values of every parameter; SpecError (exit 2) for a spec without a box, a parameter without a range, or a value
    outside its range, where the box's certificate says nothing."""
    from certgen.spec.load import spec_at

    fam = loaded.family
    if fam is None:
        raise SpecError("--at", "the spec declares no parameter box; --at picks a member of a family", loaded.file)
    for name, v in at.items():
        if name not in fam.box:
            raise SpecError("--at", f"{name!r} is not a ranged parameter of the spec; ranged: {', '.join(fam.box)}",
                            loaded.file)
        lo, hi = fam.box[name]
        if not (math.isfinite(v) and lo <= v <= hi):
            raise SpecError("--at", f"{name} = {v!r} lies outside its range [{lo:g}, {hi:g}]: the certificate covers "
                            "the box only", loaded.file)
    values = {n: float(p.value) for n, p in (loaded.spec.parameters or {}).items()} | dict(at)
    member = spec_at(loaded, values)
    return member, build_model(member.spec), values


def run_analysis(loaded: LoadedSpec, options: Options) -> Analysis:
    """Build the Model of ``loaded`` once and certify it; spec errors found past loading get the file and line. With
    ``options.cache`` the certificate may come from the result cache, re-verified first
    (:mod:`certgen.pipeline.result_cache`), and a computed one is stored there.

    Raises SpecError (exit 2) or NumericalError (exit 3); a system that cannot be certified is a
    certificate with verdict ``not-certified``.
    """
    from certgen.pipeline import result_cache

    try:
        model = build_model(loaded.spec, loaded.family)
        key = result_cache.cache_key(loaded, options) if result_cache.enabled(options) else None
        rejected = False
        if key is not None:
            hit, rejected = _from_cache(key, loaded, model)
            if hit is not None:
                return Analysis(loaded, model, hit[0], cached=hit[1])
        cert = _certify(loaded, model, options)
        if key is not None and cert.verdict == "certified":
            # a refusal is not stored: verify re-checks certified claims, and a refusal's claims fail by definition
            result_cache.store(key, cert)
        return Analysis(loaded, model, cert, cache_rejected=rejected)
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None


def _from_cache(key: str, loaded: LoadedSpec, model: Model) -> tuple[tuple[Certificate, str] | None, bool]:
    """(the cached certificate of ``key`` with its re-verification's verdict line, or None; whether an entry was there
    and was rejected): an entry that does not parse, or that :func:`certgen.pipeline.result_cache.reverify` does not
    accept, is dropped."""
    from certgen.pipeline import result_cache

    cert, existed = result_cache.load(key)
    if cert is None:
        return None, existed
    verdict = result_cache.reverify(cert, loaded, model)
    if verdict is None:
        result_cache.drop(key)
        return None, True
    result_cache.touch(key)
    return (cert, verdict), False


def _certify(loaded: LoadedSpec, model: Model, options: Options) -> Certificate:
    """Every stage of one analysis on ``model`` (the body of :func:`run_analysis`)."""
    from certgen.spec.schema import CascadeSpec

    if isinstance(loaded.spec, CascadeSpec):
        from certgen.pipeline.cascade import analyze_cascade

        if options.rule is not None:
            raise SpecError("--rule", "a sampling rule applies to sampled-output-feedback specs; this spec "
                            "is a cascade")

        cert = analyze_cascade(loaded, model, options)
    else:
        from certgen.pipeline.sampled import analyze_sampled

        cert = analyze_sampled(loaded, model, options)
    if loaded.spec.parameters:
        units = {n: p.unit for n, p in loaded.spec.parameters.items() if p.unit}
        cert = cert.model_copy(update={"parameters": {n: float(p.value) for n, p in loaded.spec.parameters.items()},
                                       "parameter_units": units or None})
    if loaded.family is not None:
        cert = _robust(cert, loaded, model)
        if isinstance(loaded.spec, CascadeSpec):
            # the constant-parameter claim is one on the unforced cascade: for a sampled loop that is the loop
            # without sampling, not the event-triggered one the certificate is about
            cert = _with_pdl(cert, loaded, options.compare)
    from certgen.pipeline.options import skipped

    # the longer destabilising-signal search only exists where a bracket searched signals at all
    searched = cert.dwell is not None and not cert.dwell.common
    return cert.model_copy(update={"skipped": skipped(options, not isinstance(loaded.spec, CascadeSpec),
                                                      searched, model.sampled_family)})


#: what a sampled loop's claim over a box assumes of its observer (the spec writes it with the plant's own A and B)
OBSERVER_COPIES = (", with the observer running the plant's model at the same parameter value (scheduled on it, or "
                   "calibrated to the unit; an observer with fixed nominal matrices is a different loop, not covered)")


def _robust(cert: Certificate, loaded: LoadedSpec, model: Model) -> Certificate:
    """Label a certificate over a parameter box (what it claims, how the box was covered) and, when it failed,
    the sampled parameter point where a mode is least stable (docs/derivations.md §11)."""
    import numpy as np

    fam = loaded.family
    assert fam is not None
    cert = cert.model_copy(update={"parameter_box": {n: [lo, hi] for n, (lo, hi) in fam.box.items()}})
    box = cert.shown_box()
    how = "; ".join(f"{p}: {m}" for p, m in fam.methods.items())
    at = cert.shown_parameters("g")
    simulated = (f"; its simulated figures (standard scenarios, the event rule's own-loop lower bound) are those of "
                 f"the member at the spec's values, {at}" if cert.kind != "cascade" and cert.sampling is not None
                 and (cert.sampling.communication is not None or cert.sampling.rules) else "")
    upd: dict[str, Any] = {
        "theorem": f"{cert.theorem}; ROBUST over the parameter box {box} (the LMIs at the vertices of an enclosing "
                   f"polytope: {how}; docs/derivations.md §11){simulated}",
    }
    if cert.verdict == "certified" and cert.guarantee:
        upd["guarantee"] = (f"for every parameter value in the box {box}, constant or varying in time"
                            + (OBSERVER_COPIES if cert.kind != "cascade" else "") + ": " + cert.guarantee)
    elif cert.verdict != "certified":
        corners, n_corners = _corners(loaded, fam)
        points = [(pt, "a corner of the box", m.name, m.A, m.B, m.F) for pt, member in corners for m in member.modes]
        points += [(pt, "a sampled point", m.name, *m.samples[k][:3]) for k, pt in enumerate(fam.sample_points)
                   for m in model.modes if m.samples is not None and k < len(m.samples)]

        def abscissa(A: Any, B: Any, F: Any) -> float:
            Acal = np.block([[A, B], [np.zeros((F.shape[0], A.shape[0])), F]])
            return float(np.max(np.linalg.eigvals(Acal).real))

        if points:
            # the first point of largest abscissa, corners before sampled points
            ab, (pt, kind, name, *_) = max(((abscissa(*p[3:]), p) for p in points), key=lambda s: s[0])
            at = ", ".join(cert.shown_parameter(n, f"{n} = {v:.6g}") for n, v in pt.items())
            of = (f"the box's {n_corners} corners" if len(corners) == n_corners else
                  f"{len(corners)} of the box's {n_corners} corners")
            upd["reasons"] = [*cert.reasons, f"over the box: the least stable parameter point of {of} and "
                              f"{len(fam.sample_points)} sampled points is {at} "
                              f"({kind}; mode '{name}', largest eigenvalue real part {ab:.4g}"
                              + ("; the family contains an unstable system)" if ab >= 0 else
                                 "; every point evaluated is stable, so no common V_p was found for the whole box: "
                                 "try a smaller box, or certgen sweep for the values)")]
    return cert.model_copy(update=upd)


#: at most this many corners of a box are evaluated for a refusal's least stable point (2^6; their models are built)
CORNERS_EVALUATED = 64


def _corners(loaded: LoadedSpec, fam: Any) -> tuple[list[tuple[dict[str, float], Model]], int]:
    """The members at the box's corners, for a refusal's least stable point (the vertex matrices of an enclosure
    do not say which values they come from, and an interval-enclosed entry's vertices are not members at all), and
    the number of corners. Beyond CORNERS_EVALUATED corners a seeded subset spread over the box is taken; a corner
    where the spec does not validate or build is left out (the message then says how many were evaluated)."""
    import numpy as np

    from certgen.errors import CertgenError

    names = list(fam.box)
    total = 2 ** len(names)
    picks = (range(total) if total <= CORNERS_EVALUATED else
             sorted(int(i) for i in np.random.default_rng(0).choice(total, CORNERS_EVALUATED, replace=False)))
    out = []
    for idx in picks:
        # bit j of the index picks parameter j's upper end
        pt = {n: float(fam.box[n][(idx >> j) & 1]) for j, n in enumerate(names)}
        try:
            out.append((pt, family_member(loaded, pt)[1]))
        except CertgenError:
            continue
    return out, total


def _with_pdl(cert: Certificate, loaded: LoadedSpec, compare: bool) -> Certificate:
    """With the comparisons: the family's claim for constant parameters (``constant_parameters``, a clause in
    ``guarantee``) and its entry in ``bounds``; without them, ``cert`` unchanged."""
    if not compare:
        # like the dwell-time brackets, a claim beside the certificate's, with the comparisons (its search costs
        # about 50 SDP solves, and validate and sweep analyse without them)
        return cert
    if cert.dwell is not None and cert.dwell.common:
        # one Lyapunov function for every mode and every vertex of the box already covers every switching signal
        # and every parameter trajectory: a dwell bound for constant parameters, and signals that would
        # destabilise one, have nothing left to say
        return cert
    from certgen.bounds.family_pdl import affine_family, pdl_bound
    from certgen.certificate import BoundEntry, ConstantParameterClaim
    from certgen.numeric import fmt_up

    what = ("robust over the box with a parameter-dependent V_p(theta) = v'(P_p0 + sum_i theta_i P_pi)v on the "
            "unforced (x, e), or on x when e does not act on x, for CONSTANT parameters only (multi-convexity; "
            "docs/derivations.md §11)")
    fam = affine_family(loaded)
    res = None if isinstance(fam, str) else pdl_bound(fam)
    entry = (BoundEntry(objective="min-bound", construction=what, tau_a_bound=None, status="error",
                        detail=f"not computed: {fam}") if isinstance(fam, str) else
             BoundEntry(objective="min-bound", construction=what, tau_a_bound=None, status="error",
                        detail="no (a, chi) pair verified") if res is None else
             BoundEntry(objective="min-bound", construction=what, tau_a_bound=res.tau_a_bound, status="passed",
                        detail=(f"a = {res.a:.6g}, chi = {res.chi:.6g}, verified in floating point at the "
                                f"{2 ** len(res.Pi[0])} vertices; the certificate's common V_p also covers "
                                f"parameters varying in time; {res.solves} SDP solves")))
    upd: dict[str, Any] = {"bounds": [*cert.bounds, entry]}
    if res is not None and not isinstance(fam, str):
        mdt_w, adt_w = family_witnesses(fam, [m.name for m in loaded.spec.modes], float(loaded.spec.dwell.N0))
        upd["constant_parameters"] = ConstantParameterClaim(
            mdt_lower=mdt_w, adt_lower=adt_w,
            states=fam.states, parameters=list(fam.names),
            box={k: list(v) for k, v in zip(fam.names, fam.box, strict=True)}, tau_a_bound=res.tau_a_bound,
            a=res.a, chi=res.chi, P0=[P.tolist() for P in res.P0],
            P={k: [row[i].tolist() for row in res.Pi] for i, k in enumerate(fam.names)},
            curvature_charge=res.curvature_slack)
        box = ", ".join(cert.shown_parameter(k, f"{k} in [{lo:g}, {hi:g}]")
                        for k, (lo, hi) in zip(fam.names, fam.box, strict=True))
        upd["guarantee"] = ((cert.guarantee + "; and " if cert.guarantee else "")
                            + f"for constant parameters ({box}), with a V_p that depends on them, every switching "
                            f"signal with average dwell time tau_a > {fmt_up(res.tau_a_bound)} (for every N0) makes "
                            f"the unforced system on {fam.states} GUES (docs/derivations.md §11)")
    return cert.model_copy(update=upd)


def family_witnesses(fam: Any, names: list[str], n0: float) -> tuple[Any, Any]:
    """The lower ends of a family's bracket (docs/families.md): destabilising periodic signals at the box's corners
    and centre (constant parameters; certgen.bounds.dwell.mdt_lower_bound and adt_lower_bound, two-dwell cycles
    as in a cascade's bracket), the one with the largest bound per notion, with its parameter value."""
    import numpy as np

    from certgen.certificate import FamilyWitness
    from certgen.pipeline.cascade import DEFAULT_SEARCH

    points = [*fam.corners(), tuple(0.5 * (lo + hi) for lo, hi in fam.box)]
    best: list[Any] = [None, None]
    with np.errstate(all="ignore"):
        for theta in points:
            As = [fam.A(p, theta) for p in range(len(fam.A0))]
            for k, w in enumerate((DEFAULT_SEARCH.mdt(As, dict(fam.J)),
                                   DEFAULT_SEARCH.adt(As, dict(fam.J), max(n0, 2.0)))):
                if w is not None and math.isfinite(w.bound) and (best[k] is None or w.bound > best[k].bound):
                    best[k] = FamilyWitness(bound=w.bound, n0=w.n0, modes=[names[i] for i in w.modes],
                                            dwells=list(w.dwells), rho=w.rho,
                                            at={n: float(v) for n, v in zip(fam.names, theta, strict=True)})
    return best[0], best[1]


def analyze(path: str | Path, options: Options | None = None) -> Certificate:
    """Load ``path`` and certify it. Raises SpecError (exit 2) or NumericalError (exit 3)."""
    return run_analysis(load_spec(path), options or Options()).certificate


def analyze_loaded(loaded: LoadedSpec, options: Options) -> Certificate:
    """Certify a loaded spec (see :func:`run_analysis`)."""
    return run_analysis(loaded, options).certificate


def analyze_source(source: Any, options: Options | None = None) -> Analysis:
    """Analyze a spec given as a path, as Python data (the YAML document as a dict, numpy arrays allowed), as
    a :class:`certgen.spec.schema.Spec`, or as python-control state-space models without inputs (one, or a
    sequence: the modes of a plain switched linear system, :func:`certgen.spec.build.switched_linear`)."""
    from certgen.spec.build import is_state_space, switched_linear
    from certgen.spec.load import load_data
    from certgen.spec.schema import CascadeSpec, SampledSpec

    if is_state_space(source):
        source = switched_linear([source])
    elif isinstance(source, list | tuple) and source and all(is_state_space(s) for s in source):
        source = switched_linear(source)
    elif not isinstance(source, str | Path | Mapping | CascadeSpec | SampledSpec):
        raise TypeError(f"expected a spec path, a dict, a certgen Spec or state-space models, got "
                        f"{type(source).__name__} (a plant with inputs: certgen.sampled_loop(plants, K, L))")
    loaded = load_spec(source) if isinstance(source, str | Path) else load_data(source)
    return run_analysis(loaded, options or Options())
