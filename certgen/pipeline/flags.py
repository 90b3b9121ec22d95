"""Flags on certified claims that hold but are of little practical use (issue #17).

A certificate can be true and still useless: a dwell-time bound of 1e7 s on a loop whose slowest mode settles in a
second, or a decay rate a thousand times slower than the modes. The thresholds are relative to the spec's own
time scale, so they need no units:

* tau_slow = max over the modes (and the vertices of nonlinear enclosures) of 1 / min(-max Re eig(A), -max Re eig(F))
  on the cascade form (x, e): the slowest time constant of the unswitched modes;
* the bound is flagged above BOUND_FACTOR x tau_slow (a signal must then dwell about a thousand settling times);
* the certified decay rate a = min_p a_p is flagged below RATE_FACTOR / tau_slow.

The ISS gain needs no flag on the cascade default: it is capped at 1e3 x the max-decay design's (gain_cap).
"""

from __future__ import annotations

import math

import numpy as np

from certgen.model.core import Model
from certgen.numeric import fmt_down, fmt_up

BOUND_FACTOR = 1e3
RATE_FACTOR = 1e-3


def slowest_time_constant(model: Model) -> float | None:
    """max over modes and vertices of 1 / min(-max Re eig A, -max Re eig F); None when a vertex is not Hurwitz."""
    worst = 0.0
    for mode in model.modes:
        cm = getattr(mode, "cascade", mode)
        for k in ("A", "F"):
            for V in cm.vertices(k):
                r = -float(np.max(np.linalg.eigvals(V).real))
                if not r > 0:
                    return None
                worst = max(worst, 1.0 / r)
    return worst if worst > 0 else None


def trade_target(reference: float, factor: float, tau_slow: float | None) -> tuple[float, bool]:
    """The bound a design may reach when it trades bound for communication (README, "Which rule to implement";
    docs/derivations.md §8, "The target"), and whether the floor set it: ``factor`` x the reference bound, but never
    less than the slowest time constant of the modes. A bound below one settling time of the slowest mode restricts
    no switching an engineer would use, so a reference at rounding level (chi ~ 1, "switch at any rate") must not
    force a finer rule."""
    floor = tau_slow if tau_slow is not None and math.isfinite(tau_slow) else 0.0
    return max(factor * reference, floor), factor * reference < floor


def claim_flags(model: Model, tau_a_bound: float | None, rate: float | None, unit: str | None) -> list[str]:
    """The flags of one certificate (module docstring); empty when nothing is flagged."""
    tau = slowest_time_constant(model)
    if tau is None or not math.isfinite(tau):
        return []
    u = f" {unit}" if unit else ""
    out = []
    if tau_a_bound is not None and tau_a_bound > BOUND_FACTOR * tau:
        out.append(f"the bound tau_a > {fmt_up(tau_a_bound)}{u} is {tau_a_bound / tau:.3g} x the slowest time constant "
                   f"of the modes ({tau:.4g}{u}; flagged above {BOUND_FACTOR:g} x): the loop may switch only after "
                   f"about {tau_a_bound / tau:.3g} settling times")
    if rate is not None and rate > 0 and rate * tau < RATE_FACTOR:
        out.append(f"the certified decay rate {fmt_down(rate)}{'/' + unit if unit else ''} is {rate * tau:.3g} x the "
                   f"slowest mode's 1 / tau = {1 / tau:.4g} (flagged below {RATE_FACTOR:g} x): the estimate decays "
                   "far slower than the modes do")
    return out
