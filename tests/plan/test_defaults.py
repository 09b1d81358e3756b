"""relplan.plan.defaults: planner settings, and the default planner against the optimum."""

from __future__ import annotations

import math

import pytest
from testsupport import task_from_text

from relplan.gen.random_tasks import solvable_tasks
from relplan.plan.defaults import DEFAULT, PlannerSetting, build_planner
from relplan.plan.episode import run_episodes
from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.mc import MCPlanner
from relplan.plan.random_policy import RandomPlanner
from relplan.plan.uct import UCTPlanner

EPISODES = 30
# Tolerance: a planner as good as the optimum succeeds with probability P*, and over
# EPISODES episodes its success rate falls below P* - 2.5 standard errors about once in
# 160 tasks. Bars: on average over the tasks 80 % of P*, on each task 50 % (measured over
# 32 tasks and 50 episodes, the default's worst task is far below the 80 %: see
# docs/planners.md, "The default planner").
MEAN_FRACTION, TASK_FRACTION, SIGMAS = 0.8, 0.5, 2.5
TASKS = solvable_tasks(3, seed=100, max_states=300)


def test_default_planner_against_the_optimum_on_random_tasks() -> None:
    ratios, tolerances = [], []
    for st in TASKS:
        task = task_from_text(st.text, f"random-{st.seed}.rules")
        h = None
        if DEFAULT.heuristic != "none":
            h = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
        summary = run_episodes(task, build_planner(task, DEFAULT, h), EPISODES, seed=0)
        p = st.success_probability
        tolerance = SIGMAS * math.sqrt(p * (1 - p) / EPISODES) / p
        ratio = summary.success_rate / p
        assert ratio >= TASK_FRACTION - tolerance, (st.seed, summary.success_rate, p)
        ratios.append(ratio)
        tolerances.append(tolerance)
    assert sum(ratios) / len(ratios) >= MEAN_FRACTION - max(tolerances), ratios


def test_settings_build_their_planners(toolbox) -> None:
    assert isinstance(build_planner(toolbox, PlannerSetting("mc")), MCPlanner)
    assert isinstance(build_planner(toolbox, PlannerSetting("uct")), UCTPlanner)
    assert isinstance(build_planner(toolbox, PlannerSetting("random")), RandomPlanner)
    mc = build_planner(toolbox, PlannerSetting("mc"))
    assert mc.options.backup == "max" and mc.options.first_action == "random"  # the thesis's
    with pytest.raises(ValueError, match="unknown planner 'nonesuch'"):
        build_planner(toolbox, PlannerSetting("nonesuch"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rollouts must be at least 1"):
        build_planner(toolbox, PlannerSetting("mc", rollouts=0))


def test_with_heuristic_and_describe() -> None:
    assert PlannerSetting("mc").with_heuristic("hff").depth == 5
    assert PlannerSetting("uct").with_heuristic("hff").depth == 0
    assert PlannerSetting("mc", depth=2).with_heuristic("hff").depth == 2
    assert DEFAULT.with_heuristic("ridge-F").heuristic == "ridge-F"
    assert PlannerSetting("mc", backup="mean").describe() == "mc, 100 rollouts/step, backup mean"
    assert "heuristic" in DEFAULT.describe() or DEFAULT.heuristic == "none"
