"""`relplan run --planner thts`: reports, determinism, and bad budgets as clear errors."""

from __future__ import annotations

import json

import pytest
from testsupport import TOOLBOX, runner

from relplan.cli import app


def _run(args: list[str]):
    return runner.invoke(app, ["run", TOOLBOX, "--planner", "thts", *args], catch_exceptions=False)


def _json(args: list[str]) -> dict:
    result = _run([*args, "--format", "json", "-q"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    report.pop("seconds_per_decision")
    for e in report["episodes"]:
        e.pop("seconds")
    return report


def test_thts_runs_and_same_seed_gives_same_numbers() -> None:
    args = ["--rollouts", "20", "--episodes", "2", "--seed", "3"]
    a = _json(args)
    assert a["planner"] == "thts" and a["rollouts"] == 20 and len(a["episodes"]) == 2
    assert a == _json(args)
    assert _json([*args[:-1], "4"]) != a
    assert _json([*args, "--backup", "maxuct"])["planner"] == "thts"


def test_time_limit_runs() -> None:
    result = _run(["--time-limit", "0.01", "--episodes", "1", "-q"])
    assert result.exit_code == 0, result.output
    assert "0.01 s/step" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rollouts", "0"], "error: --rollouts must be at least 1 (got 0)"),
        (["--time-limit", "0"], "error: --time-limit must be a positive number of seconds (got 0)"),
        (["--time-limit", "-1"], "error: --time-limit must be a positive number of seconds"),
        (
            ["--time-limit", "1e-9"],
            "error: time limit 1e-09 s is below the cost of one simulation on this task",
        ),
        (["--backup", "max"], "error: --backup max is mc's"),
        (["--init", "heuristic"], "error: init 'heuristic' needs a heuristic"),
        (["--engine", "reference"], "does not apply (use auto or numba)"),
        (["--init-visits", "0"], "error: init_visits must be at least 1 (got 0)"),
        (["--effort", "0"], "error: --effort must be at least 1 (got 0)"),
        (["--init-prior", "random"], "error: --init-prior is a thts option of --backup maxuct"),
    ],
)
def test_bad_budgets_and_options_are_clear_errors(args: list[str], message: str) -> None:
    result = _run(["--episodes", "1", *args])
    assert result.exit_code == 1, result.output
    assert message in " ".join(result.output.split())
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planner", "mc", "--time-limit", "0.1"], "error: --time-limit is a thts option"),
        (["--planner", "mc", "--backup", "maxuct"], "error: --backup maxuct is a thts backup"),
        (["--planner", "uct", "--init", "heuristic"], "error: --init and --init-visits are thts"),
        (["--planner", "mc", "--effort", "1000"], "error: --effort is a thts option"),
        (["--planner", "uct", "--init-prior", "all"], "error: --init-prior is a thts option"),
    ],
)
def test_thts_options_on_other_planners(args: list[str], message: str) -> None:
    result = runner.invoke(app, ["run", TOOLBOX, "--episodes", "1", *args], catch_exceptions=False)
    assert result.exit_code == 1, result.output
    assert message in " ".join(result.output.split())
