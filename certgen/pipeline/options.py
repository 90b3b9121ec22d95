"""Options of one analysis."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Options:
    """Knobs of one analysis.

    Attributes
    ----------
    objective:
        Overrides ``design.objective`` of the spec (``lyapunov`` or ``max-decay``).
    points:
        Sampled points per grid check.
    tau_a:
        Overrides ``dwell.tau_a`` of the spec.
    compare:
        Also compute the bound under the other objectives and constructions (``bounds`` in the JSON).
    rules:
        Search the recommended fixed-rate rule of a sampled loop (``sampling.rules``; docs/petc.md); only
        together with ``compare`` (``--no-compare`` and ``validate`` skip the search, which costs seconds).
    """

    objective: str | None = None
    points: int = 20_000
    tau_a: float | None = None
    compare: bool = True
    rules: bool = True
