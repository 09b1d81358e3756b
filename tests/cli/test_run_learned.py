"""`relplan run FILE --heuristic LEARNED` on the default planner: the learned value mixed
with the default's relaxation (--learned-weight), and bad weights as clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from testsupport import TOOLBOX, runner

from relplan.cli import app


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("learned")
    data, base = d / "train.jsonl", d / "toolbox-F"
    r = invoke("collect", TOOLBOX, "-o", str(data), "-n", "30", "-e", "2", "--seed", "1", "-q")
    assert r.exit_code == 0, r.output
    assert invoke("fit", str(data), "-f", "F", "--lambda", "1", "-o", str(base)).exit_code == 0
    return base


def _run(model: Path, *args: str):
    return invoke(
        "run", TOOLBOX, "--heuristic", "ridge-F", "--model", str(model),
        "--rollouts", "10", "--episodes", "1", *args,
    )  # fmt: skip


def test_a_learned_heuristic_is_mixed_with_the_default_relaxation(model: Path) -> None:
    r = _run(model)
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "note: --heuristic ridge-F on the default planner: mixed with hadd" in text
    assert "V = 0.5·ridge-F + 0.5·hadd" in text
    assert "risk, 0.5·ridge-F + 0.5·hadd)" in text
    report = json.loads(_run(model, "--format", "json", "-q").stdout)
    assert report["learned_weight"] == 0.5 and report["depth"] == 0
    alone = json.loads(_run(model, "--learned-weight", "1", "--format", "json", "-q").stdout)
    assert alone["learned_weight"] == 1.0
    # a planner named: the learned value alone, as asked
    thts = json.loads(_run(model, "--planner", "thts", "--format", "json", "-q").stdout)
    assert thts["learned_weight"] is None


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--learned-weight", "1.5"], "error: --learned-weight must be between 0 and 1 (got 1.5)"),
        (["--learned-weight", "-0.1"], "error: --learned-weight must be between 0 and 1"),
        (
            ["--planner", "thts", "--learned-weight", "0.5"],
            "error: --learned-weight mixes a learned --heuristic with the default planner's "
            "relaxation",
        ),
    ],
)
def test_bad_weights_are_clear_errors(model: Path, args: list[str], message: str) -> None:
    r = _run(model, *args)
    assert r.exit_code == 1, r.output
    assert message in " ".join(r.output.split())
    assert "Traceback" not in r.output


def test_a_relaxation_heuristic_takes_no_weight() -> None:
    r = invoke("run", TOOLBOX, "--heuristic", "hff", "--learned-weight", "0.5", "-e", "1")
    assert r.exit_code == 1, r.output
    assert "--learned-weight mixes a learned --heuristic" in " ".join(r.output.split())
