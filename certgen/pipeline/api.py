"""The library API: ``analyze(path)`` runs every stage and returns a Certificate.

spec -> model -> design -> bounds -> checks -> Certificate. The spec is read once and the Model built once per
analysis (:func:`run_analysis`); every later stage, the reports and the simulation take them from the
:class:`Analysis`. The CLI and the tests call this module; nothing here prints.
"""

from __future__ import annotations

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
    from certgen.bounds.family_pdl import AffineFamily
    from certgen.simulate.engine import SimResult


@dataclass(frozen=True)
class Analysis:
    """One analysis: the loaded spec, the Model built from it, and the certificate."""

    loaded: LoadedSpec
    model: Model
    certificate: Certificate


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

    def simulate(self, **options: Any) -> SimResult:
        """Simulate the certified hybrid closed loop (``certgen simulate``; keyword arguments are the fields
        of :class:`certgen.simulate.engine.SimOptions`, e.g. ``t_final=20.0``, ``x0=(1.0, 0.0)``).

        Returns
        -------
        certgen.simulate.engine.SimResult
            Samples (``col("x1")``), events, the switching signal and the W checks along the solution.
        """
        from certgen.simulate.engine import SimOptions, simulate

        a = self._need()
        return simulate(a.loaded, a.certificate, SimOptions(**options), model=a.model)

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


def run_analysis(loaded: LoadedSpec, options: Options) -> Analysis:
    """Build the Model of ``loaded`` once and certify it; spec errors found past loading get the file and line.

    Raises SpecError (exit 2) or NumericalError (exit 3); a system that cannot be certified is a
    certificate with verdict ``not-certified``.
    """
    from certgen.spec.schema import CascadeSpec

    try:
        if not loaded.fixed_point:
            from certgen.spec.parameters import refuse_range

            refuse_range(loaded.yaml.data)
        model = build_model(loaded.spec, loaded.family)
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
            cert = cert.model_copy(update={"parameters": {n: float(p.value)
                                                          for n, p in loaded.spec.parameters.items()}})
        if loaded.family is not None:
            cert = _robust(cert, loaded, model)
            if options.compare:
                cert = _with_pdl(cert, loaded)
        return Analysis(loaded, model, cert)
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None


def _robust(cert: Certificate, loaded: LoadedSpec, model: Model) -> Certificate:
    """Label a certificate over a parameter box (what it claims, how the box was covered) and, when it failed,
    the sampled parameter point where a mode is least stable (docs/derivations.md §11)."""
    import numpy as np

    fam = loaded.family
    assert fam is not None
    box = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in fam.box.items())
    how = "; ".join(f"{p}: {m}" for p, m in fam.methods.items())
    upd: dict[str, Any] = {
        "parameter_box": {n: [lo, hi] for n, (lo, hi) in fam.box.items()},
        "theorem": f"{cert.theorem}; ROBUST over the parameter box {box} (the LMIs at the vertices of an enclosing "
                   f"polytope: {how}; docs/derivations.md §11)",
    }
    if cert.verdict == "certified" and cert.guarantee:
        upd["guarantee"] = (f"for every parameter value in the box {box}, constant or varying in time: "
                            + cert.guarantee)
    elif cert.verdict != "certified":
        worst: tuple[float, str, dict[str, float]] = (-np.inf, "", {})
        for mode in model.modes:
            for pt, (A, B, F, _) in zip(fam.sample_points, mode.samples or (), strict=False):
                Acal = np.block([[A, B], [np.zeros((F.shape[0], A.shape[0])), F]])
                ab = float(np.max(np.linalg.eigvals(Acal).real))
                if ab > worst[0]:
                    worst = (ab, mode.name, pt)
        if worst[1]:
            at = ", ".join(f"{n} = {v:.6g}" for n, v in worst[2].items())
            upd["reasons"] = [*cert.reasons, f"over the box: the least stable sampled parameter point is {at} (mode "
                              f"'{worst[1]}', largest eigenvalue real part {worst[0]:.4g}"
                              + ("; the family contains an unstable system)" if worst[0] >= 0 else
                                 "; every sampled point is stable, so no common V_p was found for the whole box: "
                                 "try a smaller box, or certgen sweep for the values)")]
    return cert.model_copy(update=upd)


