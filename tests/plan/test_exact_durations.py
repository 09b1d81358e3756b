"""The exact solver on random durations: discrete ones solved exactly (timers in the
state), continuous ones refused with a clear error, expected time beside decisions."""

from __future__ import annotations

import pytest
from testsupport import DOMAINS

from relplan.ground import ground
from relplan.ground.durations import Distribution, joint_lengths
from relplan.lang import load_text
from relplan.plan.exact import SolverError, solve

# Two activities must both run to their end: `a` takes 2, `b` takes 1, 2 or 3 with
# probabilities .2/.3/.5. Costs: 1 per decision, 1 per time unit; goal 10.
TWO_JOBS = """\
domain twojobs
types { job }
objects { J : job }
predicates { (done_a) (done_b) (started_a) (started_b) }
activities { (a) (b) }
options { wait = on }
rewards {
  goal = 10
  step_cost = 1
  time_cost = 1
}
DecisionRule start_a {
  { (started_a)! }
  { (a)=2.0 (started_a) }
}
DecisionRule start_b {
  { (started_b)! }
  { (b)=discrete(1.0 2.0 3.0 p=[.2 .3 .5]) (started_b) }
}
Rule end_a {
  { (Terminate a) }
  { (Terminate a)! (a)! (done_a) }
}
Rule end_b {
  { (Terminate b) }
  { (Terminate b)! (b)! (done_b) }
}
start { }
goal { (done_a) (done_b) }
"""


def _task(text: str, name: str = "t.rules"):
    result = load_text(text, name)
    assert result.ok, [d.headline() for d in result.errors]
    return ground(result.domain)


def test_expected_decisions_and_time_equal_the_hand_computed_values() -> None:
    """By hand: the best policy starts both jobs, then WAITs. If b takes 2 both end in one
    WAIT (3 decisions, time 2); if b takes 1 or 3 they end in two WAITs (4 decisions;
    time 2 or 3). Expected decisions .2*4 + .3*3 + .5*4 = 3.7, expected time
    .2*2 + .3*2 + .5*3 = 2.5, expected return 10 - 3.7 - 2.5 = 3.8. (Starting b, seeing its
    length and then starting a is never better: a then ends later.)"""
    sol = solve(_task(TWO_JOBS))
    assert sol.success_probability == pytest.approx(1.0)
    assert sol.min_decisions == 3
    assert sol.expected_decisions == pytest.approx(3.7, abs=1e-9)
    assert sol.policy_expected_decisions == pytest.approx(3.7, abs=1e-9)
    assert sol.policy_expected_time == pytest.approx(2.5, abs=1e-9)
    assert sol.expected_return == pytest.approx(3.8, abs=1e-9)
    report = sol.to_json()
    assert report["policy"]["expected_time"] == pytest.approx(2.5, abs=1e-9)


def test_the_same_mean_as_a_fixed_length_gives_other_figures() -> None:
    """b fixed at its mean 2.3: the jobs never end together, so 4 decisions and time 2.3:
    the spread, not only the mean, sets the figures above."""
    fixed = TWO_JOBS.replace("(b)=discrete(1.0 2.0 3.0 p=[.2 .3 .5])", "(b)=2.3")
    sol = solve(_task(fixed))
    assert sol.policy_expected_decisions == pytest.approx(4.0)
    assert sol.policy_expected_time == pytest.approx(2.3)


def test_courier_takes_the_back_road_because_of_the_spread() -> None:
    task = _task((DOMAINS / "courier-deadline.rules").read_text(), "courier-deadline.rules")
    sol = solve(task)
    assert task.decisions[sol.first_decision()].name == "take_backroad V"
    assert sol.expected_return == pytest.approx(94.0)
    assert sol.policy_expected_time == pytest.approx(4.0)
    assert sol.policy_expected_decisions == pytest.approx(2.0)
    # the highway's value (0.8 * 97 + 0.2 * -108 = 56) is the other decision's Q
    q = sol.q_values(sol.start_state())
    highway = task.decision_index("take_highway V")
    assert q[highway] == pytest.approx(56.0)
    # the same mean (2.6) with a small spread: never late, and the highway wins
    text = (DOMAINS / "courier-deadline.rules").read_text()
    narrow = text.replace("discrete(1.0 9.0 p=[.8 .2])", "discrete(2.0 3.2 p=[.5 .5])")
    assert narrow != text
    task2 = _task(narrow, "narrow.rules")
    sol2 = solve(task2)
    assert task2.decisions[sol2.first_decision()].name == "take_highway V"
    assert sol2.expected_return == pytest.approx(0.5 * 96 + 0.5 * 94.8)


def test_continuous_durations_are_refused_with_what_why_and_what_to_do() -> None:
    text = TWO_JOBS.replace("discrete(1.0 2.0 3.0 p=[.2 .3 .5])", "uniform(1.0 3.0)")
    with pytest.raises(SolverError) as exc:
        solve(_task(text))
    assert "continuous durations (uniform(1.0 3.0))" in exc.value.message
    assert "cannot be enumerated" in exc.value.message
    assert "discretise" in exc.value.hint and "--planner mc" in exc.value.hint


def test_two_starts_of_one_activity_share_a_uniform_and_the_longest_wins() -> None:
    """By hand: u < .25 gives max(1, 2) = 2; .25 <= u < .5 max(1, 4) = 4; u >= .5
    max(3, 4) = 4; with a fixed start of 3.5 beside them the 2 becomes 3.5."""
    d1 = Distribution("discrete", (1.0, 3.0), (0.5, 0.5))
    d2 = Distribution("discrete", (2.0, 4.0), (0.25, 0.75))
    assert joint_lengths([d1, d2]) == [(0.25, 2.0), (0.75, 4.0)]
    assert joint_lengths([d1, d2], fixed=3.5) == [(0.25, 3.5), (0.75, 4.0)]
    assert joint_lengths([d1]) == [(0.5, 1.0), (0.5, 3.0)]


def test_a_random_start_state_timer_is_enumerated() -> None:
    """`(b)` already running at the start with 1 or 3 units left (.5 each) and `a` started by
    the first decision: E[time] = .5 * 2 + .5 * 3 = 2.5."""
    text = TWO_JOBS.replace("start { }", "start { (started_b) (b)=discrete(1.0 3.0) }")
    sol = solve(_task(text))
    assert len(sol.space.initial) == 2
    assert sol.policy_expected_time == pytest.approx(2.5)
