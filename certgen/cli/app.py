"""The command line: a thin typer layer over :mod:`certgen.pipeline.cascade`.

Exit codes (DESIGN.md): 0 certified, 1 not certified, 2 bad input (spec errors only), 3 numerical or
internal failure. Heavy modules (sympy, cvxpy, casadi) are imported inside the commands, so
``certgen --help`` stays fast.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from certgen.errors import ExitCode

if TYPE_CHECKING:
    from certgen.certificate import Certificate
    from certgen.pipeline.options import RuleRequest

# plain click help (no rich panels): flags show no "<bool>" value and the text wraps cleanly in 80-column CI logs
app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Certify cascade switched systems and design event-triggered sampling (Zhang & Tanwani 2019).")



def _err(msg: str) -> None:
    typer.echo(msg, err=True)


def _stdout_gone() -> None:
    """The reader closed the pipe (``certgen analyze X | head -1``): drop the rest of the output and keep the
    analysis' own exit code (click would otherwise exit 1, the not-certified code)."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _say(text: str) -> None:
    try:
        typer.echo(text)
    except BrokenPipeError:
        _stdout_gone()


def _version(value: bool) -> None:
    if value:
        from certgen import __version__

        typer.echo(f"certgen {__version__}")
        raise typer.Exit(ExitCode.OK)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """certgen: ISS Lyapunov certificates and ADT bounds for switched cascades."""


NO_CACHE_HELP = ("Compute the certificate even when the result cache holds the one of this spec file under these "
                 "options (a hit is re-verified without a solver before it is used; CERTGEN_CACHE=0 turns the cache "
                 "off).")


def _cache(no_cache: bool) -> bool:
    """Whether this command uses the result cache, decided once here (``CERTGEN_CACHE`` as this process sees it), so
    that the analyses it sends to worker processes, local or remote, follow it."""
    if no_cache:
        return False
    from certgen.pipeline.result_cache import allowed

    try:
        return allowed()
    except OSError:  # an installed file certgen cannot read to fingerprint: no cache, not an error
        return False


def _say_cached(verdict: str, rejected: bool = False) -> None:
    """One line on stderr when the certificate came from the result cache, or when a stored entry was rejected and
    the certificate computed again (stdout is the same either way)."""
    from certgen.pipeline.result_cache import note

    line = note(verdict, rejected)
    if line:
        _err(line)


def run_one(spec: Path, objective: str | None, points: int, tau_a: float | None,
            compare: bool = True) -> tuple[int, Certificate | None, str]:
    """Analyze one spec; returns (exit code, certificate or None, message). Never raises.

    The classification lives in :func:`certgen.pipeline.run.run_spec`, which also returns where a spec
    error is (file, line, YAML path) for CI annotations.
    """
    from certgen.pipeline.run import run_spec

    res = run_spec(spec, objective, points, tau_a, compare)
    return res.code, res.cert, res.message


@contextlib.contextmanager
def _progress(name: str) -> Iterator[None]:
    """A rich status line on stderr naming the stage and the elapsed time, when stderr is a terminal; nothing
    otherwise (CI logs and pipes see exactly the summary)."""
    if not sys.stderr.isatty():
        yield
        return
    import time

    from rich.console import Console

    from certgen.pipeline.progress import reporting

    t0 = time.perf_counter()
    with Console(stderr=True).status(f"{name}: reading the spec") as status:

        def report(what: str) -> None:
            status.update(f"{name}: {what} ({time.perf_counter() - t0:.0f} s)")

        with reporting(report):
            yield


