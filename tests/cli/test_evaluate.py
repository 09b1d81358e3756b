"""`relplan evaluate`: heuristics against V* on rollout leaves, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

from testsupport import ROOT, TOOLBOX, runner

from relplan.cli import app

SMALL = ["--episodes", "1", "--rollouts", "30", "--per-state", "3", "--depth", "3"]


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def test_exact_is_perfect_and_none_is_off_by_v_star() -> None:
    r = invoke(
        "evaluate",
        TOOLBOX,
        "--heuristic",
        "exact",
        "--heuristic",
        "none",
        *SMALL,
        "--format",
        "json",
    )
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    exact, none = doc["heuristics"]
    assert exact["heuristic"] == "exact" and exact["all"]["rmse"] == 0.0
    assert doc["leaves"] == exact["live"]["leaves"] + exact["doomed"]["leaves"] > 0
    # V* of a live toolbox state is positive, so predicting 0 is pessimistic there
    assert none["live"]["bias"] < 0 and none["live"]["rmse"] >= -none["live"]["bias"]


def test_same_seed_same_table() -> None:
    a = invoke("evaluate", TOOLBOX, "--heuristic", "none", *SMALL, "--seed", "4")
    b = invoke("evaluate", TOOLBOX, "--heuristic", "none", *SMALL, "--seed", "4")
    assert a.exit_code == 0 and a.output == b.output and "rmse live" in a.output


def test_bad_input_is_a_clear_error() -> None:
    for args, words in (
        (["--heuristic", "ridge-X"], "--heuristic ridge-X"),
        (["--max-states", "10"], "state"),
        (["--data", "/no/such/data.jsonl"], "no such dataset file"),
        (["--depth", "150"], "every leaf ended within 150 decisions"),  # past the horizon
    ):
        r = invoke("evaluate", TOOLBOX, *SMALL, *args)
        assert r.exit_code == 1 and words in r.output and "Traceback" not in r.output


def test_data_of_another_domain_needs_force_as_the_error_says(tmp_path: Path) -> None:
    gripper = tmp_path / "gripper.jsonl"
    r = invoke("collect", str(ROOT / "domains" / "gripper.rules"), "-o", str(gripper), "-n", "10")
    assert r.exit_code == 0, r.output
    args = ["evaluate", TOOLBOX, "--heuristic", "ridge-F", "--data", str(gripper), *SMALL]
    r = invoke(*args)
    assert r.exit_code == 1 and "not from 'toolbox'" in r.output and "--force" in r.output
    r = invoke(*args, "--force", "--format", "json")
    assert r.exit_code == 0, r.output
    (h,) = json.loads(r.output)["heuristics"]
    assert h["heuristic"] == "ridge-F" and h["all"]["leaves"] > 0
