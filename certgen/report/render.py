"""Markdown and LaTeX rendering (placeholder until the templates land)."""

from __future__ import annotations

from certgen.certificate import Certificate


def render(cert: Certificate, fmt: str) -> str:
    return f"{cert.spec.name}: {cert.verdict}; tau_a_bound = {cert.tau_a_bound}\n"