def _rule_request(kind: str | None, period: float | None, sigma: float) -> RuleRequest | None:
    """The ``--rule`` options checked (exit 2 with the option's name when they do not fit together)."""
    from certgen.pipeline.options import RULE_KINDS, RuleRequest

    if kind is None:
        if period is not None or sigma != 0.0:
            _err("bad option: --period and --sigma describe a rule given with --rule KIND")
            raise typer.Exit(ExitCode.SPEC)
        return None
    k = kind.replace("-", "_")
    if k not in RULE_KINDS:
        _err(f"bad option: --rule takes periodic, petc or time-regularised; got {kind!r}")
        raise typer.Exit(ExitCode.SPEC)
    if period is None or not (math.isfinite(period) and period > 0):
        _err(f"bad option: --rule {kind} needs --period, a positive number of seconds; "
             + ("--period is missing" if period is None else f"got {period!r}"))
        raise typer.Exit(ExitCode.SPEC)
    if not (math.isfinite(sigma) and sigma >= 0) or (k == "periodic" and sigma != 0):
        _err(f"bad option: --sigma must be a number >= 0 (and 0 for a periodic rule); got {sigma!r}")
        raise typer.Exit(ExitCode.SPEC)
    return RuleRequest(k, period, sigma)  # type: ignore[arg-type]


@app.command()
def analyze(
    spec: Annotated[Path, typer.Argument(metavar="SPEC", help="The spec YAML file.")],
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Directory for the reports.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="Comma-separated: json, md, tex, code (the trigger and "
                                     "rule sources of a sampled loop).")] = "json,md,tex,code",
    objective: Annotated[str | None, typer.Option(help="lyapunov | max-decay | min-bound.")] = None,
    points: Annotated[int, typer.Option(min=100, max=10_000_000, help="Sampled points per grid check.")] = 20_000,
    tau_a: Annotated[float | None, typer.Option("--tau-a", help="Override dwell.tau_a: is it certified?")] = None,
    simulate: Annotated[bool, typer.Option("--simulate", help="Also simulate the certified loop and embed "
                                           "the plots and statistics in the reports (needs -o).")] = False,
    compare: Annotated[bool, typer.Option("--compare/--no-compare", help="Also compute the bounds under the "
                                          "other objectives and constructions, the brackets and lower bounds, the "
                                          "event rule's scenario and minimum dwell time, the certified periodic "
                                          "samplers and the recommended fixed-rate rule with its sources (they never "
                                          "change the verdict or the certificate's own bound).")] = True,
    full: Annotated[bool, typer.Option("--full", help="Also compute the comparisons that only price a sampled "
                                       "design: the direct full quadratic forms on (x, e) and the design with no "
                                       "threshold floor (a bound search each); for a cascade, the dwell-time "
                                       "brackets' longer search for destabilising signals (cycles of four "
                                       "switches, ADT witnesses at N0 = 2, 3, 4). The summary says what was left "
                                       "out.")] = False,
    front: Annotated[bool, typer.Option("--front", help="Also compute the event rule's front (sampled specs): "
                                        "one certificate per bound factor (1 to 6) against what its rule sends "
                                        "in the standard scenario; a table in the reports and, with -o, a figure.")
                     ] = False,
    rule: Annotated[str | None, typer.Option("--rule", metavar="KIND", help="Certify this sampling rule "
                                             "instead of searching the recommended one: periodic, petc or "
                                             "time-regularised (sampled loops; needs --period).")] = None,
    period: Annotated[float | None, typer.Option("--period", metavar="SECONDS", help="The rule's tick period "
                                                 "(periodic, petc) or waiting time (time-regularised).")] = None,
    sigma: Annotated[float, typer.Option("--sigma", help="The rule's relative threshold on both channels "
                                         "(petc, time-regularised; 0 sends whenever allowed).")] = 0.0,
    no_cache: Annotated[bool, typer.Option("--no-cache", help=NO_CACHE_HELP)] = False,
) -> None:
    """Run the whole pipeline on SPEC: certificate summary on the terminal, reports in --out."""
    request = _rule_request(rule, period, sigma)
    if full and not compare:
        _err("bad option: --full adds comparisons, so it cannot go with --no-compare")
        raise typer.Exit(ExitCode.SPEC)
    formats = [f.strip() for f in fmt.split(",") if f.strip()]
    bad = [f for f in formats if f not in ("json", "md", "tex", "code")]
    from certgen.design.objectives import NAMES

    if bad:
        _err(f"bad option: --format takes json, md, tex, code (comma-separated); got {', '.join(bad)}")
        raise typer.Exit(ExitCode.SPEC)
    if objective is not None and objective not in NAMES:
        _err(f"bad option: --objective takes {', '.join(NAMES)}; got {objective!r}")
        raise typer.Exit(ExitCode.SPEC)
    if simulate and out is None:
        _err("bad option: --simulate needs -o DIR (the plots are files next to the reports)")
        raise typer.Exit(ExitCode.SPEC)
    from certgen.pipeline.run import run_spec

    with _progress(spec.name):
        res = run_spec(spec, objective, points, tau_a, compare, request, parallel=True, full=full, front=front,
                       cache=_cache(no_cache))
    if res.analysis is None:
        _err(res.message)
        raise typer.Exit(res.code)
    _say_cached(res.analysis.cached, res.analysis.cache_rejected)
    cert = res.analysis.certificate
    from certgen.report.summary import print_summary

    try:
        print_summary(cert)
    except BrokenPipeError:
        _stdout_gone()
    if out is not None:
        try:
            from certgen.report import write_reports

            sim_view = None
            if simulate:
                from certgen.pipeline.run import embed_simulation

                sim_view, sim_msg = embed_simulation(res.analysis, out)
                _say(sim_msg)
            for path in write_reports(cert, out, formats, sim_view, res.analysis.model, res.analysis.loaded.spec):
                _say(f"wrote {path}")
        except OSError as exc:
            _err(f"cannot write reports to {out}: {exc}")
            raise typer.Exit(ExitCode.FAILURE) from None
    raise typer.Exit(res.code)


