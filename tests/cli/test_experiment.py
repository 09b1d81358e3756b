"""`relplan experiment`: runs a config, prints the tables, resumes; bad input is an error."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from testsupport import ROOT, runner

from relplan.cli import app

SMOKE = ROOT / "experiments" / "smoke.toml"


def test_smoke_serial_then_resume(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = runner.invoke(app, ["experiment", str(SMOKE), "-o", str(out), "--executor", "serial"])
    assert res.exit_code == 0, res.output
    assert "planning runs, rollouts ignore dead ends" in res.output
    assert "planning runs, rollouts stop at dead ends" in res.output
    assert "fits (chosen λ)" in res.output
    assert (out / "summary.md").is_file() and (out / "runs.csv").is_file()
    assert (out / "figures" / "smoke-success.svg").is_file()
    n = len((out / "runs.jsonl").read_text().splitlines())
    res = runner.invoke(app, ["experiment", str(SMOKE), "-o", str(out), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    assert f"(0 computed, {n} reused" in res.output
    timing = json.loads((out / "timing.json").read_text())
    assert timing["planning"]["computed"] == 0


def test_bad_config_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        f'name = "b"\ndomain = "{ROOT / "domains" / "toolbox.rules"}"\n'
        "[planning]\nrollouts = [1]\nruns = 1\n"
    )
    res = runner.invoke(app, ["experiment", str(bad), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1
    assert "no [planners.NAME]" in res.output
    assert "Traceback" not in res.output
    res = runner.invoke(app, ["experiment", str(tmp_path / "missing.toml")])
    assert res.exit_code == 1 and "no such file" in res.output


def test_scheduler_without_dask_executor_is_an_error(tmp_path: Path) -> None:
    res = runner.invoke(
        app, ["experiment", str(SMOKE), "-o", str(tmp_path / "o"), "--scheduler", "tcp://x:1"]
    )
    assert res.exit_code == 1
    assert "--scheduler is only used with --executor dask" in res.output


def test_unreachable_scheduler_is_a_clear_error(tmp_path: Path) -> None:
    res = runner.invoke(
        app,
        [
            "experiment",
            str(SMOKE),
            "-o",
            str(tmp_path / "o"),
            "--executor",
            "dask",
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
    )
    assert res.exit_code == 1, res.output
    assert "cannot connect to the dask scheduler" in res.output


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and process groups")
def test_sigterm_shuts_the_worker_pool_down(tmp_path: Path) -> None:
    """SIGTERM ends a run like Ctrl-C: exit 130, and no worker process is left behind."""
    out = tmp_path / "out"
    config = str(ROOT / "experiments" / "thesis-planning.toml")
    cmd = [sys.executable, "-c", "from relplan.cli import main; main()", "experiment", config]
    proc = subprocess.Popen(
        [*cmd, "-o", str(out), "-q", "--jobs", "2"],
        start_new_session=True,  # its own process group: the workers can be found after
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)  # the run has started once it made its output folder
        assert proc.poll() is None, proc.communicate()[0]
        time.sleep(1.0)  # let the pool start its workers
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=120)
    except BaseException:
        _kill_group(proc.pid)  # do not leave a failed run's processes behind
        raise
    assert proc.returncode == 130, output
    assert "interrupted" in output and "Traceback" not in output
    for _ in range(100):  # the group is empty once every worker has exited
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        _kill_group(proc.pid)
        pytest.fail("worker processes outlived the run")


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass
