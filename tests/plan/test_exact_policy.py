"""The exact solver's optimal policy as a planner (relplan.plan.exact_policy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from testsupport import task_from_text

from relplan.gen.random_tasks import random_task
from relplan.plan.episode import run_episode, run_episodes
from relplan.plan.exact import solve
from relplan.plan.exact_policy import ExactPolicyPlanner


@pytest.fixture(scope="module")
def luck():
    # random task 514: 55 states, and the optimum itself succeeds only 0.585 of the time
    task = task_from_text(random_task(514), "random-514.rules")
    return task, solve(task, include_horizon=True)


def test_plays_the_optimal_decisions_and_succeeds_as_often_as_p_star(luck):
    task, sol = luck
    planner = ExactPolicyPlanner(task, sol)
    result = run_episode(task, planner, seed=0, episode=0)
    for rec in result.records:
        assert rec.action == sol.best_decision(rec.state)
        q = sol.q_values(rec.state)
        assert rec.decision.q[rec.action] == pytest.approx(max(q.values()))
    n = 300
    rate = run_episodes(task, planner, n, seed=0).success_rate
    p = sol.success_probability
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / n)


def test_the_same_episodes_meet_the_same_world(luck):
    # the world's draws are keyed by (seed, episode), not by the planner: two runs of the
    # optimal policy with different planner generators give the same episodes
    task, sol = luck
    a = run_episodes(task, ExactPolicyPlanner(task, sol), 20, seed=4)
    b = run_episodes(task, ExactPolicyPlanner(task, sol), 20, seed=4)
    assert [e.success for e in a.episodes] == [e.success for e in b.episodes]
    c = run_episodes(task, ExactPolicyPlanner(task, sol), 20, seed=5)
    assert [e.steps for e in a.episodes] != [e.steps for e in c.episodes]


def test_needs_a_solution_within_the_horizon(luck):
    task, _ = luck
    with pytest.raises(ValueError, match="within the horizon"):
        ExactPolicyPlanner(task, solve(task, include_horizon=False))


def test_solves_the_task_itself_when_not_given_a_solution(luck):
    task, sol = luck
    planner = ExactPolicyPlanner(task)
    start = sol.start_state()
    d = planner.plan(start, np.random.default_rng(0))
    assert d.action == sol.best_decision(start)
