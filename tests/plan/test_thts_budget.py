"""thts's budget from the task's size (``THTSOptions.effort``): the trials it gives, the
planner running them, and the default planner's decisions on a random task where 60 trials
are not enough."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from testsupport import task_from_text

from relplan.gen.random_tasks import random_task
from relplan.plan.defaults import DEFAULT, build_planner
from relplan.plan.episode import run_episode
from relplan.plan.exact import solve
from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.protocol import make_simulator_for
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.thts.options import EFFORT_CAP


def test_effort_gives_trials_by_the_task_s_decisions():
    opts = THTSOptions(rollouts=60, effort=10_000)
    assert opts.trials_for(19) == 10_000 // 19  # 526
    assert opts.trials_for(169) == 60  # at least rollouts
    assert opts.trials_for(6) == EFFORT_CAP * 60  # at most EFFORT_CAP x rollouts
    assert THTSOptions(rollouts=60).trials_for(6) == 60  # no effort: rollouts
    with pytest.raises(ValueError, match="effort must be at least 1"):
        THTSOptions(effort=0)


def test_the_planner_runs_the_trials_its_effort_gives(tiny):
    opts = THTSOptions(rollouts=5, effort=40, backup="maxuct", solve=False)
    planner = THTSPlanner(tiny, opts)
    assert planner.trials == opts.trials_for(tiny.n_decisions) == 40 // tiny.n_decisions
    bs = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    assert planner.plan(bs, np.random.default_rng(1)).rollouts == planner.trials


def _summed_loss(task, solution, planner, episodes):
    """Σ over the episodes' decisions of V*(s) - Q*(s, a): the optimum's expected return
    minus the planner's, episode by episode (the performance-difference lemma)."""
    loss = 0.0

    def on_step(_task, record):
        nonlocal loss
        qs = solution.q_values(record.state)
        if qs:
            loss += max(qs.values()) - qs[record.action]

    for ep in range(episodes):
        run_episode(task, planner, 0, ep, on_step=on_step, keep_records=False)
    return loss


def test_the_default_s_effort_beats_60_trials_on_a_random_task():
    # random task 906 (8 decisions): at 60 trials a risky shortcut's few sampled outcomes
    # and the heuristic's optimism about a later activity decide; the default's effort gives
    # it 600 trials (measured: summed loss 73.4 over 20 episodes at 60 trials, 0 at 600)
    task = task_from_text(random_task(906), "random-906.rules")
    solution = solve(task, include_horizon=True)
    h = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
    default = build_planner(task, DEFAULT, h)
    assert default.trials == 600
    fixed = build_planner(task, dataclasses.replace(DEFAULT, effort=None), h)
    assert fixed.trials == DEFAULT.rollouts
    new = _summed_loss(task, solution, default, 20)
    old = _summed_loss(task, solution, fixed, 20)
    assert new < 10.0 < old, (new, old)
