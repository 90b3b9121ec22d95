"""Background work inside one analysis: a deterministic task in a spawned process beside the main one (the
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


class Background:
    """``fn(arg)`` in one spawned process when :func:`parallel_allowed`, else at :meth:`result` in this process.

    Spawn, not fork: a solver or BLAS thread of the parent may hold a lock a forked child would inherit. ``fn``
    must be deterministic, so that the answer does not depend on where it ran; :meth:`result` runs ``local()``
    here when there is no child or the child died (memory, a signal).
    """

    def __init__(self, fn: Callable[[Any], Any], arg: Any, parallel: bool, worker: Worker | None = None) -> None:
        from concurrent.futures import Future, ProcessPoolExecutor

        self._future: Future[Any] | None = None
        # a process started ahead (its imports and warm-up ran beside the caller) is this task's now
        self._pool: ProcessPoolExecutor | None = worker.take() if worker is not None else None
        try:
            if self._pool is None and parallel_allowed(parallel):
                import multiprocessing

                self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
            if self._pool is not None:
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


#: the stop event of this process when it is a :class:`Worker`'s (set by its initializer)
_STOP: Any = None


def _install_stop(event: Any) -> None:
    global _STOP
    _STOP = event


def stop_requested() -> bool:
    """In a :class:`Worker`'s process: whether the caller has asked its warm-up task to stop (it wants the task
    proper to start). False elsewhere."""
    return _STOP is not None and bool(_STOP.is_set())


class Worker:
    """One spawned process started ahead of its task, running a warm-up first: its imports and the warm-up (which
    may fill this process's memos, never change an answer) use a core the caller leaves idle. The task proper is
    handed over with ``Background(..., worker=w)``, which first sets the stop event that the warm-up polls
    (:func:`stop_requested`), so that the task waits at most one warm-up step. Nothing starts unless
    :func:`parallel_allowed`."""

    def __init__(self, warm: Callable[[Any], Any], arg: Any, parallel: bool) -> None:
        from concurrent.futures import ProcessPoolExecutor

        self._pool: ProcessPoolExecutor | None = None
        self._stop: Any = None
        if parallel_allowed(parallel):
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            try:
                self._stop = ctx.Event()
                self._pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_install_stop,
                                                 initargs=(self._stop,))
                self._pool.submit(warm, arg)
            except (OSError, RuntimeError):
                self._pool = None

    def take(self) -> Any:
        """The process's pool, its warm-up told to stop; None when there is none (or it was taken)."""
        pool, self._pool = self._pool, None
        if self._stop is not None:
            self._stop.set()
        return pool

    def cancel(self) -> None:
        """Release the process when no task comes."""
        pool = self.take()
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
