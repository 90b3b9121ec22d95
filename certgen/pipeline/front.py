"""The event rule's front for one spec (``certgen analyze --front``): the certified ADT bound against what the rule
sends, over the bound factor of the default design (docs/derivations.md §8, "Communication against the bound").

Each point is a certificate of its own: the spec analysed with ``design.bound_factor = F`` (F = 1 is
``threshold_floor: d1-d3``, the smallest bound) and without its proposed ``dwell.tau_a``, so that the factor sets the
target, with every check of :func:`certgen.pipeline.api.run_analysis`; then its event rule over the standard
scenario (docs/petc.md §5). For one mode there is no switch and no bound: the factor trades the decay rate (the
design keeps 1/F of the floored design's), and the front is the rate against communication.

The points are independent, so on two cores or more they run in child processes forked from the fork server of
:func:`certgen.pipeline.background.mp_context` (each worker keeps its design
memo, so the smallest-bound search, which every point shares, runs once per worker); results come back in factor
order and do not depend on where they ran.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from certgen.certificate import Certificate, EventFront, FrontPoint
from certgen.pipeline.api import Analysis, run_analysis
from certgen.pipeline.options import FRONT_ONLY, Options

if TYPE_CHECKING:
    from certgen.simulate.fixed_rate import Scenario

#: the bound factors of the front (the default factor, design.bound_factor = 3, is one of them)
FRONT_FACTORS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0)
#: sampled points per grid check of each point's certificate (the checks run, at a tenth of analyze's default)
FRONT_POINTS = 2000


def _point(task: tuple[Any, str, float]) -> FrontPoint:
    """The certificate at one bound factor and its event rule's communication (module docstring)."""
    from certgen.errors import CertgenError
    from certgen.simulate.engine import event_scenario
    from certgen.spec.load import load_data

    doc, name, factor = task
    d = copy.deepcopy(doc)
    design = d.setdefault("design", {})
    design["objective"] = "min-bound"  # the design the factor trades (the certificate's own, or --objective's)
    if factor == 1.0:
        design["threshold_floor"] = "d1-d3"
    else:
        design["threshold_floor"] = "max"
        design["bound_factor"] = factor
    if isinstance(d.get("dwell"), dict):
        d["dwell"].pop("tau_a", None)
    try:
        loaded = load_data(d, name=f"{name} (bound_factor {factor:g})")
        a = run_analysis(loaded, Options(compare=False, points=FRONT_POINTS))
        return point_of(a.certificate, factor, lambda: event_scenario(loaded, a.certificate, a.model))
    except CertgenError as exc:
        # one point that cannot be analysed is a row that says so, not a lost analysis
        return FrontPoint(factor=factor, verdict="error", tau_a_bound=None, rate=None, theta=None, note=str(exc))


def point_of(cert: Certificate, factor: float, scenario: Callable[[], Scenario]) -> FrontPoint:
    """The front's record of a sampled certificate at ``factor``; ``scenario()`` runs its event rule, when it is
    certified and carries no communication of its own."""
    import numpy as np

    from certgen.pipeline.rules import communication_of
    from certgen.simulate.engine import SimulationError

    s = cert.sampling
    assert s is not None
    theta = s.thresholds.theta if s.thresholds is not None else None
    rate = s.lambda_ * s.c0
    if cert.verdict != "certified":
        return FrontPoint(factor=factor, verdict=cert.verdict, tau_a_bound=None, rate=None, theta=theta,
                          note="; ".join(cert.reasons))
    comm, note = s.communication, ""
    if comm is None:
        try:
            with np.errstate(all="ignore"):
                comm = communication_of(scenario())
        except SimulationError as exc:
            note = f"the standard scenario did not complete: {exc}"
    return FrontPoint(factor=factor, verdict=cert.verdict, tau_a_bound=cert.tau_a_bound, rate=rate, theta=theta,
                      regional=cert.regional, communication=comm, note=note)


def _h_star(analysis: Analysis) -> tuple[float | None, str]:
    """min_p h*_p from the certificate's periodic baseline (exact by monodromy, else the simulated estimate, which a
    run without the comparisons has not made: it is made here, as the comparisons make it)."""
    cert = analysis.certificate
    pb = cert.sampling.periodic if cert.sampling is not None else None
    if pb is None:
        return None, "no periodic baseline in this certificate"
    if any(v is None and pb.h_star_estimates.get(k) is None for k, v in pb.h_star_modes.items()):
        from certgen.pipeline.sampled import periodic_baseline

        pb = pb.model_copy(update={"h_star_estimates": periodic_baseline(analysis.model).h_star_estimates})
    return pb.known()


