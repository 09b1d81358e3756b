"""`relplan run`: text and JSON reports, determinism, trace, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from testsupport import (
    CHAINING_LOOP,
    DOMAINS,
    NO_GOAL,
    TOOLBOX,
    load_task,
    near_optimal_steps,
    runner,
)

from relplan.cli import app


def _json(args: list[str]) -> dict:
    result = runner.invoke(app, ["run", *args, "--format", "json", "-q"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def _without_seconds(report: dict) -> dict:
    report = dict(report)
    report.pop("seconds_per_decision")
    report["episodes"] = [
        {k: v for k, v in e.items() if k != "seconds"} for e in report["episodes"]
    ]
    return report


def test_json_report_shape_and_figures() -> None:
    report = _json(
        [TOOLBOX, "--planner", "mc", "--rollouts", "20", "--episodes", "3", "--seed", "1"]
    )
    for key in ("episodes", "success_rate", "mean_steps", "sd_steps", "seconds_per_decision"):
        assert key in report
    assert len(report["episodes"]) == 3
    for e in report["episodes"]:
        assert set(e) >= {"success", "dead_end", "steps", "return", "seconds"}
        assert e["steps"] >= 1 and e["seconds"] >= 0
    ok = [e["steps"] for e in report["episodes"] if e["success"]]
    assert report["success_rate"] == pytest.approx(len(ok) / 3)
    if ok:
        assert report["mean_steps"] == pytest.approx(sum(ok) / len(ok))
    else:
        assert report["mean_steps"] is None
    assert report["planner"] == "mc" and report["rollouts"] == 20


def test_same_seed_same_numbers() -> None:
    args = [TOOLBOX, "--planner", "uct", "--rollouts", "6", "--episodes", "2", "--seed", "7"]
    assert _without_seconds(_json(args)) == _without_seconds(_json(args))
    other = _json([*args[:-1], "8"])
    assert _without_seconds(other) != _without_seconds(_json(args))


def test_text_report_and_trace() -> None:
    result = runner.invoke(
        app, ["run", TOOLBOX, "--planner", "random", "--episodes", "2", "--seed", "0", "--trace"]
    )
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "ep 0 step 0:" in out and "success rate" in out and "dead ends" in out
    assert "planning time / decision" in out


def test_json_trace_has_q_estimates() -> None:
    report = _json([TOOLBOX, "--planner", "mc", "--rollouts", "20", "--episodes", "1", "--trace"])
    trace = report["episodes"][0]["trace"]
    assert len(trace) == report["episodes"][0]["steps"]
    first = trace[0]
    assert first["step"] == 0 and first["action"] in first["actions"]
    visits = sum(a["visits"] for a in first["actions"].values())
    assert visits == 20


def test_exact_heuristic_run() -> None:
    pytest.importorskip("relplan.plan.exact")
    report = _json(
        [TOOLBOX, "--heuristic", "exact", "--depth", "1", "--backup", "mean",
         "--first-action", "round-robin", "--rollouts", "30", "--episodes", "3", "--seed", "2"]
    )  # fmt: skip
    assert report["success_rate"] == 1.0
    # within what an optimal planner gives over 3 episodes (13.56 + 3.29 * 1.03 / sqrt(3))
    least, most = near_optimal_steps(DOMAINS / "toolbox.rules", episodes=3)
    assert least <= report["mean_steps"] <= most


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--heuristic", "nonesuch"], "unknown heuristic 'nonesuch'"),
        (["--heuristic", "ridge-F", "--model", "/nonexistent/model.npz"], "no such model"),
        (["--planner", "mc", "--depth", "0"], "depth must be at least 1"),
        (["--planner", "uct", "--thesis-terminal"], "--thesis-terminal is an mc option"),
        (["--episodes", "0"], "--episodes must be at least 1"),
        (["--rollouts", "0"], "--rollouts must be at least 1"),
    ],
)
def test_bad_input_is_a_clear_error(args: list[str], message: str) -> None:
    # later flags override the defaults given first (click keeps the last value)
    result = runner.invoke(app, ["run", TOOLBOX, "--episodes", "1", "--rollouts", "5", *args])
    assert result.exit_code == 1, result.output
    assert message in result.output
    assert "Traceback" not in result.output


def test_missing_domain_file() -> None:
    result = runner.invoke(app, ["run", "/nonexistent/x.rules"])
    assert result.exit_code == 1
    assert "does not exist" in result.output


def test_chaining_loop_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "loop.rules"
    path.write_text(CHAINING_LOOP)
    result = runner.invoke(app, ["run", str(path), "--rollouts", "3", "--episodes", "1"])
    assert result.exit_code == 1
    assert "forward chaining did not reach a fixpoint" in result.output
    assert "Traceback" not in result.output


def test_explore_runs_random_actions() -> None:
    report = _json([TOOLBOX, "--rollouts", "5", "--episodes", "1", "--explore", "1.0", "--trace"])
    assert all(step["explored"] for step in report["episodes"][0]["trace"])


def test_relaxed_heuristic_run() -> None:
    report = _json(
        [TOOLBOX, "--planner", "mc", "--heuristic", "hff", "--rollouts", "20", "--episodes", "2"]
    )
    assert report["heuristic"] == "hff" and report["depth"] == 5
    assert report["success_rate"] == 1.0


def test_heuristic_that_does_not_apply_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "nogoal.rules"
    path.write_text(NO_GOAL)
    result = runner.invoke(
        app, ["run", str(path), "--heuristic", "hff", "--episodes", "1"], catch_exceptions=False
    )
    assert result.exit_code == 1, result.output
    assert (
        "heuristic 'hff' does not apply to task 'nogoal': the task has no goal literal, "
        "so there is no distance to estimate" in result.output
    )
    assert "give the task a goal { ... }, or use --heuristic none" in result.output
    assert "Traceback" not in result.output


def test_no_planner_option_runs_the_default_planner() -> None:
    from relplan.plan.defaults import DEFAULT

    report = _json([TOOLBOX, "--episodes", "2", "--rollouts", "20"])
    assert report["default_planner"] is True
    assert report["planner"] == DEFAULT.planner and report["backup"] == DEFAULT.backup
    assert report["heuristic"] == DEFAULT.heuristic and report["depth"] == DEFAULT.depth
    # the same as naming every option of the default
    explicit = [TOOLBOX, "--episodes", "2", "--rollouts", "20", "--planner", DEFAULT.planner]
    explicit += ["--backup", DEFAULT.backup] if DEFAULT.backup else []
    if DEFAULT.heuristic != "none":
        explicit += ["--heuristic", DEFAULT.heuristic, "--depth", str(DEFAULT.depth)]
    if DEFAULT.planner == "mc":
        explicit += ["--first-action", DEFAULT.first_action]
        if DEFAULT.rollout_horizon is not None:
            explicit += ["--rollout-horizon", str(DEFAULT.rollout_horizon)]
    if DEFAULT.init != "none":
        explicit += ["--init", DEFAULT.init]
    explicit += ["--risk"] if DEFAULT.risk else []
    named = _json(explicit)
    assert named["default_planner"] is False
    assert _without_seconds(named) | {"default_planner": True} == _without_seconds(report)


def test_the_default_budget_follows_the_task_s_size() -> None:
    from relplan.plan.defaults import DEFAULT
    from relplan.plan.thts import THTSOptions

    report = _json([TOOLBOX, "--episodes", "1"])
    decisions = load_task(Path(TOOLBOX)).n_decisions
    budget = THTSOptions(rollouts=DEFAULT.rollouts, effort=DEFAULT.effort).trials_for(decisions)
    assert report["effort"] == DEFAULT.effort and report["rollouts"] == budget > DEFAULT.rollouts
    # --rollouts fixes it
    fixed = _json([TOOLBOX, "--episodes", "1", "--rollouts", str(DEFAULT.rollouts)])
    assert fixed["effort"] is None and fixed["rollouts"] == DEFAULT.rollouts
    # the same as naming the effort on thts
    explicit = [TOOLBOX, "--episodes", "1", "--planner", "thts", "--backup", str(DEFAULT.backup)]
    explicit += ["--heuristic", DEFAULT.heuristic, "--depth", str(DEFAULT.depth)]
    explicit += ["--init", DEFAULT.init, "--risk", "--rollouts", str(DEFAULT.rollouts)]
    explicit += ["--effort", str(DEFAULT.effort)]
    named = _json(explicit)
    assert _without_seconds(named) | {"default_planner": True} == _without_seconds(report)


def test_risk_is_a_thts_option() -> None:
    result = runner.invoke(
        app,
        ["run", TOOLBOX, "--planner", "mc", "--risk", "--episodes", "1"],
        catch_exceptions=False,
    )
    assert result.exit_code != 0
    assert "--risk is a thts option" in result.output
    assert "Traceback" not in result.output


def test_planner_mc_is_the_thesis_planner() -> None:
    args = [TOOLBOX, "--planner", "mc", "--rollouts", "20", "--episodes", "2", "--seed", "3"]
    report = _json(args)
    assert report["default_planner"] is False and report["backup"] is None
    thesis = _json([*args, "--backup", "max", "--first-action", "random"])
    assert _without_seconds(thesis) | {"backup": None} == _without_seconds(report)


def test_a_heuristic_on_top_of_the_default_planner() -> None:
    report = _json([TOOLBOX, "--heuristic", "hadd", "--rollouts", "20", "--episodes", "1"])
    assert report["default_planner"] is True and report["heuristic"] == "hadd"


def test_default_heuristic_that_does_not_apply_falls_back(tmp_path: Path) -> None:
    from relplan.plan.defaults import DEFAULT

    if DEFAULT.heuristic == "none":
        pytest.skip("the default planner uses no heuristic")
    path = tmp_path / "nogoal.rules"
    path.write_text(NO_GOAL)
    result = runner.invoke(
        app, ["run", str(path), "--episodes", "1", "--rollouts", "5"], catch_exceptions=False
    )
    assert result.exit_code == 0, result.output
    assert (
        f"note: the default heuristic {DEFAULT.heuristic} does not apply to this task "
        f"(heuristic '{DEFAULT.heuristic}' does not apply to task 'nogoal': the task has no "
        "goal literal, so there is no distance to estimate); planning without a heuristic"
    ) in " ".join(result.output.split())
