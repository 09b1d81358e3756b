"""Grounding: counts on the thesis domain, substitutions, statics, reachability, limits."""

from __future__ import annotations

import time

import pytest
from testsupport import DOMAINS
from testsupport import load_task as task_of
from testsupport import task_from_text as task_from

from relplan.gen.toolbox_family import default_horizon, problem_text, whole_text
from relplan.ground import GroundingError, ground
from relplan.lang.load import load_text


def test_toolbox_counts() -> None:
    task = task_of(DOMAINS / "toolbox.rules")
    assert (task.n_facts, task.n_decisions, len(task.world_rules)) == (108, 40, 39)
    assert task.wait_index == 0 and task.decisions[0].name == "WAIT"
    assert task.decisions[1].name == "activate_grasping A1 Handle"
    assert task.goal_reachable and len(task.deadends) == 3  # the pairs of screw holders


def test_toolbox_horizon_grounds_to_the_same_task_without_dead_ends() -> None:
    """The planner compares the two index for index."""
    a = task_of(DOMAINS / "toolbox.rules")
    b = task_of(DOMAINS / "toolbox-horizon.rules")
    assert a.facts == b.facts
    assert a.decisions == b.decisions
    assert a.world_rules == b.world_rules
    assert (a.init, a.goal, a.reward_terms, a.terminates) == (
        b.init,
        b.goal,
        b.reward_terms,
        b.terminates,
    )
    assert a.options == b.options and b.options.horizon == 100
    assert a.deadends and not b.deadends


def test_family_3x3_is_toolbox_horizon() -> None:
    fam = task_from(whole_text(3, 3))
    tb = task_of(DOMAINS / "toolbox-horizon.rules")
    assert fam.facts == tb.facts and fam.decisions == tb.decisions
    assert fam.world_rules == tb.world_rules and fam.goal == tb.goal


def test_family_sizes_and_goal() -> None:
    task = task_from(whole_text(4, 5))
    # grasp 4x5, screw 4, release 4x5, fixing 4 agents x 5x4 ordered object pairs, WAIT
    assert task.n_decisions == 1 + 20 + 4 + 20 + 80
    assert [task.facts[f] for f in task.goal.pos] == [
        f"(fixed Handle Long{i})" for i in range(1, 5)
    ]
    assert task.options.horizon == default_horizon(4, 5) == 120
    with pytest.raises(ValueError, match="at least 3 agents"):
        problem_text(2, 3)


def test_committed_family_problem_matches_the_generator() -> None:
    committed = task_of(DOMAINS / "toolbox-family" / "toolbox-4x4.rules")
    generated = task_from(whole_text(4, 4))
    assert committed.facts == generated.facts and committed.decisions == generated.decisions


def test_family_24x24_grounds_within_limits() -> None:
    """Scale check (the benchmark times it; here only that it finishes and the counts)."""
    start = time.process_time()
    task = task_from(whole_text(24, 24))
    assert (task.n_facts, task.n_decisions, len(task.world_rules)) == (30096, 14425, 14424)
    assert time.process_time() - start < 60  # a generous bound: hangs, not speed


DISTINCT = """
domain distinct
types { t }
objects { A, B, C : t }
predicates { (pair t t) (mark t) }
DecisionRule link { X: t, Y: t { (pair X Y)! } { (pair X Y) } }
start { }
goal { (pair A B) }
"""


def test_substitutions_are_pairwise_distinct() -> None:
    task = task_from(DISTINCT)
    names = [d.name for d in task.decisions[1:]]
    assert len(names) == 6 and all(d.args[0] != d.args[1] for d in task.decisions[1:])
    assert "link A A" not in names


STATIC = """
domain statics
types { cell }
objects { C1, C2, C3, C4 : cell }
predicates { (adjacent cell cell) (at cell) (seen cell) }
DecisionRule move {
  X: cell, Y: cell
  { (at X) (adjacent X Y) }
  { (at X)! (at Y) }
}
start { (at C1) (adjacent C1 C2) (adjacent C2 C3) }
goal { (at C3) }
"""


def test_static_predicates_are_evaluated_and_unreachable_facts_dropped() -> None:
    task = task_from(STATIC)
    # `adjacent` never changes: it is no ground fact, it only selects substitutions.
    assert not any("adjacent" in f for f in task.facts)
    assert [d.name for d in task.decisions[1:]] == ["move C1 C2", "move C2 C3"]
    # C4 is never reached; `seen` is never added by anything.
    assert set(task.facts) == {"(at C1)", "(at C2)", "(at C3)"}


UNREACHABLE_GOAL = STATIC.replace("goal { (at C3) }", "goal { (at C4) }")


def test_unreachable_goal_is_flagged() -> None:
    assert not task_from(UNREACHABLE_GOAL).goal_reachable


NO_GOAL = STATIC.replace("goal { (at C3) }", "")
STATIC_GOAL = STATIC.replace("goal { (at C3) }", "goal { (adjacent C1 C2) }")


@pytest.mark.parametrize("engine", ["reference", "fast", "numba"])
def test_a_domain_without_a_goal_never_succeeds(engine: str) -> None:
    # RP116's promise: episodes end only at a dead end or the horizon. (An empty conjunction
    # holds everywhere: taken as the goal it ended every episode in success after one step.)
    from relplan.plan.episode import run_episodes
    from relplan.plan.exact import solve
    from relplan.plan.random_policy import RandomPlanner

    task = task_from(NO_GOAL)
    assert not task.goal.pos and not task.goal.neg and not task.goal_reachable
    summary = run_episodes(task, RandomPlanner(task), 5, seed=0, engine=engine)
    assert [e.truncated for e in summary.episodes] == [True] * 5
    assert solve(task, include_horizon=True).success_probability == 0.0
    # a goal that grounding finds always true (static) is another matter: it holds at once
    assert task_from(STATIC_GOAL).goal_reachable


def big_domain(objects: int) -> str:
    names = ", ".join(f"O{i}" for i in range(1, objects + 1))
    return f"""
domain big
types {{ obj }}
objects {{ {names} : obj }}
predicates {{ (p obj) (q obj) }}
DecisionRule huge {{
  A, B, C, D, E, F
  {{ (p A) (p B) (p C) (p D) (p E) (p F) }}
  {{ (q A) }}
}}
start {{ (p O1) }}
goal {{ (q O1) }}
"""


def test_too_many_groundings_is_rp301_naming_rule_and_domains() -> None:
    result = load_text(big_domain(30))
    assert result.ok
    with pytest.raises(GroundingError) as info:
        ground(result.domain)
    d = info.value.diagnostic
    assert d.code == "RP301" and d.is_error
    assert "huge" in d.message and "729,000,000" in d.message and "A: 30 objects" in d.message
    assert "--max-groundings" in d.hint
    # The estimate is checked before anything is enumerated, and the limit is adjustable.
    with pytest.raises(GroundingError):
        task_from(big_domain(4), max_groundings=4**6 - 1)
    assert task_from(big_domain(4), max_groundings=4**6).n_decisions == 1