def event_front(analysis: Analysis, factors: Sequence[float] = FRONT_FACTORS, parallel: bool = False) -> EventFront:
    """The front of ``analysis``'s sampled spec: one certificate per bound factor, with its communication.

    Parameters
    ----------
    analysis : Analysis
        A sampled spec's analysis (:func:`certgen.pipeline.api.run_analysis`); its certificate supplies h* and,
        at its own factor, its own point (the same design, and its scenario when the analysis ran one).
    factors : sequence of float
        Bound factors, each >= 1 (1 is the D1-D3 floor).
    parallel : bool
        Spawned worker processes on two cores or more (:func:`certgen.pipeline.background.parallel_allowed`).

    Returns
    -------
    EventFront
        The points in the order of ``factors``, h* and how it was obtained; no points, and a note, when the
        certificate has no min-bound threshold design to trade (another objective, or the min-bound design
        failed, was not below D1-D3's, or the modes' gains are given).

    Raises
    ------
    ValueError
        Not a sampled certificate, or a factor outside [1, 1000].
    SpecError
        A loop over a parameter box (exit 2).
    """
    cert = analysis.certificate
    s = cert.sampling
    if s is None:
        raise ValueError("the front is the event rule's: a sampled-output-feedback spec")
    if any(not (math.isfinite(f) and 1 <= f <= 1e3) for f in factors):
        raise ValueError(f"bound factors must be in [1, 1000] (design.bound_factor), got {list(factors)!r}")
    if analysis.model.sampled_family:
        from certgen.errors import SpecError

        # its points are drawn against h* and the clock-restarted periodic samplers, which rest on e^{A h} and are
        # not computed over a box (docs/derivations.md §11)
        raise SpecError("--front", "the event rule's front is not computed over a parameter box (it is drawn "
                        "against h*, which rests on e^{A h}); drop the ranges to compute it at the spec's values"
                        ).located(analysis.loaded.file, None)
    h_star, how = _h_star(analysis)
    if s.thresholds is None:
        return EventFront(points=[], h_star=h_star, h_star_from=how,
                          note=f"not computed: the front trades the min-bound design's bound for its event thresholds, "
                               f"and this certificate has no such design (objective {cert.objective!r}, "
                               f"{cert.verdict})")
    # the certificate is its own factor's point when it is that design and nothing else failed
    own = (s.thresholds.factor if s.thresholds.target_from in ("bound_factor", "slowest_time_constant",
                                                               "rate (one mode)")
           and cert.verdict == "certified" and s.thresholds.factor in factors else None)
    # the validated spec, not the file's text: a fixed point of a family carries its values only there
    doc = analysis.loaded.spec.model_dump(mode="json", by_alias=True, exclude_unset=True)
    name = cert.spec.name
    tasks = [(doc, name, float(f)) for f in factors if f != own]
    from certgen.pipeline.background import cores, mp_context, parallel_allowed

    if parallel_allowed(parallel) and len(tasks) > 1:
        from concurrent.futures import ProcessPoolExecutor

        # forked from the fork server, as certgen.pipeline.background: this process has run the solvers, whose
        # locks a fork of it would copy
        with ProcessPoolExecutor(max_workers=min(cores(), len(tasks)), mp_context=mp_context()) as pool:
            done = list(pool.map(_point, tasks))
    else:
        done = [_point(t) for t in tasks]
    by = {p.factor: p for p in done}
    reused = ""
    if own is not None:
        from certgen.simulate.engine import event_scenario

        by[own] = point_of(cert, own, lambda: event_scenario(analysis.loaded, cert, analysis.model))
        reused = f"; the row F = {own:g} is this certificate, with its own checks"
    return EventFront(points=[by[float(f)] for f in factors], h_star=h_star, h_star_from=how,
                      note="One certificate per bound factor F (design.bound_factor, objective min-bound, no "
                           f"proposed tau_a), each with every check at {FRONT_POINTS} points per grid{reused}; "
                           "communication over the standard scenario (docs/petc.md §5)")


def with_front(analysis: Analysis, factors: Sequence[float] = FRONT_FACTORS, parallel: bool = False) -> Analysis:
    """``analysis`` with ``sampling.front`` filled in (:func:`event_front`) and the front dropped from ``skipped``;
    unchanged when a sampled spec has no sampling section (its design failed: nothing to trade, and the reasons say
    why). Raises ValueError for a cascade."""
    from certgen.spec.schema import SampledSpec

    cert = analysis.certificate
    if not isinstance(analysis.loaded.spec, SampledSpec):
        raise ValueError("the front is the event rule's: it needs a sampled-output-feedback spec")
    if cert.sampling is None:
        return analysis
    front = event_front(analysis, factors, parallel)
    new = cert.model_copy(update={"sampling": cert.sampling.model_copy(update={"front": front}),
                                  "skipped": [x for x in cert.skipped if x != FRONT_ONLY]})
    return replace(analysis, certificate=new)
