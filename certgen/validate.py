"""``certgen validate``: many specs, one line each, JUnit XML and GitHub annotations for CI."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import typer

OUTCOME = {0: "certified", 1: "not-certified", 2: "spec-error", 3: "failure"}


def _line_of(msg: str) -> str | None:
    m = re.search(r":(\d+): ", msg)
    return m.group(1) if m else None


def run_validate(files: list[Path], junit: Path | None, fmt: str, points: int) -> int:
    """Analyze each file; print one line per spec; return the worst exit code (2 over 3 over 1 over 0)."""
    from certgen.cli import SEVERITY, run_one

    if not files:
        typer.echo("validate: no spec files found", err=True)
        return 2
    worst = 0
    suite = ET.Element("testsuite", name="certgen-validate", tests=str(len(files)))
    failures = errors = 0
    for f in files:
        code, cert, msg = run_one(f, None, points, None)
        if SEVERITY[code] > SEVERITY[worst]:
            worst = code
        if cert is not None:
            bound = "none" if cert.tau_a_bound is None else f"{cert.tau_a_bound:.6g}"
            detail = f"tau_a_bound = {bound}"
            if cert.reasons:
                detail += "; " + cert.reasons[0]
        else:
            detail = msg
        typer.echo(f"{OUTCOME[code]:<14} {f}  {detail}")
        if fmt == "github" and code != 0:
            line = _line_of(detail) or "1"
            level = "error" if code in (1, 2, 3) else "warning"
            typer.echo(f"::{level} file={f},line={line}::{OUTCOME[code]}: {detail}")
        case = ET.SubElement(suite, "testcase", classname="certgen", name=str(f))
        if code == 1:
            failures += 1
            ET.SubElement(case, "failure", message=OUTCOME[code]).text = detail
        elif code in (2, 3):
            errors += 1
            ET.SubElement(case, "error", message=OUTCOME[code]).text = detail
    suite.set("failures", str(failures))
    suite.set("errors", str(errors))
    if junit is not None:
        junit.parent.mkdir(parents=True, exist_ok=True)
        ET.ElementTree(suite).write(junit, encoding="utf-8", xml_declaration=True)
    return worst
