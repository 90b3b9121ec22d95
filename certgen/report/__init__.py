"""Report stage: the Certificate as JSON, Markdown and LaTeX (jinja2 templates, one view model)."""

from __future__ import annotations

from pathlib import Path

from certgen.certificate import Certificate
from certgen.model.core import Model
from certgen.report.view import SimulationView
from certgen.spec.schema import Spec


def report_stem(name: str) -> str:
    """The file stem of every file written for spec ``name``: ``-`` becomes ``_``, so that the JSON, the reports
    and the generated sources share one name and the sources are importable Python modules."""
    return name.replace("-", "_")


def write_reports(cert: Certificate, out: Path, formats: list[str], simulation: SimulationView | None = None,
                  model: Model | None = None, spec: Spec | None = None) -> list[Path]:
    """Write ``<stem>.json``, ``<stem>.md``, ``<stem>.tex`` into ``out`` (the formats listed) and, with ``code``
    listed and a sampled-data certificate, the event-trigger snippets ``<stem>_trigger.py`` and
    ``<stem>_trigger.c`` and, when a fixed-rate rule is certified, its sources ``<stem>_rule.py`` and
    ``<stem>_rule.c`` (docs/petc.md); with the event rule's front (``analyze --front``) and a report format, its
    figure ``<stem>_front.svg`` and ``<stem>_front.pdf``; ``<stem>`` is :func:`report_stem` of the spec's name.

    ``model`` and ``spec`` are the analysis' own (the system section of the reports shows them); without them
    the spec file named in the certificate is read back, and its hash must match."""
    out.mkdir(parents=True, exist_ok=True)
    stem = report_stem(cert.spec.name)
    written = []
    figure = None
    front = cert.sampling.front if cert.sampling is not None else None
    if front is not None and front.points and {"md", "tex"} & set(formats):
        from certgen.report.front_figure import write_front_figure

        drawn = write_front_figure(cert, out / f"{stem}_front")
        written += drawn
        figure = f"{stem}_front" if drawn else None  # nothing to draw (no h*, no point with communication)
    for fmt in formats:
        if fmt == "code":
            continue
        path = out / f"{stem}.{fmt}"
        if fmt == "json":
            text = cert.to_json()
        else:
            from certgen.report.render import render

            text = render(cert, fmt, simulation, model, spec, figure)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    if cert.sampling is not None and "code" in formats:
        from certgen.report.emit import c_snippet, python_snippet
        from certgen.report.emit_petc import petc_c, petc_python, tr_c, tr_python

        files = [("_trigger.py", python_snippet(cert)), ("_trigger.c", c_snippet(cert))]
        if cert.sampling.rules:
            rule = cert.sampling.rules[0]
            py, c = (tr_python, tr_c) if rule.kind == "time_regularised" else (petc_python, petc_c)
            files += [("_rule.py", py(cert, rule)), ("_rule.c", c(cert, rule))]
        for suffix, text in files:
            path = out / f"{stem}{suffix}"
            path.write_text(text, encoding="utf-8")
            written.append(path)
    return written
