"""certgen: certificates for cascade switched systems and event-triggered sampled-data control.

Implements Zhang & Tanwani, *ISS Lyapunov functions for cascade switched systems and sampled-data control*,
Automatica 105 (2019), with the errata listed in ``docs/derivations.md``. The command line (:mod:`certgen.cli`)
is a thin layer over this API::

    import certgen
    cert = certgen.analyze("specs/zhang_tanwani_2019.yaml")          # a path
    cert = certgen.analyze({"certgen": 1, "name": "m", ...})          # the YAML document as a dict
    cert = certgen.analyze(certgen.switched_linear([A1, A2]))         # numpy matrices (or python-control models)
    cert = certgen.analyze(certgen.sampled_loop([plant], K=[K], L=[L]))
    print(cert.verdict, cert.tau_a_bound)
    run = cert.simulate(t_final=20.0)                                 # the certified closed loop

Heavy modules load on first use, so ``import certgen`` stays cheap.
"""

from __future__ import annotations

import os as _os
from pathlib import Path
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: certgen's matrices have tens of rows, so threaded BLAS only adds synchronisation, and on a loaded 2-core
#: machine its spinning threads doubled an analysis (cascade_two_mode: 17.7 s -> 8.7 s with one thread). One
#: BLAS thread unless the variable is already set; it takes effect only when numpy is not imported yet (the
#: command line, a fresh interpreter). The grid engine's threads are separate (CERTGEN_GRID_THREADS).
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
for _var in BLAS_THREAD_VARS:
    _os.environ.setdefault(_var, "1")

if TYPE_CHECKING:
    from collections.abc import Mapping

    from certgen.pipeline.api import Analysis, Result
    from certgen.spec.schema import Spec

__all__ = ["__version__", "analyze", "analysis", "sampled_loop", "switched_linear"]


def __getattr__(name: str) -> Any:
    # the builders import numpy: loaded on first use, like the rest
    if name in ("sampled_loop", "switched_linear"):
        from certgen.spec import build

        return getattr(build, name)
    raise AttributeError(f"module 'certgen' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


def analyze(spec: str | Path | Mapping[str, Any] | Spec | Any, *, objective: str | None = None,
            points: int = 20_000, tau_a: float | None = None, compare: bool = True, full: bool = False,
            front: bool = False, cache: bool = False) -> Result:
    """Certify a spec given as a path, a dict (the YAML document; numpy arrays allowed), a ``Spec``, or
    python-control models without inputs (the modes of a plain switched linear system).

    Parameters
    ----------
    spec:
        The system (see the README's spec format; :func:`certgen.switched_linear` and
        :func:`certgen.sampled_loop` build the dict from matrices or python-control models).
    objective:
        Overrides ``design.objective``: ``lyapunov``, ``max-decay`` or ``min-bound``.
    points:
        Sampled points per grid check.
    tau_a:
        Overrides ``dwell.tau_a`` (is this ADT certified?).
    compare:
        Also compute the side-by-side bounds, brackets and the periodic baseline (never change the verdict).
    full:
        Also the sampled loop's comparisons that only price its design (``analyze --full``).
    front:
        Also the event rule's front of a sampled loop, one certificate per bound factor (``analyze --front``,
        :func:`certgen.pipeline.front.with_front`); in this process.
    cache:
        Take the certificate from the result cache when it holds the one of this spec under these options, after
        re-verifying its claims without a solver, and store a computed one (as the command line does unless
        ``--no-cache``; :mod:`certgen.pipeline.result_cache`). Off by default in the library.

    Returns
    -------
    certgen.pipeline.api.Result
        The certificate (``verdict``, ``tau_a_bound``, per-mode constants, checks); ``to_json()`` gives the JSON,
        ``simulate(...)`` runs the certified closed loop, ``report("md")`` renders the report, and a notebook
        shows the report.

    Raises
    ------
    certgen.errors.SpecError
        For a malformed spec (exit 2 on the command line).
    certgen.errors.NumericalError
        When a solver or numerical stage fails (exit 3).
    """
    from certgen.pipeline.api import Result

    return Result.of(analysis(spec, objective=objective, points=points, tau_a=tau_a, compare=compare, full=full,
                              front=front, cache=cache))


def analysis(spec: str | Path | Mapping[str, Any] | Spec | Any, *, objective: str | None = None, points: int = 20_000,
             tau_a: float | None = None, compare: bool = True, full: bool = False, front: bool = False,
             cache: bool = False) -> Analysis:
    """Like :func:`analyze`, but returns the :class:`certgen.pipeline.Analysis` (spec, Model, certificate).

    Raises ValueError when ``front`` is asked of a cascade, or ``full`` without ``compare``."""
    from certgen.pipeline.api import analyze_source
    from certgen.pipeline.options import Options

    if full and not compare:
        raise ValueError("full adds comparisons: it needs compare=True")
    out = analyze_source(spec, Options(objective=objective, points=points, tau_a=tau_a, compare=compare,
                                       full=full, cache=cache))
    if front:
        from certgen.pipeline.front import with_front

        out = with_front(out)
    return out
