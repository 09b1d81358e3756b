"""Heuristics against the exact solver's V* on rollout leaves."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest

from relplan.ground.task import GroundTask
from relplan.learn.evaluate import ErrorStats, leaf_errors, rollout_leaves
from relplan.plan.exact import Solution, solve
from relplan.plan.heuristic import ExactHeuristic
from relplan.sim import reference as R
from relplan.sim.batch import BatchState


class Constant:
    kind: Literal["state", "action"] = "state"

    def __init__(self, value: float):
        self.name = f"constant {value}"
        self.value = value

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        return np.where(bs.done, 0.0, self.value)

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError


@pytest.fixture(scope="module")
def solution(toolbox: GroundTask) -> Solution:
    return solve(toolbox)


def _after(task: GroundTask, names: list[str]) -> R.State:
    draws = R.RngDraws(np.random.default_rng(0))
    state = R.reset(task, draws)
    for name in names:
        state = R.step(task, state, task.decision_index(name), draws).state
    return state


def test_leaves_are_live_copies_advanced_by_random_decisions(toolbox: GroundTask) -> None:
    start = _after(toolbox, [])
    same = rollout_leaves(toolbox, [start], depth=0, per_state=3, rng=np.random.default_rng(1))
    assert len(same) == 3 and all(same.state(b) == start for b in range(3))
    a = rollout_leaves(toolbox, [start], depth=4, per_state=50, rng=np.random.default_rng(1))
    b = rollout_leaves(toolbox, [start], depth=4, per_state=50, rng=np.random.default_rng(1))
    assert 0 < len(a) <= 50 and not a.done.any()
    assert (a.facts == b.facts).all() and (a.steps == 4).all()  # same seed, same leaves
    with pytest.raises(ValueError):
        rollout_leaves(toolbox, [start], depth=-1, per_state=1, rng=np.random.default_rng(1))


def test_exact_against_itself_is_perfect_and_doomed_leaves_are_told_apart(
    toolbox: GroundTask, solution: Solution
) -> None:
    # two arms fetching screws: not yet a dead end (nobody holds one), but no way out
    doomed = _after(toolbox, ["activate_graspingscrew A1", "activate_graspingscrew A2"])
    live = _after(toolbox, ["activate_grasping A1 Handle"])
    leaves = BatchState.from_states(toolbox, [live, doomed, live])
    exact = ExactHeuristic(toolbox, solution)
    self_check, constant = leaf_errors(
        toolbox, {"exact": exact, "constant": Constant(50.0)}, leaves, solution
    )
    assert self_check.all.rmse == pytest.approx(0.0, abs=1e-9)
    assert (self_check.live.leaves, self_check.doomed.leaves) == (2, 1)
    v_live = solution.value(live)
    v_doomed = solution.value(doomed)
    assert v_doomed < 0 < v_live
    assert constant.live.bias == pytest.approx(50.0 - v_live)
    assert constant.doomed.rmse == pytest.approx(abs(50.0 - v_doomed))
    assert np.isnan(constant.live.corr)  # a constant has no spread


def test_error_stats_by_hand() -> None:
    s = ErrorStats.of(np.array([1.0, 3.0]), np.array([0.0, 4.0]))
    assert (s.leaves, s.bias) == (2, 0.0) and s.rmse == pytest.approx(1.0)
    assert s.corr == pytest.approx(1.0)
    assert ErrorStats.of(np.zeros(0), np.zeros(0)).leaves == 0
