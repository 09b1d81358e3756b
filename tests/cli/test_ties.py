"""`--ties first|random` on run, collect and evaluate: the rule reaches the mc planner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from testsupport import DOMAINS, TOOLBOX, domain_task, runner

from relplan.cli import app
from relplan.learn.dataset import read_dataset
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import TIE_TOLERANCE

# few rollouts that ignore dead ends: most steps see no rollout reach the goal, so every
# tried action ties and the rule decides
FEW = ["--planner", "mc", "--rollouts", "8", "--no-rollout-dead-ends", "--seed", "2"]


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _first_tied(actions: dict[str, dict]) -> str:
    """The first action (in decision-index order) among the tried ones at the max Q."""
    tried = {name: a["q"] for name, a in actions.items() if a["visits"] > 0}
    top = max(tried.values())
    return next(n for n, q in tried.items() if q >= top - TIE_TOLERANCE * max(1.0, abs(top)))


def _trace(ties: str) -> list[dict]:
    r = invoke(
        "run", TOOLBOX, *FEW, "--episodes", "3", "--ties", ties, "--trace", "-q", "--format", "json"
    )
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    assert report["ties"] == ties
    return [step for ep in report["episodes"] for step in ep["trace"]]


def test_run_ties_first_takes_the_first_maximum() -> None:
    first = _trace("first")
    assert all(step["action"] == _first_tied(step["actions"]) for step in first)
    rand = _trace("random")
    assert any(step["action"] != _first_tied(step["actions"]) for step in rand)


@pytest.mark.parametrize("planner", ["uct", "random", "thts"])
def test_ties_is_an_mc_option(planner: str) -> None:
    r = invoke(
        "run",
        TOOLBOX,
        "--planner",
        planner,
        "--ties",
        "first",
        "--episodes",
        "1",
        "--rollouts",
        "4",
    )
    assert r.exit_code == 1
    assert r.stderr.strip() == "error: --ties is an mc option"


def test_an_unknown_rule_is_a_usage_error() -> None:
    r = invoke("run", TOOLBOX, "--ties", "lowest")
    assert r.exit_code == 2
    assert "Invalid value for '--ties'" in r.output and "'lowest' is not one of" in r.output


def test_help_says_which_rule_the_original_used() -> None:
    for command in ("run", "collect", "evaluate"):
        r = invoke(command, "--help")
        text = " ".join(r.output.replace("│", " ").split())
        assert "The C++ original (rai's FOL_World with a flat MC driver) took the first" in text


def test_collect_records_the_first_maximum(tmp_path: Path) -> None:
    taken = {}
    for ties in ("first", "random"):
        out = tmp_path / f"{ties}.jsonl"
        args = ["-o", str(out), "-n", "4", "-e", "4", "--seed", "2", "--ties", ties, "-q"]
        r = invoke("collect", TOOLBOX, *args)
        assert r.exit_code == 0, r.output
        taken[ties] = [
            (
                rec.taken,
                _first_tied({a.action: {"q": a.best, "visits": a.rollouts} for a in rec.actions}),
            )
            for rec in read_dataset(out).records
            if rec.actions
        ]
    assert all(t == f for t, f in taken["first"])
    assert any(t != f for t, f in taken["random"])


def test_evaluate_plans_its_start_states_with_the_rule() -> None:
    task = domain_task(DOMAINS / "toolbox.rules")
    for ties in ("first", "random"):
        r = invoke(
            "evaluate",
            TOOLBOX,
            "--heuristic",
            "exact",
            "--episodes",
            "1",
            "-n",
            "8",
            "--per-state",
            "2",
            "--ties",
            ties,
            "--format",
            "json",
        )
        assert r.exit_code == 0, r.output
        planner = MCPlanner(task, MCOptions(rollouts=8, ties=ties))
        episode = run_episode(task, planner, 0, 0, keep_records=True)
        assert json.loads(r.stdout)["starts"] == len(episode.records)