def _collect(paths: list[Path]) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            files += sorted(q for q in p.rglob("*") if q.suffix in (".yaml", ".yml") and q.is_file())
        else:
            files.append(p)
    return files


@app.command()
def validate(
    paths: Annotated[list[Path], typer.Argument(metavar="PATHS",
                                                help="Spec files or folders (searched for *.yaml, *.yml).")],
    junit: Annotated[Path | None, typer.Option(help="Write JUnit XML, one test case per spec.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="text | github (workflow annotations).")] = "text",
    points: Annotated[int, typer.Option(min=100, max=10_000_000, help="Sampled points per grid check.")] = 5_000,
    baseline: Annotated[Path | None, typer.Option(
        help="Folder of stored certificates <stem>.json (from analyze --format json); a bound that "
             "grew or a lost 'certified' verdict is a regression (exit 1).")] = None,
    tolerance: Annotated[float, typer.Option(min=0.0, help="Relative growth of tau_a_bound allowed "
                                                           "against --baseline.")] = 1e-6,
    jobs: Annotated[int | None, typer.Option("--jobs", min=1, help="Worker processes (default: the CPUs this "
                                             "process may use); the output is the same for any number.")] = None,
    compare: Annotated[bool, typer.Option("--compare/--no-compare", help="Also compute the side-by-side bounds "
                                          "(slower; the verdict and bound do not depend on them).")] = False,
    update_baseline: Annotated[bool, typer.Option("--update-baseline", help="After comparing, store each new "
                                                  "certificate in --baseline DIR (atomically).")] = False,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="Run the analyses on Dask: 'local' (a "
                                                  "LocalCluster of --jobs workers) or tcp://HOST:PORT; needs "
                                                  "certgen[dask]. Same output.")] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help=NO_CACHE_HELP)] = False,
) -> None:
    """Analyze many specs for CI: one line each; exit with the worst outcome (2 over 3 over 1 over 0)."""
    from certgen.cli.validate import default_jobs, run_validate

    raise typer.Exit(run_validate(_collect(paths), junit, fmt, points, baseline, tolerance, compare,
                                  jobs if jobs is not None else default_jobs(), update_baseline, scheduler,
                                  cache=_cache(no_cache)))


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(metavar="SPEC", help="A spec with a parameters block.")],
    param: Annotated[list[str] | None, typer.Option("--param", help="name=lo:hi:n (n values, ends included) or "
                                                    "name=v1,v2,...; repeat for a grid (default: the declared "
                                                    "ranges, 11 values each, for one or two parameters).")] = None,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Directory for the table, the figure and the "
                                             "point cache (default: <stem>_sweep).")] = None,
    points: Annotated[int, typer.Option(min=100, max=10_000_000, help="Sampled points per grid check.")] = 2000,
    compare: Annotated[bool, typer.Option("--compare/--no-compare", help="Also compute the side-by-side bounds "
                                          "at every point (slower).")] = False,
    jobs: Annotated[int | None, typer.Option("--jobs", min=1, help="Worker processes (default: the CPUs this "
                                             "process may use); the table is the same for any number.")] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="Run the points on Dask: 'local' (a "
                                                  "LocalCluster of --jobs workers) or tcp://HOST:PORT; needs "
                                                  "certgen[dask]. Same table as the process pool.")] = None,
) -> None:
    """Analyze SPEC at every point of a parameter grid: a table (CSV; Parquet with pyarrow) and a figure. Each
    point's certificate holds at its own values only. Exit: the worst point (2 over 3 over 1 over 0)."""
    from certgen.cli.sweep import run_sweep_command
    from certgen.cli.validate import default_jobs

    raise typer.Exit(run_sweep_command(spec, param or [], out, points, compare,
                                       jobs if jobs is not None else default_jobs(), scheduler))


