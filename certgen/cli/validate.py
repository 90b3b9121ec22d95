"""``certgen validate``: many specs, one line each, JUnit XML, GitHub annotations and baselines for CI.

:func:`run_spec` is the one place that maps a run onto an exit code (DESIGN.md): 0 certified,
1 not certified, 2 spec error (only :class:`~certgen.errors.SpecError`), 3 numerical failure or any
other exception ("internal error"). It never raises, so one bad spec cannot hide the others.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from certgen.errors import ExitCode
from certgen.numeric import fmt_up
from certgen.pipeline.executor import SchedulerError, map_ordered
from certgen.pipeline.run import RunResult, run_spec

if TYPE_CHECKING:
    from certgen.certificate import Certificate


# XML 1.0 forbids most control characters, and lone surrogates (from undecodable file names)
# cannot be encoded; a report must still be written, so they are replaced.
_XML_BAD = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


# --- baselines ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BaselineVerdict:
    """Comparison of a new certificate with the stored one (``code`` 0 = no regression)."""

    code: ExitCode
    message: str


def compare_baseline(cert: Certificate, baseline: Path, tolerance: float) -> BaselineVerdict:
    """Compare ``cert`` with ``baseline/<stem>.json`` (as written by ``analyze --format json``; ``<stem>`` is
    :func:`certgen.report.report_stem` of the spec name). A baseline stored by an earlier certgen under the
    spec name itself (``cascade-two-mode.json``) is read when no ``<stem>.json`` exists, and the message says so;
    ``--update-baseline`` writes ``<stem>.json``.

    A regression (code 1) is a ``tau_a_bound`` that grew by more than ``tolerance`` relative to the
    stored one (a bound that disappeared counts as grown), or a stored ``certified`` verdict that is now
    ``not-certified``. An unreadable or malformed baseline is bad input (code 2). No stored file is
    not a regression (code 0, with a note).
    """
    stored_path = baseline_path(baseline, cert.spec.name)
    legacy = baseline / f"{cert.spec.name}.json"
    if not stored_path.is_file() and legacy.is_file():
        stored_path = legacy
    if not stored_path.is_file():
        return BaselineVerdict(ExitCode.OK, f"no baseline {stored_path}")
    try:
        stored = json.loads(stored_path.read_text(encoding="utf-8"))
        old = stored["tau_a_bound"]
        old_verdict = stored["verdict"]
        if old is not None and (isinstance(old, bool) or not isinstance(old, (int, float))
                                or not math.isfinite(old)):
            raise ValueError(f"tau_a_bound is {old!r}")
        if old_verdict not in ("certified", "not-certified"):
            raise ValueError(f"verdict is {old_verdict!r}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return BaselineVerdict(ExitCode.SPEC, f"bad baseline {stored_path}: {type(exc).__name__}: {exc}")
    new = cert.tau_a_bound
    problems = []
    if old_verdict == "certified" and cert.verdict != "certified":
        problems.append("was certified, now not-certified")
    if old_verdict == "certified" and not stored.get("regional", False) and cert.regional:
        # a global certificate that shrank to a region has lost most of what it claimed
        problems.append("was a global certificate, now only regional")
    if old is not None and new is None:
        problems.append(f"tau_a_bound was {old!r}, now there is none")
    elif old is not None and new is not None and new - old > tolerance * abs(old):
        rel = (new - old) / abs(old) if old else math.inf
        problems.append(f"tau_a_bound grew from {old!r} to {new!r} (relative {rel:.3g} > tolerance {tolerance:g})")
    old_name = (f" (the earlier file name; --update-baseline writes "
                f"{baseline_path(baseline, cert.spec.name).name})" if stored_path == legacy != baseline_path(
                    baseline, cert.spec.name) else "")
    if problems:
        return BaselineVerdict(ExitCode.NOT_CERTIFIED, f"regression against {stored_path}{old_name}: "
                               + "; ".join(problems))
    return BaselineVerdict(ExitCode.OK, f"baseline {stored_path}{old_name}: tau_a_bound {old!r} -> {new!r}")


def baseline_path(baseline: Path, name: str) -> Path:
    """Where the baseline of spec ``name`` is stored: the JSON file name ``analyze`` writes."""
    from certgen.report import report_stem

    return baseline / f"{report_stem(name)}.json"


# --- output ---------------------------------------------------------------------------------------


def _one_line(text: str) -> str:
    return text.replace("\r", " ").replace("\n", " ")


def _gh_data(text: str) -> str:
    """Escape a workflow-command message (so a spec cannot inject commands via newlines)."""
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _gh_prop(text: str) -> str:
    return _gh_data(text).replace(":", "%3A").replace(",", "%2C")


def github_annotation(file: str, line: int | None, message: str) -> str:
    """``::error file=F,line=N::message``, escaped as GitHub's workflow commands require."""
    where = f"file={_gh_prop(file)}"
    if line is not None:
        where += f",line={line}"
    return f"::error {where}::{_gh_data(message)}"


