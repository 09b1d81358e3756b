"""`relplan solve`: figures, JSON, the sampled trajectory and bad input."""

from __future__ import annotations

import json
from pathlib import Path

from testsupport import DOMAINS, runner

from relplan.cli import app


def test_toolbox_json_acceptance() -> None:
    result = runner.invoke(app, ["solve", str(DOMAINS / "toolbox.rules"), "--format", "json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["min_decisions"] == 13
    assert report["success_probability"] == 1.0
    for key in ("reachable_states", "expected_decisions", "expected_return"):
        assert key in report
    assert report["expected_return"] == 100 - report["expected_decisions"]
    trajectory = report["trajectory"]
    assert trajectory["success"]
    assert len(trajectory["decisions"]) >= 13
    assert trajectory["decisions"][0] == report["first_decision"]


def test_seed_makes_the_trajectory_reproducible() -> None:
    args = ["solve", str(DOMAINS / "toolbox.rules"), "--format", "json", "--seed", "4"]
    a = json.loads(runner.invoke(app, args).stdout)["trajectory"]
    b = json.loads(runner.invoke(app, args).stdout)["trajectory"]
    assert a == b


def test_text_output(tmp_path: Path) -> None:
    result = runner.invoke(app, ["solve", str(DOMAINS / "toolbox.rules")])
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "reachable states" in out
    assert "fewest decisions to the goal" in out and " 13\n" in out
    assert "optimal first decision: activate_grasping" in out
    assert "sampled optimal trajectory (seed 0)" in out


def test_with_horizon() -> None:
    args = ["solve", str(DOMAINS / "toolbox.rules"), "--format", "json", "--with-horizon"]
    report = json.loads(runner.invoke(app, args).stdout)
    assert report["horizon"] == 100
    assert report["min_decisions"] == 13


def test_too_many_states_exits_1() -> None:
    result = runner.invoke(app, ["solve", str(DOMAINS / "toolbox.rules"), "--max-states", "50"])
    assert result.exit_code == 1
    assert "more than 50 states" in result.stderr
    assert "--max-states" in result.stderr
    assert "Traceback" not in result.output


def test_bad_max_states_and_missing_file(tmp_path: Path) -> None:
    result = runner.invoke(app, ["solve", str(DOMAINS / "toolbox.rules"), "--max-states", "0"])
    assert result.exit_code == 1 and "--max-states" in result.stderr
    result = runner.invoke(app, ["solve", str(tmp_path / "nope.rules")])
    assert result.exit_code == 1


def test_chaining_loop_exits_1(tmp_path: Path) -> None:
    path = tmp_path / "loop.rules"
    path.write_text(
        """
        domain loop
        predicates { (a) (b) (go) }
        options { max_chaining = 5 }
        DecisionRule start { { (go) } { (go)! (a) } }
        Rule flip { { (a) } { (a)! (b) } }
        Rule flop { { (b) } { (b)! (a) } }
        start { (go) }
        goal { (a) (b) }
        """
    )
    result = runner.invoke(app, ["solve", str(path)])
    assert result.exit_code == 1
    assert "flip" in result.stderr or "flop" in result.stderr
    assert "Traceback" not in result.output


# No goal and no dead end: nothing ends an episode but the horizon, so with the horizon
# ignored every policy's return is -inf and no decision is better than another.
ENDLESS = """
domain endless
types { machine }
objects { M1 : machine }
predicates { (running machine) (broken machine) }
options { wait = on  discount = 1.0  horizon = 6 }
rewards { step_cost = 0  time_cost = 0  reward 1 { { (running M1) } } }
Rule wear { M: machine { (running M) } { (running M)! (broken M) } { } p=[.2 .8] }
DecisionRule mend { M: machine { (broken M) } { (broken M)! (running M) } }
start { (running M1) }
"""


def test_no_optimal_first_decision_when_every_return_is_minus_infinity(tmp_path: Path) -> None:
    path = tmp_path / "endless.rules"
    path.write_text(ENDLESS)
    text = runner.invoke(app, ["solve", str(path)])
    assert text.exit_code == 0, text.output
    assert "optimal first decision: none (every policy's return" in text.stdout
    assert "sampled optimal trajectory" not in text.stdout
    report = json.loads(runner.invoke(app, ["solve", str(path), "--format", "json"]).stdout)
    assert report["expected_return"] is None
    assert report["first_decision"] is None and report["trajectory"] is None
    # with the horizon the values are finite, and the decision and trajectory are named
    bounded = runner.invoke(app, ["solve", str(path), "--with-horizon"]).stdout
    assert "optimal first decision: WAIT" in bounded
    assert "sampled optimal trajectory (seed 0): 6 decisions" in bounded
