"""certgen: certificates for cascade switched systems and event-triggered sampled-data control.

Implements Zhang & Tanwani, *ISS Lyapunov functions for cascade switched systems and sampled-data control*,
Automatica 105 (2019), with the errata listed in ``docs/derivations.md``. The command line (:mod:`certgen.cli`)
is a thin layer over this API::

    import certgen
    cert = certgen.analyze("specs/zhang_tanwani_2019.yaml")          # a path
    cert = certgen.analyze({"certgen": 1, "name": "m", ...})          # the YAML document as a dict
    print(cert.verdict, cert.tau_a_bound)

Heavy modules load on first use, so ``import certgen`` stays cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from collections.abc import Mapping

    from certgen.certificate import Certificate
    from certgen.pipeline.api import Analysis
    from certgen.spec.schema import Spec

__all__ = ["__version__", "analyze", "analysis"]


def analyze(spec: str | Path | Mapping[str, Any] | Spec, *, objective: str | None = None, points: int = 20_000,
            tau_a: float | None = None, compare: bool = True) -> Certificate:
    """Certify a spec given as a path, a dict (the YAML document; numpy arrays allowed) or a ``Spec``.

    Parameters
    ----------
    spec:
        The system (see the README's spec format).
    objective:
        Overrides ``design.objective``: ``lyapunov``, ``max-decay`` or ``min-bound``.
    points:
        Sampled points per grid check.
    tau_a:
        Overrides ``dwell.tau_a`` (is this ADT certified?).
    compare:
        Also compute the side-by-side bounds, brackets and the periodic baseline (never change the verdict).

    Returns
    -------
    Certificate
        The certificate (``verdict``, ``tau_a_bound``, per-mode constants, checks); ``to_json()`` gives the JSON.

    Raises
    ------
    certgen.errors.SpecError
        For a malformed spec (exit 2 on the command line).
    certgen.errors.NumericalError
        When a solver or numerical stage fails (exit 3).
    """
    return analysis(spec, objective=objective, points=points, tau_a=tau_a, compare=compare).certificate


def analysis(spec: str | Path | Mapping[str, Any] | Spec, *, objective: str | None = None, points: int = 20_000,
             tau_a: float | None = None, compare: bool = True) -> Analysis:
    """Like :func:`analyze`, but returns the :class:`certgen.pipeline.Analysis` (spec, Model, certificate)."""
    from certgen.pipeline.api import analyze_source
    from certgen.pipeline.options import Options

    return analyze_source(spec, Options(objective=objective, points=points, tau_a=tau_a, compare=compare))
