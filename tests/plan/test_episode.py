"""The episode runner: ends, returns, records, exploration, seeding, summaries."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import task_from_text

from relplan.plan.episode import RunSummary, episode_seeds, run_episode, run_episodes
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.random_policy import RandomPlanner
from relplan.sim import reference as R

# `step` walks a counter up; `stall` does nothing useful; WAIT off, so once the counter is
# at its end nothing is applicable and the episode is stuck (unless the goal holds).
COUNTER = """
domain counter
types { pos }
objects { P0, P1, P2 : pos }
predicates { (at pos) (next pos pos) (bad pos) }
options { wait = off discount = 0.5 horizon = 8 }
rewards { goal = 8 step_cost = 1 dead_end = 4 }
DecisionRule step { X: pos, Y: pos { (at X) (next X Y) } { (at X)! (at Y) } }
DecisionRule stall { X: pos { (at X) (bad X)! } { (bad X) } }
start { (at P0) (next P0 P1) (next P1 P2) }
goal { (at P2) }
deadend { X: pos { (bad X) (at P1) } }
"""


@pytest.fixture(scope="module")
def counter():
    return task_from_text(COUNTER, "counter.rules")


def test_episode_to_the_goal_with_discounted_return(counter):
    res = run_episode(counter, MCPlanner(counter, MCOptions(rollouts=20)), seed=0)
    assert res.success and not res.dead_end and not res.truncated
    assert res.steps == 2 == len(res.records)
    # rewards -1 and -1 + 8, discount 0.5: -1 + 0.5 * 7
    assert [r.reward for r in res.records] == [-1.0, 7.0]
    assert res.return_ == pytest.approx(2.5)
    first = res.records[0]
    assert first.step == 0 and "(at P0)" in [counter.facts[f] for f in first.state.facts]
    assert res.records[1].state.steps == 1
    d = first.decision
    assert d.applicable[first.action] and d.visits.sum() == 20
    assert res.final_state is not None and res.final_state.steps == 2


def test_explore_always_random_and_recorded(counter):
    planner = MCPlanner(counter, MCOptions(rollouts=10))
    res = run_episode(counter, planner, seed=3, explore=1.0)
    assert all(r.explored for r in res.records)
    # counter is deterministic: replayed through the reference interpreter, the recorded
    # actions were applicable and give the recorded states, rewards, return and ending
    draws = R.RngDraws(np.random.default_rng(0))
    state, ret, discount = R.reset(counter, draws), 0.0, 1.0
    for rec in res.records:
        assert rec.state.facts == state.facts and rec.action in R.applicable(counter, state)
        st = R.step(counter, state, rec.action, draws)
        assert rec.reward == st.reward
        ret, discount, state = ret + discount * st.reward, discount * 0.5, st.state
    assert (res.success, res.dead_end, res.truncated) == (st.success, st.dead_end, st.truncated)
    assert res.steps == len(res.records) and res.return_ == pytest.approx(ret)
    assert res.final_state is not None and res.final_state.facts == state.facts
    none = run_episode(counter, planner, seed=3, explore=0.0)
    assert not any(r.explored for r in none.records)
    with pytest.raises(ValueError, match="explore"):
        run_episode(counter, planner, seed=0, explore=1.5)


STUCK = """
domain stuck
types { pos }
objects { P0, P1 : pos }
predicates { (at pos) }
options { wait = off horizon = 5 }
rewards { goal = 10 step_cost = 1 }
DecisionRule leave { X: pos { (at X) } { (at X)! } }
DecisionRule go { X: pos, Y: pos { (at X) } { (at X)! (at Y) } }
start { (at P0) }
goal { (at P1) (at P0) }
"""


def test_stuck_episode_ends_truncated():
    task = task_from_text(STUCK, "stuck.rules")
    leave = task.decision_index("leave P0")
    res = run_episode(task, MCPlanner(task, MCOptions(rollouts=30)), seed=0)
    # the goal cannot hold: episodes end stuck (after `leave`) or at the horizon
    assert res.truncated and not res.success and not res.dead_end
    stuck = run_episode(task, _Always(task, leave), seed=0)
    assert stuck.truncated and stuck.steps == 1 < task.options.horizon


class _Always:
    """Takes the given decision whenever it is applicable, else the first applicable one."""

    name = "always"

    def __init__(self, task, action):
        self.task, self.action = task, action
        self.inner = RandomPlanner(task)

    def reset(self):
        pass

    def plan(self, state, rng):
        d = self.inner.plan(state, rng)
        d.action = (
            self.action if d.applicable[self.action] else int(np.flatnonzero(d.applicable)[0])
        )
        return d


def test_same_seed_same_episode_and_world_streams_independent(toolbox):
    planner = MCPlanner(toolbox, MCOptions(rollouts=15))
    a = run_episode(toolbox, planner, seed=9, episode=2)
    b = run_episode(toolbox, planner, seed=9, episode=2)
    assert [r.action for r in a.records] == [r.action for r in b.records]
    assert (a.return_, a.steps, a.time) == (b.return_, b.steps, b.time)
    w1, p1, _ = episode_seeds(9, 2)
    w2, p2, _ = episode_seeds(9, 3)
    assert w1.random() != w2.random()
    assert w1.random() != p1.random()


def test_run_summary_figures(toolbox):
    summary = run_episodes(toolbox, RandomPlanner(toolbox), episodes=6, seed=1)
    assert isinstance(summary, RunSummary) and summary.n == 6
    js = summary.to_json()
    assert set(js) >= {"episodes", "success_rate", "mean_steps", "sd_steps", "seconds_per_decision"}
    assert len(js["episodes"]) == 6
    assert set(js["episodes"][0]) >= {"success", "dead_end", "steps", "return", "seconds"}
    ok = [e.steps for e in summary.episodes if e.success]
    assert summary.success_rate == len(ok) / 6
    assert summary.dead_ends == sum(e.dead_end for e in summary.episodes)
    if ok:
        assert summary.mean_steps == pytest.approx(np.mean(ok))
        assert summary.sd_steps == pytest.approx(np.std(ok))
    else:
        assert summary.mean_steps is None and summary.sd_steps is None
    assert summary.mean_return == pytest.approx(np.mean([e.return_ for e in summary.episodes]))