def _xml(text: str) -> str:
    return _XML_BAD.sub("\ufffd", text)


def _printable(text: str) -> str:
    # lone surrogates (undecodable file names) would make the terminal write fail
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def default_jobs() -> int:
    """The CPUs this process may use (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _cost_guess(file: str) -> float:
    """A rough rank of a spec's analysis time, read from its text: sampled-data loops (Theorem 2's search, the
    fixed-rate rule) before cascades, modes given by expressions (enclosures, simulations) before matrices."""
    try:
        text = Path(file).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return 0.0
    sampled = "sampled-output-feedback" in text
    expressions = bool(re.search(r"^\s+(f|h|k|f_c|f_o):", text, re.MULTILINE))
    return 4.0 * sampled + 2.0 * expressions + len(text) / 1e5


def _analyze_one(args: tuple[str, int, bool, bool]) -> tuple[RunResult, float]:
    """One spec of a validate run, in a worker process: the result without its Analysis (which holds compiled
    callables that do not pickle) and the wall time."""
    file, points, compare, cache = args
    start = time.perf_counter()
    res = run_spec(Path(file), None, points, None, compare, cache=cache)
    return replace(res, analysis=None), time.perf_counter() - start


def _store(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a reader never sees half a file)."""
    from certgen.numeric.cachedir import write_atomically

    write_atomically(str(path), text.encode("utf-8"))