@app.command()
def schema(
    certificate: Annotated[bool, typer.Option("--certificate", help="The certificate JSON schema instead.")] = False,
) -> None:
    """Print the JSON Schema of the spec format (or of the certificate JSON)."""
    import json

    if certificate:
        from certgen.certificate import certificate_json_schema

        typer.echo(json.dumps(certificate_json_schema(), indent=2, sort_keys=True))
    else:
        from certgen.spec.schema import spec_json_schema

        typer.echo(json.dumps(spec_json_schema(), indent=2, sort_keys=True))


@app.command()
def simulate(
    spec: Annotated[Path, typer.Argument(metavar="SPEC", help="The spec YAML file.")],
    tau_a: Annotated[float | None, typer.Option("--tau-a", help="ADT (default: 1.01 x the bound).")] = None,
    t_final: Annotated[float | None, typer.Option("--t-final", help="Horizon (default: just over 3 tau_a, "
                                                                      "doubled until |state| <= 1e-2 |state(0)|, "
                                                                      "at most 16 times).")] = None,
    switching: Annotated[str, typer.Option(help="periodic | random | list.")] = "periodic",
    n0: Annotated[float | None, typer.Option("--n0", help="Chatter bound N0 (default: dwell.N0).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the random switching signal.")] = 0,
    switch_list: Annotated[Path | None, typer.Option("--switch-list", help="CSV time,mode (--switching list).")] = None,
    eta0: Annotated[float | None, typer.Option("--eta0", help="Initial eta_o = eta_c > 0 (default: the "
                                                              "certificate's eta0_o, eta0_c; 1 in certgen's "
                                                              "designs).")] = None,
    max_events: Annotated[int, typer.Option("--max-events", min=1, help="Zeno guard: total events.")] = 100_000,
    period: Annotated[float | None, typer.Option(help="Baseline: sample both channels every PERIOD instead.")] = None,
    points: Annotated[int, typer.Option(min=100, max=10_000_000, help="Sampled points per grid check.")] = 2000,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Directory for trajectory, stats, plots.")] = None,
    x0: Annotated[str | None, typer.Option("--x0", help="Initial plant state, comma-separated (default: ones).")]
    = None,
    z0: Annotated[str | None, typer.Option("--z0", help="Initial observer state (cascade: e(0)), comma-separated.")]
    = None,
    disturbance: Annotated[float, typer.Option(help="Cascade: amplitude A of d_i(t) = A sin((i + 1) t).")] = 0.0,
    objective: Annotated[str | None, typer.Option(help="lyapunov | max-decay | min-bound (default: the spec's).")]
    = None,
    at: Annotated[list[str] | None, typer.Option("--at", metavar="NAME=VALUE", help="A family: simulate the member "
                                                 "at this value of a ranged parameter, inside its range (repeatable; "
                                                 "default: the spec's values), with the certificate of the box.")]
    = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help=NO_CACHE_HELP)] = False,
) -> None:
    """Simulate the hybrid closed loop of SPEC: events, ADT switching, W along the solution, plots."""
    from certgen.pipeline.run import run_simulate
    from certgen.simulate.engine import SimOptions

    try:
        x0v, z0v = _vector(x0, "--x0"), _vector(z0, "--z0")
    except ValueError as exc:
        _err(f"bad input: {exc}")
        raise typer.Exit(ExitCode.SPEC) from None
    opts = SimOptions(tau_a=tau_a, t_final=t_final, switching=switching, n0=n0, seed=seed, max_events=max_events,
                      eta0=(eta0, eta0) if eta0 is not None else None, period=period,
                      sampling="event" if period is None else "periodic", x0=x0v, z0=z0v, disturbance=disturbance)
    from certgen.design.objectives import NAMES

    if objective is not None and objective not in NAMES:
        _err(f"bad input: --objective: expected one of {', '.join(NAMES)}, got {objective!r}")
        raise typer.Exit(ExitCode.SPEC)
    try:
        members = dict(_assignment(item, "--at") for item in at or ())
    except ValueError as exc:
        _err(f"bad input: {exc}")
        raise typer.Exit(ExitCode.SPEC) from None
    code, text, msg = run_simulate(spec, opts, out, switch_list, points, objective, members or None,
                                   cache=_cache(no_cache))
    if text:
        typer.echo(text)
    if msg:
        _err(msg)
    raise typer.Exit(code)


