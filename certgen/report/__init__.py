"""Report stage: the Certificate as JSON, Markdown and LaTeX (jinja2 templates, one view model)."""

from __future__ import annotations

from pathlib import Path

from certgen.certificate import Certificate
from certgen.model.core import Model
from certgen.report.view import SimulationView
from certgen.spec.schema import Spec


def write_reports(cert: Certificate, out: Path, formats: list[str], simulation: SimulationView | None = None,
                  model: Model | None = None, spec: Spec | None = None) -> list[Path]:
    """Write ``<name>.json``, ``<name>.md``, ``<name>.tex`` into ``out`` (the formats listed) and, with ``code``
    listed and a sampled-data certificate, the event-trigger snippets ``<name>_trigger.py`` and
    ``<name>_trigger.c`` and, when a fixed-rate rule is certified, its sources ``<name>_rule.py`` and
    ``<name>_rule.c`` (docs/petc.md); in these four, ``-`` in the name becomes ``_`` (a Python module name).

    ``model`` and ``spec`` are the analysis' own (the system section of the reports shows them); without them
    the spec file named in the certificate is read back, and its hash must match."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        if fmt == "code":
            continue
        path = out / f"{cert.spec.name}.{fmt}"
        if fmt == "json":
            text = cert.to_json()
        else:
            from certgen.report.render import render

            text = render(cert, fmt, simulation, model, spec)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    if cert.sampling is not None and "code" in formats:
        from certgen.report.emit import c_snippet, python_snippet

        stem = cert.spec.name.replace("-", "_")
        from certgen.report.emit_petc import petc_c, petc_python

        files = [("_trigger.py", python_snippet(cert)), ("_trigger.c", c_snippet(cert))]
        if cert.sampling.rules:
            rule = cert.sampling.rules[0]
            files += [("_rule.py", petc_python(cert, rule)), ("_rule.c", petc_c(cert, rule))]
        for suffix, text in files:
            path = out / f"{stem}{suffix}"
            path.write_text(text, encoding="utf-8")
            written.append(path)
    return written