def run_validate(files: list[Path], junit: Path | None, fmt: str, points: int,
                 baseline: Path | None = None, tolerance: float = 1e-6, compare: bool = False,
                 jobs: int = 1, update_baseline: bool = False, scheduler: str | None = None,
                 cache: bool = False) -> ExitCode:
    """Analyze each file; print one line per spec; return the worst exit code (2 over 3 over 1 over 0).

    Parameters
    ----------
    files:
        The spec files, in order.
    junit:
        Write JUnit XML here (one ``testcase`` per spec: ``failure`` for not-certified and baseline
        regressions, ``error`` for spec errors and failures).
    fmt:
        ``text``, or ``github`` to add a workflow annotation line for every spec that is not certified.
    points:
        Sampled points per grid check.
    baseline:
        Folder of stored certificates ``<stem>.json``; see :func:`compare_baseline`.
    tolerance:
        Relative growth of ``tau_a_bound`` allowed against the baseline.
    jobs:
        Worker processes; the specs are independent, and the lines, the JUnit cases and the exit code come out
        in the order of ``files`` whatever the number of jobs.
    update_baseline:
        After comparing, store each new certificate as ``baseline/<stem>.json`` (written atomically: a
        temporary file, then a rename), so that the next run compares against this one.
    scheduler:
        ``"local"`` or ``"tcp://HOST:PORT"``: run the analyses on Dask (certgen.pipeline.executor) instead of
        the process pool; the output is the same. A spec whose worker keeps dying is a failure (code 3).
    cache:
        Take a spec's certificate from the result cache when it holds the one of this file under these options,
        re-verified first (``Options.cache``); stdout is the same either way, and stderr counts the hits.
    """
    if fmt not in ("text", "github"):
        typer.echo(f"validate: --format takes text or github (got {fmt!r})", err=True)
        return ExitCode.SPEC
    if not files:
        typer.echo("validate: no spec files found", err=True)
        return ExitCode.SPEC
    if update_baseline and baseline is None:
        typer.echo("validate: --update-baseline needs --baseline DIR", err=True)
        return ExitCode.SPEC
    if update_baseline and baseline is not None:
        baseline.mkdir(parents=True, exist_ok=True)
    if baseline is not None and not baseline.is_dir():
        typer.echo(f"validate: baseline {baseline} is not a directory", err=True)
        return ExitCode.SPEC
    worst = ExitCode.OK
    suite = ET.Element("testsuite", name="certgen-validate", tests=str(len(files)))
    failures = errors = 0
    total = 0.0
    tasks = [(str(f), points, compare, cache) for f in files]
    outcomes: Iterator[tuple[RunResult, float]]
    if jobs <= 1 and scheduler is None:
        outcomes = map(_analyze_one, tasks)  # in this process, each line as soon as its spec is done
    else:
        # longest first (a guess from the file: the slow analyses are the sampled and the nonlinear ones), so
        # that the slowest spec does not start last and run alone; the lines still come out in file order
        order = sorted(range(len(tasks)), key=lambda i: -_cost_guess(tasks[i][0]))
        got: dict[int, tuple[RunResult, float]] = {}
        try:
            results = map_ordered(_analyze_one, [tasks[i] for i in order], jobs, scheduler,
                                  crashed=lambda t, msg: (RunResult(ExitCode.FAILURE, None,
                                                                    f"failure: {t[0]}: crashed: {msg}"), 0.0))
            for i, r in zip(order, results, strict=True):
                got[i] = r
        except SchedulerError as exc:
            typer.echo(f"validate: {exc}", err=True)
            return ExitCode.SPEC
        outcomes = (got[i] for i in range(len(tasks)))
    hits = rejected = 0
    for f, (res, elapsed) in zip(files, outcomes, strict=True):
        total += elapsed
        hits += bool(res.cached)
        rejected += res.cache_rejected
        code, cert = res.code, res.cert
        label = ""
        if cert is not None:
            bound = "none" if cert.tau_a_bound is None else fmt_up(cert.tau_a_bound, 6)
            detail = f"tau_a_bound = {bound}" + (" (REGIONAL)" if cert.regional else "")
            if cert.reasons:
                detail += "; " + cert.reasons[0]
            if baseline is not None:
                bv = compare_baseline(cert, baseline, tolerance)
                if bv.code != ExitCode.OK:
                    detail = f"{bv.message}; {detail}" if bv.code == ExitCode.NOT_CERTIFIED else bv.message
                    if bv.code.severity > code.severity:
                        code = bv.code
                    if bv.code == ExitCode.NOT_CERTIFIED and cert.verdict == "certified":
                        # still certified, with a worse bound: not the same news as a lost certificate
                        label = "regression"
                if update_baseline:
                    _store(baseline_path(baseline, cert.spec.name), cert.to_json())
                    detail += "; baseline updated"
        else:
            detail = res.message
        detail = _one_line(detail)
        if code.severity > worst.severity:
            worst = code
        outcome = label or code.outcome
        typer.echo(_printable(f"{outcome:<14} {f}  {detail}"))
        if fmt == "github" and code != ExitCode.OK:
            line = res.line if res.code == ExitCode.SPEC else None
            typer.echo(_printable(github_annotation(res.file or str(f), line, f"certgen {outcome}: {detail}")))
        case = ET.SubElement(suite, "testcase", classname="certgen", name=_xml(str(f)), time=f"{elapsed:.3f}")
        if code == ExitCode.NOT_CERTIFIED:
            failures += 1
            ET.SubElement(case, "failure", message=outcome).text = _xml(detail)
        elif code in (ExitCode.SPEC, ExitCode.FAILURE):
            errors += 1
            ET.SubElement(case, "error", message=code.outcome).text = _xml(detail)
        else:
            # a passing case still says what it passed with (CI dashboards show system-out)
            ET.SubElement(case, "system-out").text = _xml(detail)
    if hits:
        typer.echo(f"validate: {hits} of {len(files)} certificates came from the result cache, each re-verified "
                   "without a solver (--no-cache computes them)", err=True)
    if rejected:
        typer.echo(f"validate: {rejected} stored certificates in the result cache did not re-verify: computed again "
                   "and replaced", err=True)
    suite.set("failures", str(failures))
    suite.set("errors", str(errors))
    suite.set("time", f"{total:.3f}")
    if junit is not None:
        try:
            junit.parent.mkdir(parents=True, exist_ok=True)
            ET.ElementTree(suite).write(junit, encoding="utf-8", xml_declaration=True)
        except OSError as exc:
            typer.echo(f"validate: cannot write {junit}: {exc}", err=True)
            return max(worst, ExitCode.FAILURE, key=lambda c: c.severity)
    return worst
