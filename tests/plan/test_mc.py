"""The flat Monte-Carlo planner: statistics, backups, truncated rollouts, options."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import DOMAINS, near_optimal_steps

from relplan.plan.episode import run_episodes
from relplan.plan.mc import MCOptions, MCPlanner, RolloutOptions, Rollouts, decision_from_returns
from relplan.plan.protocol import argmax_ties, make_simulator_for, uniform_choice
from relplan.plan.random_policy import RandomPlanner


class ConstHeuristic:
    """V̂ = c for every live state (0 for done rows, as the protocol says)."""

    kind = "state"

    def __init__(self, c: float):
        self.name = f"const{c}"
        self.c = c

    def state_values(self, bs, applicable):
        return np.where(bs.done, 0.0, self.c)

    def action_values(self, bs, applicable):
        raise NotImplementedError


def test_uniform_choice_picks_only_applicable_and_roughly_uniformly():
    rng = np.random.default_rng(3)
    app = np.zeros((20000, 6), dtype=bool)
    app[:, [1, 3, 4]] = True
    app[:10, :] = False  # rows with nothing applicable get 0
    c = uniform_choice(app, rng)
    assert (c[:10] == 0).all()
    assert set(np.unique(c[10:]).tolist()) == {1, 3, 4}
    freq = np.bincount(c[10:], minlength=6)[[1, 3, 4]] / (20000 - 10)
    assert np.allclose(freq, 1 / 3, atol=0.02)


def test_argmax_ties_first_and_random():
    q = np.array([1.0, 5.0, 5.0, 2.0])
    cand = np.array([True, True, True, True])
    assert argmax_ties(q, cand, None) == 1
    picks = {argmax_ties(q, cand, np.random.default_rng(s)) for s in range(30)}
    assert picks == {1, 2}
    assert argmax_ties(q, np.array([True, False, False, True]), None) == 3


def test_decision_statistics_max_mean_and_unexplored():
    app = np.array([True, True, True, False])
    first = np.array([0, 0, 1, 1, 1])
    returns = np.array([-5.0, 7.0, 3.0, 4.0, 5.0])
    d = decision_from_returns(app, first, returns, "max", None)
    assert d.action == 0  # max: 7 beats 5
    assert d.best[0] == 7.0 and d.best[1] == 5.0
    assert d.mean[0] == 1.0 and d.mean[1] == 4.0
    assert d.visits.tolist() == [2, 3, 0, 0]
    # action 2 is applicable but untried: no estimate, never chosen
    assert np.isnan(d.q[2]) and np.isnan(d.best[2]) and np.isnan(d.mean[2])
    d = decision_from_returns(app, first, returns, "mean", None)
    assert d.action == 1  # mean: 4 beats 1
    d = decision_from_returns(app, np.array([2]), np.array([-1000.0]), "max", None)
    assert d.action == 2  # the only explored action wins however bad it looks


def test_mc_picks_the_goal_and_is_deterministic(tiny):
    planner = MCPlanner(tiny, MCOptions(rollouts=30))
    sim = make_simulator_for(tiny)
    state = sim.reset(1, np.random.default_rng(0))
    d1 = planner.plan(state, np.random.default_rng(5))
    d2 = planner.plan(state, np.random.default_rng(5))
    fix = tiny.decision_index("fix A")
    assert d1.action == fix
    assert d1.best[fix] == 9.0
    assert d1.best[tiny.decision_index("smash A")] == -11.0
    assert d1.visits.sum() == 30 and d1.rollouts == 30
    assert d1.action == d2.action and np.array_equal(d1.visits, d2.visits)
    assert np.array_equal(d1.mean, d2.mean, equal_nan=True)


def test_round_robin_spreads_first_actions_evenly(tiny):
    planner = MCPlanner(tiny, MCOptions(rollouts=31, first_action="round-robin"))
    d = planner.plan(
        make_simulator_for(tiny).reset(1, np.random.default_rng(0)), np.random.default_rng(1)
    )
    assert sorted(d.visits[d.applicable].tolist()) == [10, 10, 11]


def test_truncated_rollouts_add_the_discounted_heuristic(tiny):
    sim = make_simulator_for(tiny)
    start = sim.reset(1, np.random.default_rng(0))
    flip, fix = tiny.decision_index("flip A"), tiny.decision_index("fix A")
    ro = Rollouts(sim, RolloutOptions(depth=1), ConstHeuristic(50.0))
    first = np.array([flip, fix])
    ret = ro.run(ro.start(start, 2), np.random.default_rng(0), first=first)
    # flip: -1, then V̂ = 50 (discount 1); fix ends the episode: its true return, no V̂
    assert ret.tolist() == [49.0, 9.0]
    thesis = Rollouts(sim, RolloutOptions(depth=1, thesis_terminal=True), ConstHeuristic(50.0))
    ret = thesis.run(thesis.start(start, 2), np.random.default_rng(0), first=first)
    # the thesis's rule: an early end keeps only the heuristic's value of the end state
    assert ret.tolist() == [49.0, 50.0]
    no_h = Rollouts(sim, RolloutOptions(depth=2), None)
    ret = no_h.run(no_h.start(start, 1), np.random.default_rng(0), first=np.array([flip]))
    assert ret[0] in (-2.0, 8.0, -12.0)  # two decisions' rewards, nothing added


def test_rollouts_without_dead_ends_run_to_the_horizon(tiny):
    opts = MCOptions(rollouts=5, rollout_dead_ends=False, first_action="round-robin")
    planner = MCPlanner(tiny, opts)
    assert planner.rollouts.task.deadends == () and tiny.deadends != ()
    sim = planner.rollouts.sim
    start = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    smash = tiny.decision_index("smash A")
    batch = planner.rollouts.start(start, 1)
    ret = planner.rollouts.run(batch, np.random.default_rng(0), first=np.array([smash]))
    # no dead end: after smashing nothing is applicable (wait is off) ... or the horizon
    assert not batch.dead_end[0]
    assert ret[0] == -1.0 or batch.truncated[0]
    assert sim.task is planner.rollouts.task


def test_rollout_horizon_limits_decisions_per_rollout(toolbox):
    opts = RolloutOptions(rollout_horizon=4)
    sim = make_simulator_for(toolbox)
    ro = Rollouts(sim, opts)
    start = sim.reset(1, np.random.default_rng(0))
    batch = ro.start(start, 50)
    ro.run(batch, np.random.default_rng(0))
    taken = batch.steps - (toolbox.options.horizon - 4)
    assert taken.max() == 4 and (taken >= 1).all()
    assert (batch.done).all()


def test_options_are_validated():
    with pytest.raises(ValueError, match="rollouts"):
        MCOptions(rollouts=0)
    with pytest.raises(ValueError, match="depth"):
        MCOptions(depth=0)
    with pytest.raises(ValueError, match="backup"):
        MCOptions(backup="median")  # type: ignore[arg-type]


def test_exact_heuristic_depth_one_plays_near_optimally(toolbox):
    pytest.importorskip("relplan.plan.exact")
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    h = make_heuristic("exact", HeuristicRequest(task=toolbox))
    opts = MCOptions(rollouts=40, depth=1, backup="mean", first_action="round-robin")
    summary = run_episodes(toolbox, MCPlanner(toolbox, opts, h), episodes=4, seed=11)
    assert summary.success_rate == 1.0
    # an optimal planner's mean over 4 episodes: 13.56 +- 1.03 / 2, at least 13
    least, most = near_optimal_steps(DOMAINS / "toolbox.rules", episodes=4)
    assert all(e.steps >= least for e in summary.episodes)
    assert least <= summary.mean_steps <= most


def test_mc_beats_random_on_toolbox(toolbox):
    mc = run_episodes(toolbox, MCPlanner(toolbox, MCOptions(rollouts=60)), episodes=4, seed=2)
    rnd = run_episodes(toolbox, RandomPlanner(toolbox), episodes=4, seed=2)
    assert mc.success_rate > rnd.success_rate
    assert mc.mean_return > rnd.mean_return


def test_rollouts_get_the_tasks_horizon_from_their_own_start_by_default(toolbox):
    """The thesis's C++ rollouts ran 100 decisions from their start, wherever the real
    episode was; ``rollout_horizon="remaining"`` continues the real episode's count."""
    sim = make_simulator_for(toolbox)
    late = sim.reset(1, np.random.default_rng(0))
    late.steps[:] = toolbox.options.horizon - 3  # three decisions left in the real episode
    default = Rollouts(sim, RolloutOptions()).start(late, 4)
    remaining = Rollouts(sim, RolloutOptions(rollout_horizon="remaining")).start(late, 4)
    assert (default.steps == 0).all()
    assert (remaining.steps == toolbox.options.horizon - 3).all()
    with pytest.raises(ValueError, match="remaining"):
        RolloutOptions(rollout_horizon="rest")  # type: ignore[arg-type]


@pytest.mark.parametrize("engine", ["fast", "auto"])  # the numpy loop; the kernel if numba
def test_success_counts_are_the_rollouts_that_reached_the_goal(toolbox, engine: str) -> None:
    planner = MCPlanner(toolbox, MCOptions(rollouts=400), engine=engine)
    start = make_simulator_for(toolbox).reset(1, np.random.default_rng(0))
    d = planner.plan(start, np.random.default_rng(1))
    assert d.successes is not None and d.successes.dtype == np.int64
    assert ((d.successes >= 0) & (d.successes <= d.visits)).all()
    tried = d.visits > 0
    # on toolbox a rollout that reaches the goal returns 100 minus its steps (> 0), one that
    # fails -100 or less: an action has successes exactly when its best return is positive
    assert ((d.successes[tried] > 0) == (d.best[tried] > 0)).all()
    assert 0 < d.successes.sum() < d.rollouts
    again = MCPlanner(toolbox, MCOptions(rollouts=400), engine="fast")
    ref = again.plan(start, np.random.default_rng(1))
    assert (ref.successes == d.successes).all()  # numpy loop and kernel count alike
