"""One executor layer for work that is independent point by point (``certgen sweep``, ``certgen validate``): in
this process, a local process pool, or a Dask distributed cluster.

* ``jobs = 1`` and no scheduler: in this process, in order.
* ``jobs > 1``: a local process pool (fork, after importing the stack once, so that each worker starts with it).
* ``scheduler = "local"``: a ``dask.distributed.LocalCluster`` with ``jobs`` worker processes of one thread each
  (Dask's nanny sets ``OMP_NUM_THREADS=1`` and its kin in every worker: one thread for BLAS);
  ``scheduler = "tcp://HOST:PORT"``: an existing cluster. Needs the optional extra ``certgen[dask]``.

Results come back in task order, whichever executor ran them, so the output does not depend on it. A task whose
worker died more often than the cluster's ``distributed.scheduler.allowed-failures`` (3 by default) comes back as
:data:`CRASHED` with the message, and the others carry on.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: the outcome of a task whose worker process died (Dask's KilledWorker)
CRASHED = "crashed"


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be used (not installed, unreachable): a usage error, not a crash."""


def map_ordered(fn: Callable[[T], R], tasks: Sequence[T], jobs: int = 1, scheduler: str | None = None,
                crashed: Callable[[T, str], R] | None = None) -> Iterator[R]:
    """``fn`` over ``tasks``, results in task order.

    Parameters
    ----------
    fn : callable
        A module-level function (workers import it by name) or a closure (Dask pickles it by value).
    tasks : sequence
        Its arguments, one per task.
    jobs : int
        Worker processes (1 without a scheduler: this process).
    scheduler : str, optional
        ``"local"`` or ``"tcp://HOST:PORT"`` (see the module docstring).
    crashed : callable, optional
        With Dask: the result to yield for a task whose worker died, from the task and the message; without it a
        KilledWorker propagates.

    Raises
    ------
    SchedulerError
        Dask is not installed or the scheduler cannot be reached.
    """
    if scheduler is not None:
        yield from _dask(fn, tasks, jobs, scheduler, crashed)
        return
    if jobs <= 1 or len(tasks) <= 1:
        yield from map(fn, tasks)
        return
    from concurrent.futures import ProcessPoolExecutor

    # the stack is imported once here, before the workers fork, so that each worker starts with it (about 1.5 s
    # of imports per worker otherwise); nothing has run yet in these modules, so no lock is held across the fork
    import casadi  # noqa: F401
    import cvxpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    import sympy  # noqa: F401

    import certgen.pipeline.api  # noqa: F401

    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
        yield from pool.map(fn, tasks)


def _dask(fn: Callable[[T], R], tasks: Sequence[T], jobs: int, scheduler: str,
          crashed: Callable[[T, str], R] | None) -> Iterator[R]:
    try:
        import distributed
    except ImportError:
        raise SchedulerError("--scheduler needs dask.distributed: pip install 'certgen[dask]'") from None
    # distributed is not typed for mypy --strict
    dist: Any = distributed
    Client, LocalCluster, KilledWorker = dist.Client, dist.LocalCluster, dist.KilledWorker
    cluster: Any = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        elif scheduler.startswith("tcp://"):
            client = Client(scheduler, timeout="10s")
        else:
            raise SchedulerError(f"--scheduler takes 'local' or tcp://HOST:PORT, got {scheduler!r}")
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise SchedulerError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    try:
        # pure=False: two equal tasks are two computations (a sweep never repeats a point, but a test may)
        futures = client.map(fn, list(tasks), pure=False)
        for task, fut in zip(tasks, futures, strict=True):
            try:
                yield fut.result()
            except KilledWorker as exc:
                if crashed is None:
                    raise
                yield crashed(task, f"its worker died more often than allowed ({exc})")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


__all__ = ["CRASHED", "SchedulerError", "map_ordered"]

