"""Where experiment tasks run: all behind :class:`concurrent.futures.Executor`.

* ``serial``: in this process, one task after the other (``--jobs 1``; easiest to debug).
* ``local``: a :class:`~concurrent.futures.ProcessPoolExecutor` with ``--jobs`` workers
  (default: the number of cores). Workers are started with ``spawn`` so that they do not
  inherit the parent's threads, open files or matplotlib state.
* ``dask``: ``dask.distributed.Client(ADDR).get_executor()`` for a running scheduler
  (``--scheduler tcp://HOST:8786``), or a :class:`~dask.distributed.LocalCluster` with
  ``--jobs`` single-threaded worker processes when no address is given. Needs the optional
  extra ``relplan[dask]``. Workers need relplan installed and the domain file readable at
  the same path; datasets and models travel inside the tasks.

Results never depend on the executor: every task carries its own seed (see
:mod:`relplan.experiments.tasks`).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, Literal

from relplan.errors import RelplanError

ExecutorKind = Literal["serial", "local", "dask"]


class ExecutorError(RelplanError):
    pass


class SerialExecutor(Executor):
    """Runs each task when it is submitted, in the calling process."""

    def __init__(self) -> None:
        self._shutdown = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        if self._shutdown:
            raise RuntimeError("cannot submit after shutdown")
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, as a pool would
            if isinstance(exc, KeyboardInterrupt):
                raise
            future.set_exception(exc)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shutdown = True


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def make_executor(
    kind: ExecutorKind = "local", jobs: int | None = None, scheduler: str | None = None
) -> Iterator[tuple[Executor, str]]:
    """An executor and a one-line description of it; shut down (and clusters closed) on exit."""
    n = jobs if jobs is not None else default_jobs()
    if n < 1:
        raise ExecutorError(f"--jobs must be at least 1, got {n}")
    if scheduler is not None and kind != "dask":
        raise ExecutorError("--scheduler is only used with --executor dask")
    if kind == "serial" or (kind == "local" and n == 1):
        ex = SerialExecutor()
        try:
            yield ex, "serial (this process)"
        finally:
            ex.shutdown()
        return
    if kind == "local":
        with _single_threaded_children():
            pool = ProcessPoolExecutor(
                max_workers=n, mp_context=multiprocessing.get_context("spawn")
            )
            try:
                yield pool, f"local processes ({n} workers)"
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
        return
    if kind == "dask":
        with _single_threaded_children(), _dask_executor(n, scheduler) as pair:
            yield pair
        return
    raise ExecutorError(f"unknown executor {kind!r}", "use local, dask or serial")


# Thread pools of the numeric libraries. Each worker process is one job slot; letting
# every worker's BLAS start a thread per core as well would oversubscribe the machine.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Worker processes started in this block run their numeric libraries single-threaded
    (unless the user set the variables: their settings win)."""
    added = [v for v in _THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


@contextmanager
def _dask_executor(jobs: int, scheduler: str | None) -> Iterator[tuple[Executor, str]]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ExecutorError(
            "--executor dask needs dask.distributed, which is not installed",
            "pip install 'relplan[dask]'",
        ) from None
    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                host="127.0.0.1",
            )
            client = Client(cluster)
            where = f"dask LocalCluster ({jobs} workers)"
        else:
            client = Client(scheduler, timeout="10s")
            where = f"dask scheduler {scheduler}"
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise ExecutorError(
            f"cannot connect to the dask scheduler {scheduler}: {exc}",
            "start one with `dask scheduler` and workers with `dask worker ADDR`, or leave out "
            "--scheduler for a local cluster",
        ) from None
    try:
        yield client.get_executor(), where
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
