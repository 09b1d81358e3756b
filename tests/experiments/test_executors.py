"""The executors behind `--executor`: serial, local processes, Dask local cluster."""

from __future__ import annotations

import operator

import pytest

from relplan.experiments.executors import ExecutorError, SerialExecutor, make_executor


def test_serial_executor_delivers_results_and_errors() -> None:
    ex = SerialExecutor()
    assert ex.submit(operator.add, 2, 3).result() == 5
    failed = ex.submit(operator.truediv, 1, 0)
    assert isinstance(failed.exception(), ZeroDivisionError)
    ex.shutdown()
    with pytest.raises(RuntimeError):
        ex.submit(operator.add, 1, 1)


def test_jobs_one_is_serial_and_bad_arguments_are_errors() -> None:
    with make_executor("local", 1) as (ex, where):
        assert isinstance(ex, SerialExecutor) and "serial" in where
    with pytest.raises(ExecutorError, match="at least 1"), make_executor("local", 0):
        pass
    with pytest.raises(ExecutorError, match="only used with --executor dask"):
        with make_executor("local", 2, "tcp://127.0.0.1:8786"):
            pass


def test_local_processes_run_tasks() -> None:
    with make_executor("local", 2) as (ex, where):
        assert "2 workers" in where
        assert [f.result() for f in [ex.submit(pow, 2, k) for k in range(4)]] == [1, 2, 4, 8]


def test_dask_local_cluster_without_a_scheduler() -> None:
    pytest.importorskip("dask.distributed")
    with make_executor("dask", 1) as (ex, where):
        assert "LocalCluster" in where
        assert ex.submit(operator.mul, 6, 7).result() == 42
