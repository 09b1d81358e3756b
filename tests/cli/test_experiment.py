"""`relplan experiment`: runs a config, prints the tables, resumes; bad input is an error."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from relplan.cli import app

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "experiments" / "smoke.toml"
runner = CliRunner()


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
