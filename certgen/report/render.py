"""Markdown and LaTeX rendering of a Certificate: one view model (:mod:`certgen.report.view`), one
jinja2 template per format (``templates/report.md.j2``, ``templates/report.tex.j2``).

Escaping is on by default: every value a template prints passes through the format's ``finalize``,
which escapes plain strings (mode names, reasons and check names come from the spec and the stages),
prints ``Math`` and ``Raw`` as they are, escapes the text parts of ``Prose`` and formats numbers with
the display precision. The full-precision numbers (``repr``, which round-trips) come from the ``full``
filter.
"""

from __future__ import annotations

import math
import re
from functools import cache
from pathlib import Path
from typing import Any

from certgen.certificate import Certificate
from certgen.model.core import Model
from certgen.numeric import fmt_down, fmt_up
from certgen.report.view import DISPLAY_DIGITS, Down, Math, Prose, SimulationView, Up, build_view, tex_number
from certgen.spec.schema import Spec

FORMATS = ("md", "tex")
TEMPLATES = Path(__file__).resolve().parent / "templates"


class Raw(str):
    """Markup already in the target format (printed as is)."""


def _fold(text: str) -> str:
    """Runs of whitespace (newlines included) as one space; edges kept, so text around math keeps its spaces."""
    return re.sub(r"\s+", " ", str(text))


# --- Markdown -------------------------------------------------------------------------------------

# GitHub-flavoured Markdown: backslash escapes for every character that could start emphasis, code,
# links, raw HTML, entities, math or a table cell; newlines are folded so a table row stays one line.
_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>|$~#&{}!])")


def md_escape(text: str) -> str:
    """Escape untrusted text for GitHub Markdown (no HTML, no emphasis, safe inside table cells)."""
    return _MD_SPECIAL.sub(r"\\\1", _fold(text))


def md_code(text: str) -> str:
    """Text as a Markdown code span (table-safe: pipes escaped, backticks replaced)."""
    body = " ".join(str(text).split()).replace("`", "'").replace("|", r"\|")
    return f"`{body}`" if body else ""


def md_block(text: str) -> str:
    """Multi-line text as a fenced code block (no escaping needed inside, fences neutralised)."""
    body = str(text).replace("```", "'''")
    return f"```text\n{body}\n```"


# --- LaTeX ----------------------------------------------------------------------------------------

_TEX_MAP = {
    "\\": r"\textbackslash{}", "{": r"\{", "}": r"\}", "$": r"\$", "&": r"\&", "#": r"\#",
    "%": r"\%", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "<": r"\textless{}",
    ">": r"\textgreater{}\allowbreak{}", "|": r"\textbar{}", "_": r"\_\allowbreak{}",
    '"': r"\textquotedbl{}", "--": "-{}-",
}
_TEX_SPECIAL = re.compile("|".join(re.escape(k) for k in _TEX_MAP))


def tex_escape(text: str) -> str:
    """Escape untrusted text for LaTeX text mode; ``_`` and ``>`` become break points, so long names
    wrap instead of running into the margin."""
    return _TEX_SPECIAL.sub(lambda m: _TEX_MAP[m.group(0)], _fold(text))


def tex_code(text: str) -> str:
    """Escaped text for ``\\texttt``, which does not hyphenate: break points after operators too, so a
    long expression or path wraps."""
    return re.sub(r"([+*,(=/;])", r"\1\\allowbreak{}", tex_escape(text))


def tex_lines(text: str) -> str:
    """Multi-line text: each line escaped, lines separated by ``\\\\``."""
    lines = [tex_code(line) for line in str(text).splitlines() if line.strip()]
    return " \\\\\n".join(lines)


# --- shared ---------------------------------------------------------------------------------------


def _prose(text: str, escape: Any) -> str:
    parts = text.split("$")
    return "".join(escape(p) if i % 2 == 0 else f"${p}$" for i, p in enumerate(parts))


def _finalizer(fmt: str) -> Any:
    escape = md_escape if fmt == "md" else tex_escape

    def finalize(value: Any) -> str:
        if isinstance(value, Raw | Math):
            return str(value)
        if isinstance(value, Prose):
            return _prose(value, escape)
        if value is None:
            return "n/a"
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, int):
            return str(value)
        if isinstance(value, float):
            if isinstance(value, Up | Down) and math.isfinite(value):
                # a certified threshold or gain up, a certified rate down (certgen.report.view.directed)
                value = float((fmt_up if isinstance(value, Up) else fmt_down)(float(value), DISPLAY_DIGITS))
            return f"{value:.{DISPLAY_DIGITS}g}" if fmt == "md" else f"${tex_number(value, DISPLAY_DIGITS)}$"
        return escape(str(value))

    return finalize


def _full(value: float | None) -> Raw:
    """Full precision: ``repr`` round-trips the float exactly; ``null`` as in the JSON."""
    return Raw("null" if value is None else repr(float(value)))


def _mnum(value: float | None, digits: int = DISPLAY_DIGITS) -> Raw:
    """A number for use inside math (both formats)."""
    return Raw(r"\text{n/a}" if value is None else tex_number(float(value), digits))


def _mnum_up(value: float | None, digits: int = DISPLAY_DIGITS) -> Raw:
    """A certified upper bound inside math, rounded up to ``digits`` (never printed below the proved value)."""
    from certgen.numeric import fmt_up

    return Raw(r"\text{n/a}" if value is None else tex_number(float(fmt_up(float(value), digits)), digits))


@cache
def _environment(fmt: str) -> Any:
    import jinja2

    common: dict[str, Any] = dict(loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
                                  trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True,
                                  autoescape=False, finalize=_finalizer(fmt))
    if fmt == "tex":
        # LaTeX is full of braces and percent signs: give jinja delimiters that cannot clash
        common.update(block_start_string="((*", block_end_string="*))", variable_start_string="(((",
                      variable_end_string=")))", comment_start_string="((=", comment_end_string="=))",
                      line_statement_prefix=None, line_comment_prefix=None)
    env = jinja2.Environment(**common)
    env.filters["full"] = _full
    env.filters["markup"] = Raw
    env.filters["mnum"] = _mnum
    env.filters["mnum_up"] = _mnum_up
    if fmt == "md":
        env.filters["code"] = lambda s: Raw(md_code(s))
        env.filters["block"] = lambda s: Raw(md_block(s))
    else:
        env.filters["code"] = lambda s: Raw(r"\texttt{" + tex_code(s) + "}") if s else Raw("")
        env.filters["lines"] = lambda s: Raw(tex_lines(s))
    return env


def render(cert: Certificate, fmt: str, simulation: SimulationView | None = None, model: Model | None = None,
           spec: Spec | None = None, front_figure: str | None = None) -> str:
    """The report of ``cert`` in ``fmt``.

    Parameters
    ----------
    cert:
        The certificate to report.
    fmt:
        ``md`` (GitHub Markdown, math in ``$...$`` and ``math`` blocks, no HTML) or ``tex``
        (a standalone pdflatex document).
    front_figure:
        The front's figure beside the report, without its extension (``.svg`` for ``md``, ``.pdf`` for ``tex``).

    Returns
    -------
    str
        The document text.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown report format {fmt!r}; expected one of {FORMATS}")
    view = build_view(cert, simulation, model, spec, front_figure)
    template = _environment(fmt).get_template(f"report.{fmt}.j2")
    return str(template.render(v=view))
