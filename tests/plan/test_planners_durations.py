"""The sampling planners on random durations: mc, uct and thts plan with drawn lengths
(thts's own tests: tests/plan/test_thts_durations.py), uct's chance nodes stay bounded on
continuous ones."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import courier_task, default_planner

from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.uct import UCTOptions, UCTPlanner, default_timer_grid


@pytest.mark.parametrize("planner", ["mc", "uct", "thts", "default"])
def test_planners_take_the_back_road(planner: str) -> None:
    """The exact optimum (94, tests/plan/test_exact_durations.py): the highway's mean is
    shorter but its spread misses the deadline; a planner that used the mean would drive it."""
    task = courier_task()
    if planner == "mc":
        p = MCPlanner(task, MCOptions(rollouts=100, backup="mean"), engine="fast")
    elif planner == "uct":
        p = UCTPlanner(task, UCTOptions(rollouts=100), engine="fast")
    elif planner == "thts":
        p = THTSPlanner(task, THTSOptions(rollouts=100))
    else:  # relplan run's default (thts, MaxUCT, h_add initialisation)
        p = default_planner(task)
    returns = [run_episode(task, p, 0, e, engine="fast").return_ for e in range(5)]
    assert returns == [94.0] * 5


def test_uct_grid_bounds_the_children_of_a_continuous_chance_node() -> None:
    """Exact keys: one child per simulation through the highway (every draw a new timer);
    the default grid (a quarter of the mean 2.6) puts them into far fewer cells."""
    task = courier_task("exponential(2.6)")
    assert default_timer_grid(task) == pytest.approx(0.65)
    assert default_timer_grid(courier_task()) is None  # discrete: exact keys, as before
    highway = task.decision_index("take_highway V")
    counts = {}
    for grid in (0.0, None):
        p = UCTPlanner(task, UCTOptions(rollouts=200, timer_grid=grid), engine="fast")
        p.plan(p.sim.reset(1, np.random.default_rng(0)), np.random.default_rng(1))
        assert p.root is not None
        counts[grid] = (len(p.root.children[highway]), int(p.root.n[highway]))
    children, visits = counts[0.0]
    assert children == visits > 10
    children, visits = counts[None]
    assert children <= visits // 3


def test_uct_rejects_a_negative_grid() -> None:
    with pytest.raises(ValueError, match="timer_grid must not be negative"):
        UCTOptions(timer_grid=-1.0)
