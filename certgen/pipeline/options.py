"""Options of one analysis."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: the rules ``--rule`` can ask for (docs/petc.md, docs/time_regularised.md)
RULE_KINDS = ("periodic", "petc", "time_regularised")


#: what ``analyze`` computes only with ``--full`` (sampled loops; the cascade's direct search is a few SDPs and stays)
FULL_ONLY = ("the direct comparisons (one full quadratic form on (x, e): at the certificate's threshold floors and at "
             "its target) and the min-bound design with no threshold floor")
#: what ``analyze --full`` adds to a cascade's dwell-time brackets (certgen.pipeline.cascade.FULL_SEARCH)
FULL_ONLY_CASCADE = ("the dwell-time brackets' longer lower-bound search: cycles of four switches on a finer grid, "
                     "and the ADT witnesses at N0 = 2, 3, 4")
#: what only ``--front`` computes (sampled loops; one certificate per bound factor, certgen.pipeline.front)
FRONT_ONLY = "the event rule's front: one certificate per bound factor against its communication (--front computes it)"
#: the same line for a sampled loop over a parameter box, where --front is refused
FRONT_NOT_OVER_A_BOX = ("the event rule's front (not over a parameter box: it is drawn against h*, which rests on "
                        "e^{A h}; drop the ranges to compute it at the spec's values)")
#: what ``--no-compare`` (and validate, sweep) leave out, for a cascade and for a sampled loop
COMPARE_ONLY = ("the side-by-side bounds, the simulated periodic lower bound, the dwell-time brackets and a "
                "family's constant-parameter claim")
COMPARE_ONLY_SAMPLED = ("the side-by-side bounds, the simulated periodic lower bound, the event rule's standard "
                        "scenario, own-loop lower bound and minimum dwell time, the certified periodic samplers and "
                        "the fixed-rate rule search (without it the rule to implement is the event rule, which has "
                        "no guaranteed minimum inter-event time, unless --rule names one)")


def skipped(options: Options, sampled: bool, searched: bool = False, box: bool = False) -> list[str]:
    """The certificate's ``skipped``: what this run did not compute and the option that computes it (they never
    change the verdict or the certificate's own bound). ``searched``: a cascade's dwell bracket searched
    destabilising signals (a linear cascade without one common Lyapunov function), so ``--full`` would search
    further."""
    out = []
    if not options.compare:
        out.append(f"{COMPARE_ONLY_SAMPLED if sampled else COMPARE_ONLY} (analyze without --no-compare, or "
                   "Options(compare=True), computes them)")
    if sampled and not options.full:
        out.append(f"{FULL_ONLY} (analyze --full, or Options(full=True), computes them)")
    if not sampled and searched and not options.full:
        out.append(f"{FULL_ONLY_CASCADE} (analyze --full, or Options(full=True), computes them)")
    return out + ([FRONT_NOT_OVER_A_BOX if box else FRONT_ONLY] if sampled else [])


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
    full:
        With ``compare``, also the sampled loop's comparisons that only price its design (:data:`FULL_ONLY`):
        each is a bound search of its own, about a quarter of the default's work on the paper's example; for a
        cascade, the dwell-time brackets' longer lower-bound search (:data:`FULL_ONLY_CASCADE`, 5-10 s per
        notion).
    rules:
        Search the recommended fixed-rate rule of a sampled loop (``sampling.rules``; docs/petc.md); only
        together with ``compare`` (``--no-compare`` and ``validate`` skip the search, which costs seconds).
    rule:
        Certify this rule instead (``sampling.rules`` then holds it, or nothing and a note on why it failed);
        with or without ``compare``.
    parallel:
        Search the recommended rule in a child process beside the comparisons (same bytes). The command line
        sets it; library calls stay in-process by default, because the fork server the children come from imports
        the caller's ``__main__`` script.
    cache:
        Reuse the certificate of the same spec file under the same options from the result cache, after re-verifying
        its claims without a solver, and store the one computed otherwise (:mod:`certgen.pipeline.result_cache`;
        ``CERTGEN_CACHE=0`` turns it off). The command line sets it unless ``--no-cache``; library calls do not.
    """

    objective: str | None = None
    points: int = 20_000
    tau_a: float | None = None
    compare: bool = True
    full: bool = False
    rules: bool = True
    rule: RuleRequest | None = None
    parallel: bool = False
    cache: bool = False
