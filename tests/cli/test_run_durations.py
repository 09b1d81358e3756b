"""`relplan run FILE` with no planner options on a task with random durations: thts refuses
those, so the default falls back to uct (relplan.plan.defaults.default_for) and says so."""

from __future__ import annotations

import json
from pathlib import Path

from testsupport import StrictRunner, domain_task

from relplan.cli import app
from relplan.plan.defaults import DEFAULT, DEFAULT_RANDOM_DURATIONS, default_for

ROOT = Path(__file__).resolve().parents[2]
TOOLBOX_DURATIONS = ROOT / "domains" / "toolbox-durations.rules"
runner = StrictRunner()


def test_the_default_planner_of_a_random_duration_task_is_uct() -> None:
    assert default_for(domain_task(TOOLBOX_DURATIONS)) is DEFAULT_RANDOM_DURATIONS
    assert default_for(domain_task(ROOT / "domains" / "toolbox.rules")) is DEFAULT


def test_run_with_defaults_plans_a_random_duration_task() -> None:
    args = ["run", str(TOOLBOX_DURATIONS), "--episodes", "1", "--seed", "0", "--format", "json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "has random durations: the default planner is uct" in result.stderr
    report = json.loads(result.stdout)
    assert report["planner"] == "uct" and report["default_planner"] is True
    assert report["backup"] is None and report["heuristic"] == "hadd"


def test_time_limit_with_the_random_duration_default_is_a_clear_error() -> None:
    args = ["run", str(TOOLBOX_DURATIONS), "--episodes", "1", "--time-limit", "0.05"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert result.stderr.splitlines()[0].startswith("error: --time-limit is a thts option")
