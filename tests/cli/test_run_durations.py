"""`relplan run FILE` with no planner options on a task with random durations: the same
default as every other task (thts, relplan.plan.defaults.DEFAULT), no note, and
`--time-limit` works there as on any thts run."""

from __future__ import annotations

import json

from testsupport import DOMAINS, StrictRunner

from relplan.cli import app

runner = StrictRunner()


def _run(name: str, *extra: str) -> tuple[dict, str]:
    args = ["run", str(DOMAINS / name), "--seed", "0", "--format", "json", *extra]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), result.stderr


def test_run_with_defaults_plans_a_random_duration_task_with_thts() -> None:
    report, stderr = _run("toolbox-durations.rules", "--episodes", "1")
    assert report["planner"] == "thts" and report["default_planner"] is True
    assert report["backup"] == "maxuct" and report["heuristic"] == "hadd"
    assert "random durations" not in stderr  # no fallback, nothing to say
    assert report["success_rate"] == 1.0


def test_time_limit_works_on_a_random_duration_task() -> None:
    """courier-deadline's optimum takes the back road (return 94, 2 decisions); 50 ms of
    search per decision find it (the highway is worth about 56)."""
    report, _ = _run("courier-deadline.rules", "--episodes", "2", "--time-limit", "0.05")
    assert report["planner"] == "thts" and report["time_limit"] == 0.05
    assert [e["return"] for e in report["episodes"]] == [94.0, 94.0]
