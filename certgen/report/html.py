"""The notebook card of a certificate: a short HTML summary (``Result._repr_html_``).

The Markdown report stays the full account; the card is what a notebook shows first: the verdict, the guarantee
sentence, the bound with the N0 it covers and its bracket, the recommended fixed-rate rule of a sampled loop, the
flags and the checks. The template is autoescaped (jinja2), so spec text cannot inject markup.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

from certgen.certificate import Certificate
from certgen.numeric import fmt_down, fmt_up


def _num(v: float | None, unit: str = "", way: str = "") -> str:
    """``v`` to 6 digits; ``way`` "up" for a certified upper threshold (a bound a dwell must exceed, a gain), "down" for
    a certified lower bound (a rate, a guaranteed time), so that the card never states more than is proved."""
    if v is None:
        return "none"
    if not math.isfinite(v):
        return "inf"
    text = fmt_up(v, 6) if way == "up" else fmt_down(v, 6) if way == "down" else f"{v:.6g}"
    return f"{text}{' ' + unit if unit else ''}"


@cache
def _template() -> Any:
    import jinja2

    from certgen.report.render import TEMPLATES

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             autoescape=True, undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template("card.html.j2")


def card_context(cert: Certificate) -> dict[str, Any]:
    """The values the card prints, formatted to six significant digits (the JSON has them in full)."""
    unit = cert.time_unit or ""
    numbers: list[tuple[str, str]] = []
    if cert.tau_a_bound is not None:
        numbers.append(("certified ADT bound: tau_a >", _num(cert.tau_a_bound, unit, "up")))
    if cert.tau_a is not None:
        numbers.append(("proposed tau_a", _num(cert.tau_a, unit)))
    if cert.tau_a_bound_n0 is not None:
        how = ("every switching signal" if cert.dwell is not None and cert.dwell.common else "minimum dwell time")
        numbers.append((f"certified for the spec's N0 = 1 ({how}): tau_a >", _num(cert.tau_a_bound_n0, unit, "up")))
    if cert.tau_a_periodic_lower is not None:
        numbers.append(("lower bound: a periodic signal with this dwell is unstable",
                        _num(cert.tau_a_periodic_lower, unit)))
    if cert.a is not None:
        numbers.append(("decay rate a" + (f" (mode {cert.a_mode})" if cert.a_mode else ""), _num(cert.a, "", "down")))
    if cert.chi_bar is not None:
        numbers.append(("jump gain chi_bar", _num(cert.chi_bar, "", "up")))
    if cert.parameter_box:
        numbers.append(("ROBUST over the parameter box", cert.shown_box()))
    if cert.parameters:
        numbers.append(("parameters" + ("" if cert.parameter_box else " (these values only)"), cert.shown_parameters()))
    s = cert.sampling
    if s is not None:
        if s.periodic is not None and s.periodic.h_star is not None:
            numbers.append(("h* (periodic sampling of both channels)", _num(s.periodic.h_star, unit)))
        if s.rules:
            r = s.rules[0]
            head = "requested" if r.requested else "recommended"
            what = "waiting time T" if r.kind == "time_regularised" else "period h"
            numbers.append((f"{head} {r.kind.replace('_', '-')} rule: {what}", f"{r.h!r} {unit}".strip()))
            numbers.append(("its ADT bound", _num(r.tau_a_bound, unit, "up")))
            numbers.append(("its guaranteed minimum inter-event time", _num(r.min_inter_event, unit, "down")))
    failed = [(c.name, c.mode or "all", _num(c.worst_margin)) for c in cert.checks if c.status == "failed"]
    counts = [(st, sum(c.status == st for c in cert.checks)) for st in ("proved", "passed", "failed")]
    return {
        "name": cert.spec.name, "verdict": cert.verdict, "kind": cert.kind, "theorem": cert.theorem,
        "regional": cert.regional, "guarantee": cert.guarantee,
        "colour": "#1a7f37" if cert.verdict == "certified" else "#cf222e",
        "reasons": list(cert.reasons) if cert.verdict != "certified" else [],
        "numbers": numbers, "flags": list(cert.flags), "counts": counts, "failed": failed,
    }


def card(cert: Certificate) -> str:
    """The certificate as an HTML card (a ``<div>``; autoescaped)."""
    return str(_template().render(**card_context(cert)))


__all__ = ["card", "card_context"]