def affine_family(loaded: LoadedSpec) -> AffineFamily | str:
    """The unforced stacked cascade (x, e) of a family as A_p(theta) = A_p0 + sum_i theta_i A_pi with its jump
    maps (certgen.bounds.family_pdl), or why it is not of that form; on x alone when e never acts on x (B = 0
    and block-diagonal jumps). The matrices come from the spec validated
    at the box's lower corner and one step along each axis; affinity is then checked at every vertex (a
    multi-affine map equal to an affine one at the vertices is that affine map, so this is exact up to rounding).
    """
    import itertools

    import numpy as np

    from certgen.bounds import dwell
    from certgen.bounds.family_pdl import AffineFamily
    from certgen.spec.load import spec_at

    fam = loaded.family
    assert fam is not None
    if any("interval" in how for how in fam.methods.values()):
        return "an entry is not multi-affine in the parameters (enclosed by intervals)"
    names = tuple(sorted(fam.box))
    box = tuple(fam.box[n] for n in names)
    nominal = {n: float(p.value) for n, p in (loaded.spec.parameters or {}).items()}

    def stack(theta: tuple[float, ...]) -> tuple[list[Any], dict[tuple[int, int], Any]] | None:
        at = build_model(spec_at(loaded, {**nominal, **dict(zip(names, theta, strict=True))}).spec)
        st = dwell.cascade_stack(at)
        if st is None:
            return None
        n = at.modes[0].A.shape[0]
        if all(not np.any(m.B) for m in at.modes) and all(not np.any(J[n:, :n]) and not np.any(J[:n, n:])
                                                          for J in st[1].values()):
            # e never acts on x (plain modes: certgen's added stage, whose rate follows the matrices' norms and
            # so is not affine in the parameters): the family on x alone
            return [A[:n, :n] for A in st[0]], {k: J[:n, :n] for k, J in st[1].items()}
        return st[0], st[1]

    lo = tuple(b[0] for b in box)
    base = stack(lo)
    if base is None:
        return "one mode or a nonlinear mode (no switched linear family)"
    As_lo, Js = base
    Ai: list[list[Any]] = [[] for _ in As_lo]
    for i, (a, b) in enumerate(box):
        step = stack(tuple(b if j == i else v for j, v in enumerate(lo)))
        assert step is not None
        for p, (A1, A0) in enumerate(zip(step[0], As_lo, strict=True)):
            Ai[p].append((A1 - A0) / (b - a))
    A0s = tuple(A - sum((t * D for t, D in zip(lo, Ai[p], strict=True)), np.zeros_like(A))
                for p, A in enumerate(As_lo))
    out = AffineFamily(names, box, A0s, tuple(tuple(r) for r in Ai), dwell._as_systems(As_lo, Js)[1])
    for corner in itertools.product(*box):
        got = stack(corner)
        assert got is not None
        for p, A in enumerate(got[0]):
            if not np.allclose(A, out.A(p, corner), rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(A).max()))):
                return "a matrix is not affine in the parameters (a product of ranged parameters)"
    return out


def _with_pdl(cert: Certificate, loaded: LoadedSpec) -> Certificate:
    """The comparison bound with a parameter-dependent V_p(theta) (constant parameters), in ``bounds``."""
    from certgen.bounds.family_pdl import pdl_bound
    from certgen.certificate import BoundEntry

    what = ("robust over the box with a parameter-dependent V_p(theta) = v'(P_p0 + sum_i theta_i P_pi)v on the "
            "unforced (x, e), or on x when e does not act on x, for CONSTANT parameters only (multi-convexity; "
            "docs/derivations.md §11)")
    fam = affine_family(loaded)
    if isinstance(fam, str):
        entry = BoundEntry(objective="min-bound", construction=what, tau_a_bound=None, status="error",
                           detail=f"not computed: {fam}")
    else:
        res = pdl_bound(fam)
        entry = (BoundEntry(objective="min-bound", construction=what, tau_a_bound=None, status="error",
                            detail="no (a, chi) pair verified") if res is None else
                 BoundEntry(objective="min-bound", construction=what, tau_a_bound=res.tau_a_bound,
                            status="passed",
                            detail=(f"a = {res.a:.6g}, chi = {res.chi:.6g}, verified in floating point at the "
                                    f"{2 ** len(fam.names)} vertices with curvature slack {res.curvature_slack:.2g}; "
                                    "the certificate's common V_p also covers parameters varying in time; "
                                    f"{res.solves} SDP solves")))
    return cert.model_copy(update={"bounds": [*cert.bounds, entry]})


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
