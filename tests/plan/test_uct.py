"""UCT: chance nodes keyed by outcome, UCB1 selection, heuristic leaves, tree reuse."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import Optimist

from relplan.plan.episode import run_episode, run_episodes
from relplan.plan.protocol import make_simulator_for
from relplan.plan.random_policy import RandomPlanner
from relplan.plan.uct import UCTOptions, UCTPlanner


@pytest.mark.parametrize("wave", [1, 4])
def test_uct_finds_the_goal_with_exact_values(tiny, wave):
    planner = UCTPlanner(tiny, UCTOptions(rollouts=40, wave=wave))
    start = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    d = planner.plan(start, np.random.default_rng(1))
    fix, smash = tiny.decision_index("fix A"), tiny.decision_index("smash A")
    assert d.action == fix
    assert d.mean[fix] == 9.0 and d.mean[smash] == -11.0  # deterministic ends, exact
    assert d.visits.sum() == 40
    # UCB1 spends most simulations on the best action, but tries every one
    assert d.visits[fix] == d.visits.max() and (d.visits[d.applicable] > 0).all()


def test_chance_node_has_one_child_per_outcome(tiny):
    planner = UCTPlanner(tiny, UCTOptions(rollouts=60, wave=1, exploration=5.0))
    start = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(2))
    flip = tiny.decision_index("flip A")
    outcomes = planner.root.children[flip]
    assert len(outcomes) == 2  # heads and tails, keyed by the resulting state
    heads, tails = (next(c for c, _ in outcomes.values() if c.row.facts[0, f]) for f in (2, 3))
    assert heads is not tails
    assert all(r == -1.0 for _, r in outcomes.values())
    assert sum(c.total for c, _ in outcomes.values()) == planner.root.n[flip]


def test_tree_is_reused_for_the_actual_outcome(toolbox):
    sim = make_simulator_for(toolbox)
    planner = UCTPlanner(toolbox, UCTOptions(rollouts=60))
    rng = np.random.default_rng(3)
    bs = sim.reset(1, rng)
    d = planner.plan(bs, rng)
    sim.step(bs, np.array([d.action]), rng)
    d2 = planner.plan(bs, rng)
    assert d2.info["reused_simulations"] > 0
    assert planner.root.total >= 60 + d2.info["reused_simulations"]
    fresh = UCTPlanner(toolbox, UCTOptions(rollouts=60, reuse=False))
    fresh.plan(bs, rng)
    assert fresh.reused == 0 and fresh.root.total == 60


def test_uct_is_deterministic_by_seed(toolbox):
    planner = UCTPlanner(toolbox, UCTOptions(rollouts=8))
    a = run_episode(toolbox, planner, seed=4)
    b = run_episode(toolbox, planner, seed=4)
    assert (a.steps, a.return_, a.success) == (b.steps, b.return_, b.success)
    assert [r.action for r in a.records] == [r.action for r in b.records]


def test_heuristic_leaves(tiny):
    planner = UCTPlanner(tiny, UCTOptions(rollouts=30, depth=0), Optimist())
    start = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    d = planner.plan(start, np.random.default_rng(0))
    flip = tiny.decision_index("flip A")
    # flipping leads to states the optimist values at 100: it looks best
    assert d.action == flip and d.mean[flip] > 9.0


def test_options_are_validated():
    with pytest.raises(ValueError, match="wave"):
        UCTOptions(wave=0)
    with pytest.raises(ValueError, match="rollout_horizon"):
        UCTOptions(rollout_horizon=10)
    with pytest.raises(ValueError, match="exploration"):
        UCTOptions(exploration=-1.0)


def test_uct_beats_random_on_toolbox(toolbox):
    uct = run_episodes(toolbox, UCTPlanner(toolbox, UCTOptions(rollouts=40)), episodes=3, seed=2)
    rnd = run_episodes(toolbox, RandomPlanner(toolbox), episodes=3, seed=2)
    assert uct.success_rate > rnd.success_rate
