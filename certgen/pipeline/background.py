"""Background work inside one analysis: a deterministic task in a child process beside the main one (the
recommended rule's search, the event rule's standard scenario), or in this process when that is not allowed.

Apart from :mod:`certgen.pipeline.executor` (work over many specs or points) because that one imports the whole
stack before forking, and the analysis stages must not import it back.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: ``CERTGEN_PARALLEL=0`` keeps an analysis in one process (``make test``, whose workers already use every core)
PARALLEL_ENV = "CERTGEN_PARALLEL"


def parallel_allowed(asked: bool) -> bool:
    """Whether an analysis may start background processes: asked for (the command line does), not turned off by
    :data:`PARALLEL_ENV`, and at least two cores available to this process."""
    import os

    if not asked or os.environ.get(PARALLEL_ENV, "") == "0":
        return False
    return cores() >= 2


def cores() -> int:
    """The CPUs this process may use."""
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


#: what a background task needs, imported once by the fork server, so that every child starts with it
PRELOAD = ("certgen.pipeline.sampled", "certgen.pipeline.rules", "certgen.bounds.sampled_mdt",
           "certgen.simulate.engine", "cvxpy", "casadi", "sympy", "scipy.linalg")


def mp_context() -> Any:
    """The forkserver start method with :data:`PRELOAD`: each child is forked from a server process that imported
    the stack once and has run nothing else (no solver or BLAS work, so no lock a fork could inherit held), where a
    spawned child (the start method before stop 32) imported it again (about 1.5 s of CPU each, measured on the
    paper's example)."""
    import multiprocessing

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(PRELOAD))
    return ctx


def prestart(parallel: bool) -> None:
    """Start the fork server now, when background processes may run, so that its imports overlap the caller's
    first stage instead of delaying the first child."""
    if parallel_allowed(parallel):
        try:
            mp_context()
            from multiprocessing import forkserver

            forkserver.ensure_running()
        except (OSError, RuntimeError, ValueError):
            pass  # the first child starts it, or fails and its task runs here


class Background:
    """``fn(arg)`` in one child process when :func:`parallel_allowed`, else at :meth:`result` in this process.

    Forked from a fork server (:func:`mp_context`), not from this process: a solver or BLAS thread of this process
    may hold a lock a forked child would inherit. ``fn`` must be deterministic, so that the answer does not
    depend on where it ran; :meth:`result` runs ``local()`` here when there is no child or the child died
    (memory, a signal).
    """

    def __init__(self, fn: Callable[[Any], Any], arg: Any, parallel: bool) -> None:
        from concurrent.futures import Future, ProcessPoolExecutor

        self._pool: ProcessPoolExecutor | None = None
        self._future: Future[Any] | None = None
        if parallel_allowed(parallel):
            try:
                self._pool = ProcessPoolExecutor(max_workers=1, mp_context=mp_context())
                self._future = self._pool.submit(fn, arg)
            except (OSError, RuntimeError):
                self._future = None

    def result(self, local: Callable[[], Any]) -> Any:
        """The child's answer, or ``local()`` when there is none."""
        from concurrent.futures.process import BrokenProcessPool

        if self._future is not None:
            try:
                return self._future.result()
            except (BrokenProcessPool, OSError, EOFError):
                pass
            finally:
                self.cancel(wait=True)
        return local()

    def cancel(self, wait: bool = False) -> None:
        """Stop waiting for the child (its answer is no longer wanted) and release the pool; ``wait`` joins it."""
        if self._pool is not None:
            self._future = None
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None
