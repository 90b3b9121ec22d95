"""Whole runs for the commands: analyze one spec, or analyze and simulate it, with every outcome classified
onto an exit code by :func:`certgen.errors.classify` (the one mapping). Nothing here prints."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from certgen.certificate import Certificate
from certgen.errors import ExitCode, SpecError, classify
from certgen.pipeline.api import Analysis, family_member, run_analysis
from certgen.pipeline.options import RuleRequest
from certgen.report.view import SimulationView
from certgen.simulate.engine import SimOptions, SimResult, simulate
from certgen.simulate.output import ProgressBar, summary_text, write_outputs


@dataclass(frozen=True)
class RunResult:
    """The outcome of analysing one spec.

    Attributes
    ----------
    code:
        The exit code (0, 1, 2, 3).
    cert:
        The certificate (codes 0 and 1), else None.
    message:
        One line for codes 2 and 3 (``spec error: FILE:LINE: PATH: ...``), empty otherwise.
    file, line, path:
        Where a spec error is (``path`` is the YAML path, ``""`` for the whole document).
    analysis:
        The spec, Model and certificate of the run (codes 0 and 1), for the reports and the simulation.
    cached:
        The verdict line of the re-verification when the certificate came from the result cache, else "" (kept when
        ``analysis`` is dropped, as ``validate``'s workers do).
    cache_rejected:
        The result cache held an entry for the analysis that did not re-verify (it was computed again).
    """

    code: ExitCode
    cert: Certificate | None
    message: str
    file: str | None = None
    line: int | None = None
    path: str | None = None
    analysis: Analysis | None = None
    cached: str = ""
    cache_rejected: bool = False


def run_spec(spec: Path, objective: str | None, points: int, tau_a: float | None,
             compare: bool = True, rule: RuleRequest | None = None, parallel: bool = False,
             full: bool = False, front: bool = False, cache: bool = False) -> RunResult:
    """Analyze one spec and classify the outcome; never raises (except with ``CERTGEN_DEBUG`` set).
    ``compare`` computes the side-by-side bounds and the periodic lower bound too (they never change the
    certificate's own bound or verdict); ``rule`` is certified instead of the recommended rule's search;
    ``parallel`` searches the recommended rule beside the comparisons (``Options.parallel``); ``full`` adds the
    comparisons that only price a sampled design (``Options.full``); ``front`` adds the event rule's front
    (:func:`certgen.pipeline.front.with_front`; a sampled spec only, else exit 2); ``cache`` may take the certificate
    from the result cache (``Options.cache``)."""
    from certgen.pipeline.options import Options
    from certgen.spec.load import load_spec

    try:
        loaded = load_spec(spec)
        if front:
            from certgen.spec.schema import SampledSpec

            if not isinstance(loaded.spec, SampledSpec):
                return RunResult(ExitCode.SPEC, None, f"bad option: --front is the event rule's front: it needs a "
                                 f"sampled-output-feedback spec, and {spec} is a {loaded.spec.kind}", str(spec))
            if loaded.family is not None:
                return RunResult(ExitCode.SPEC, None, f"bad option: --front: {spec} declares a parameter box, and the "
                                 "event rule's front is not computed over one (it is drawn against h*, which rests on "
                                 "e^{A h}); drop the ranges to compute it at the spec's values", str(spec))
        analysis = run_analysis(loaded, Options(objective=objective, points=points, tau_a=tau_a, compare=compare,
                                                full=full, rule=rule, parallel=parallel, cache=cache))
        if front:
            from certgen.pipeline.front import with_front

            analysis = with_front(analysis, parallel=parallel)
    except Exception as exc:  # noqa: BLE001 - classify maps every exception (DESIGN.md)
        code, msg = classify(exc, str(spec))
        if isinstance(exc, SpecError):
            return RunResult(code, None, msg, exc.file or str(spec), exc.line, exc.path)
        return RunResult(code, None, msg, str(spec))
    cert = analysis.certificate
    return RunResult(ExitCode.OK if cert.verdict == "certified" else ExitCode.NOT_CERTIFIED, cert, "", str(spec),
                     analysis=analysis, cached=analysis.cached, cache_rejected=analysis.cache_rejected)


def _precheck(opt: SimOptions, switch_list: Path | None) -> None:
    for name, v in (("--tau-a", opt.tau_a), ("--t-final", opt.t_final)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise SpecError(name, f"must be a positive number; got {v!r}")
    if opt.n0 is not None and not (math.isfinite(opt.n0) and opt.n0 >= 1):
        raise SpecError("--n0", f"must be >= 1; got {opt.n0!r}")
    if opt.switching not in ("periodic", "random", "list"):
        raise SpecError("--switching", f"expected periodic, random or list; got {opt.switching!r}")
    if opt.switching == "list" and switch_list is None and opt.switch_log is None:
        raise SpecError("--switch-list", "--switching list needs --switch-list FILE (CSV time,mode)")
    if opt.eta0 is not None and not all(math.isfinite(v) and v > 0 for v in opt.eta0):
        raise SpecError("--eta0", f"must be positive; got {opt.eta0[0]!r}")


def run_simulate(spec: Path, options: SimOptions, out: Path | None, switch_list: Path | None,
                 points: int = 2000, objective: str | None = None,
                 at: dict[str, float] | None = None, cache: bool = False) -> tuple[ExitCode, str, str]:
    """``certgen simulate``: analyze, simulate, write outputs; returns (exit code, stdout text, stderr text).

    ``at``: for a spec over a parameter box, the member to simulate (ranged parameters inside their ranges; the
    others keep the spec's values), with the certificate of the whole box. ``cache``: the certificate may come from
    the result cache (``Options.cache``; the stderr text then says so).

    Exit codes: 0 ran, 2 bad input (spec, options, switching log, ``at``), 3 numerical failure or internal error.
    """
    import dataclasses

    from certgen.simulate.switching import read_switch_csv

    try:  # obviously bad options fail before the (slower) analysis
        _precheck(options, switch_list)
    except SpecError as exc:
        return ExitCode.SPEC, "", f"bad input: {exc.render()}"
    # the side-by-side comparisons never change the certificate the simulation runs on
    res = run_spec(spec, objective, points, None, compare=False, cache=cache)
    if res.analysis is None:
        return res.code, "", res.message
    from certgen.pipeline.result_cache import note as cache_note

    note = cache_note(res.cached, res.cache_rejected)
    loaded, model = res.analysis.loaded, res.analysis.model
    values: dict[str, float] | None = None
    try:
        if at:
            loaded, model, values = family_member(loaded, at)
        if switch_list is not None:
            options = dataclasses.replace(options, switch_log=read_switch_csv(switch_list))
        with ProgressBar() as bar:
            sim = simulate(loaded, res.analysis.certificate, options, bar, model)
        if values is not None:
            sim.stats["parameters"] = values
    except Exception as exc:  # noqa: BLE001 - classify maps every exception (DESIGN.md)
        code, msg = classify(exc, str(spec), "bad input")
        return code, "", msg
    text = summary_text(sim)
    if out is not None:
        try:
            text += "\n" + "\n".join(f"wrote {p}" for p in write_outputs(sim, out))
        except OSError as exc:
            return ExitCode.FAILURE, text, f"cannot write the simulation outputs to {out}: {exc}"
    return ExitCode.OK, text, note


def embed_simulation(analysis: Analysis, out: Path) -> tuple[SimulationView | None, str]:
    """Simulate for ``analyze --simulate`` with the defaults of ``certgen simulate`` (one default for both):
    outputs in ``out/simulation``, a view for the reports.

    Returns (SimulationView or None, a message); a failed simulation does not fail the analysis, the
    message says why."""
    from certgen.errors import CertgenError

    cert = analysis.certificate
    if cert.tau_a_bound is None:
        return None, "simulation skipped: the certificate has no ADT bound"
    try:
        res = simulate(analysis.loaded, cert, SimOptions(), model=analysis.model)
        files = write_outputs(res, out / "simulation")
    except CertgenError as exc:
        return None, f"simulation failed: {exc}"
    captions = {
        "sampling_errors.png": "Sampling errors against their thresholds (top: |y - y_d| and mu_o sqrt(eta_o); "
                               "middle: |z - z_d| and mu_c sqrt(eta_c)) and the switching signal (bottom).",
        "states.png": "States along the hybrid solution.",
        "lyapunov_W.png": "W along the hybrid time, switching jumps marked.",
    }
    figs = tuple((f"simulation/{p.name}", captions.get(p.name, p.name)) for p in files if p.suffix == ".png")
    lines = tuple(summary_text(res).splitlines())
    return SimulationView(figs, lines), f"simulated: {len(files)} files in {out / 'simulation'}"


def simulate_path(path: str | Path, options: SimOptions | None = None, points: int = 2000,
                  progress: Callable[[float, float], None] | None = None) -> tuple[SimResult, Certificate]:
    """Load, analyze (``points`` per grid check) and simulate one spec."""
    from certgen.pipeline.options import Options
    from certgen.spec.load import load_spec

    analysis = run_analysis(load_spec(path), Options(points=points))
    return simulate(analysis.loaded, analysis.certificate, options, progress, analysis.model), analysis.certificate
