"""Options of one analysis."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: the rules ``--rule`` can ask for (docs/petc.md, docs/time_regularised.md)
RULE_KINDS = ("periodic", "petc", "time_regularised")


@dataclass(frozen=True)
class RuleRequest:
    """A sampling rule to certify instead of searching the recommended one.

    Attributes
    ----------
    kind:
        ``periodic`` (both channels every ``period``), ``petc`` (thresholds checked every ``period``) or
        ``time_regularised`` (wait ``period`` after each transmission of a channel, then monitor it continuously).
    period:
        Tick period or waiting time (s), positive.
    sigma:
        Relative threshold of both channels in every mode (0 for ``periodic``).
    """

    kind: Literal["periodic", "petc", "time_regularised"]
    period: float
    sigma: float = 0.0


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
    rule:
        Certify this rule instead (``sampling.rules`` then holds it, or nothing and a note on why it failed);
        with or without ``compare``.
    parallel:
        Search the recommended rule in a spawned process beside the comparisons (same bytes). The command line
        sets it; library calls stay in-process by default, because a spawned process re-imports the caller's
        ``__main__`` script.
    """

    objective: str | None = None
    points: int = 20_000
    tau_a: float | None = None
    compare: bool = True
    rules: bool = True
    rule: RuleRequest | None = None
    parallel: bool = False
