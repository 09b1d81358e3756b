"""thts on random durations: a step that starts a random-length activity is a chance
outcome, continuous draws are keyed on a timer grid (a bounded number of children), the
kept subtree's root takes the state reached, and the default planner matches the exact
optimum where the solver solves. Agreement with uct: tests/plan/test_thts_agreement.py."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import DOMAINS, courier_task, default_planner, load_task, optimal_decisions

from relplan.plan.episode import run_episodes
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.thts.planner import default_timer_grid
from relplan.sim import step as ST

TOOLBOX_DURATIONS = DOMAINS / "toolbox-durations.rules"


def _root_chance(p: THTSPlanner, decision: int) -> int:
    tree, root = p.tree, p.root
    c0 = int(tree.cn0[root])
    for j in range(c0, c0 + int(tree.ncn[root])):
        if int(tree.c_action[j]) == decision:
            return j
    raise AssertionError(f"decision {decision} is not expanded at the root")


def _children(p: THTSPlanner, j: int) -> int:
    n, ch = 0, int(p.tree.c_child[j])
    while ch >= 0:
        n, ch = n + 1, int(p.tree.sibling[ch])
    return n


def _plan_start(p: THTSPlanner, seed: int = 1):
    start = p.sim.reset(1, np.random.default_rng(0))
    return start, p.plan(start, np.random.default_rng(seed))


def test_starting_a_random_length_is_a_chance_outcome() -> None:
    """The highway's only random choice is its length: its chance node is stochastic (not
    solved from the first sampled length), and its value is the expectation over both
    lengths, 0.8 * 97 + 0.2 * (-108) = 56, not the fast draw's 97. The back road (a fixed
    4.0) stays deterministic and is solved exactly: 94."""
    task = courier_task()
    p = THTSPlanner(task, THTSOptions(rollouts=300, backup="maxuct"))
    _, decision = _plan_start(p)
    high = _root_chance(p, task.decision_index("take_highway V"))
    back = _root_chance(p, task.decision_index("take_backroad V"))
    assert p.tree.c_det[high] == 0 and not p.tree.c_solved[high]
    assert _children(p, high) == 2  # one child per length, keyed exactly (discrete)
    assert p.tree.c_det[back] == 1 and p.tree.c_solved[back]
    assert p.tree.c_q[back] == pytest.approx(94.0)
    assert decision.q[task.decision_index("take_highway V")] == pytest.approx(56.0, abs=8.0)
    assert decision.action == task.decision_index("take_backroad V")


@pytest.mark.parametrize("highway", ["uniform(1.0 3.0)", "exponential(2.6)"])
def test_a_timer_grid_bounds_the_children_of_a_continuous_chance_node(highway: str) -> None:
    """Exact keys (timer_grid=0): one child per trial through the highway, every draw a
    new timer. The default grid (a quarter of the mean) keys them by cell: uniform(1 3)
    on a grid of 0.5 has 4 cells, (1, 1.5] .. (2.5, 3]; the exponential's cells beyond a
    few means are seldom drawn."""
    task = courier_task(highway)
    grid = default_timer_grid(task)
    assert grid == pytest.approx(0.5 if highway.startswith("uniform") else 0.65)
    high = task.decision_index("take_highway V")
    counts = {}
    for g in (0.0, None):
        p = THTSPlanner(task, THTSOptions(rollouts=400, timer_grid=g, solve=False))
        _plan_start(p)
        j = _root_chance(p, high)
        counts[g] = (_children(p, j), int(p.tree.c_n[j]))
    children, visits = counts[0.0]
    assert children == visits > 20
    children, visits = counts[None]
    if highway.startswith("uniform"):
        assert children <= 4 < visits
    else:
        assert children <= visits // 4


def test_the_kept_root_takes_the_state_reached_on_a_grid() -> None:
    """After a real step, the kept child stands for its cell; the search goes on from the
    state the episode reached (its exact timers), not from the first state of the cell."""
    task = courier_task("uniform(1.0 3.0)")
    p = THTSPlanner(task, THTSOptions(rollouts=200, solve=False))
    start, _ = _plan_start(p)
    high = task.decision_index("take_highway V")
    # the real episode takes the highway and draws its own length
    row = start.take([0])
    p.sim.step(row, np.array([high]), np.random.default_rng(7))
    p.plan(row, np.random.default_rng(2))
    assert p.reused > 0
    words, timers = ST.encode(p.st, row.facts, row.timers)
    assert np.array_equal(p.tree.timers[p.root], timers[0])


def test_thts_on_continuous_durations_is_deterministic_by_seed() -> None:
    task = courier_task("exponential(2.6)")
    runs = [
        [e.return_ for e in run_episodes(task, THTSPlanner(task), 6, seed=3).episodes]
        for _ in range(2)
    ]
    assert runs[0] == runs[1]


def test_the_default_nears_the_optimum_on_toolbox_durations() -> None:
    """The exact solver: success 1.0, 14.51 expected decisions, at least 13 (the domain's
    header). The default planner succeeds every time, within 1.5 decisions of the optimal
    expectation on average (it measured 15.62 over 50 episodes, 15.75 over these 20; uct
    with h_add leaves, the default for random durations before thts planned with them,
    83.08)."""
    episodes = 20
    task = load_task(TOOLBOX_DURATIONS)
    summary = run_episodes(task, default_planner(task), episodes, seed=0)
    mean, _, least = optimal_decisions(TOOLBOX_DURATIONS)
    assert summary.success_rate == 1.0
    steps = np.mean([e.steps for e in summary.episodes])
    assert least <= steps <= mean + 1.5, (steps, least, mean)


def test_a_negative_grid_is_refused() -> None:
    with pytest.raises(ValueError, match="timer_grid must not be negative"):
        THTSOptions(timer_grid=-0.5)