def _assignment(text: str, option: str) -> tuple[str, float]:
    """``NAME=VALUE`` as (name, number); ValueError naming ``option`` otherwise."""
    name, eq, value = text.partition("=")
    try:
        if eq and name.strip():
            return name.strip(), float(value)
    except ValueError:
        pass
    raise ValueError(f"{option}: expected NAME=VALUE, got {text!r}")


def _vector(text: str | None, option: str) -> tuple[float, ...] | None:
    """A comma-separated list of finite numbers (the lengths are checked against the spec later)."""
    if text is None:
        return None
    import math

    try:
        vals = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{option}: expected finite numbers, got {text!r}")
    return vals


@app.command("verify")
def verify_cmd(
    cert: Annotated[Path, typer.Argument(metavar="CERT", help="The certificate JSON (from analyze --format json).")],
    spec: Annotated[Path, typer.Argument(metavar="SPEC", help="The spec YAML file the certificate was made for.")],
) -> None:
    """Re-check every claim of a stored certificate against SPEC without solving anything (exit 0 verified,
    1 a claim fails, 2 bad input or a certificate of another spec, 3 internal)."""
    from certgen.check.verify import run_verify

    code, text, msg = run_verify(cert, spec)
    if text:
        typer.echo(text)
    if msg:
        _err(msg)
    raise typer.Exit(code)


@app.command("check-switching")
def check_switching(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="CSV with header time,mode: one row per switch.")],
    tau_a: Annotated[float, typer.Option("--tau-a", help="The average dwell-time to check.")],
    n0: Annotated[float, typer.Option("--n0", help="The chatter bound N0 (>= 1).")] = 1.0,
) -> None:
    """Check a switching log against the ADT definition N(t, s) <= N0 + (t - s)/tau_a (exit 1 if violated)."""
    from certgen.simulate.switching import run_check_switching

    code, text = run_check_switching(log, tau_a, n0)
    (typer.echo if code < 2 else _err)(text)
    raise typer.Exit(code)


def main() -> None:
    """Console entry point."""
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover
        sys.exit(130)
