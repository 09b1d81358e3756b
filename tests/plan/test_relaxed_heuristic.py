"""The goal-count / hmax / hadd / hff heuristics: registry, value conversion, dead ends,
and the tasks they do not apply to."""

from __future__ import annotations

import numpy as np
import pytest
from relaxsupport import solved, space_batch, task_named
from testsupport import NO_GOAL, task_from_text

from relplan.plan.heuristic import (
    BUILTIN_HEURISTICS,
    Heuristic,
    HeuristicError,
    HeuristicRequest,
    make_heuristic,
)
from relplan.plan.relaxed_heuristic import (
    RELAXED_HEURISTICS,
    RelaxedHeuristic,
    ValueParams,
    value_of,
)
from relplan.sim import reference as R
from relplan.sim.batch import BatchState

# `open` needs (locked A)! and nothing ever unlocks A: grounding (which ignores negative
# preconditions) keeps the goal, the relaxation with not-facts proves it unreachable.
LOCKED = """
domain locked
types { item }
objects { A : item }
predicates { (locked item) (open item) }
options { wait = off }
rewards { goal = 1 step_cost = 1 }
DecisionRule open { X: item { (locked X)! } { (open X) } }
DecisionRule lock { X: item { (open X) } { (locked X) } }
start { (locked A) }
goal { (open A) }
"""

FREE = NO_GOAL.replace("rewards { goal = 1 step_cost = 1 }", "rewards { goal = 0 }") + (
    "goal { (done A) }\n"
)


def test_registered_by_name() -> None:
    assert set(RELAXED_HEURISTICS) == {"goal-count", "hmax", "hadd", "hff"}
    for name in RELAXED_HEURISTICS:
        assert BUILTIN_HEURISTICS[name] == "relplan.plan.relaxed_heuristic:make_relaxed_heuristic"
        h = make_heuristic(name, HeuristicRequest(task=task_named("toolbox")))
        assert isinstance(h, Heuristic) and h.kind == "state" and h.name == name


def test_values_on_blocks_are_goal_reward_minus_the_decisions() -> None:
    sol = solved("blocks")  # goal 100, step_cost 1, discount 1
    bs, ids = space_batch(sol)
    applicable = np.ones((len(bs), sol.task.n_decisions), dtype=bool)
    h = make_heuristic("hmax", HeuristicRequest(task=sol.task))
    costs = h.costs(bs)
    values = h.state_values(bs, applicable)
    assert np.array_equal(values, 100.0 - np.maximum(costs, 1.0))
    # h_max is admissible, so the value is optimistic: never below V*
    assert np.all(values >= sol.values[ids] - 1e-9)


def test_done_rows_are_worth_zero_and_action_values_are_not_offered() -> None:
    task = task_named("toolbox")
    h = make_heuristic("hff", HeuristicRequest(task=task))
    bs = BatchState.from_states(task, [R.reset(task, R.RngDraws(np.random.default_rng(0)))] * 2)
    bs.success[1] = True
    v = h.state_values(bs, np.ones((2, task.n_decisions), dtype=bool))
    assert v[1] == 0.0 and v[0] == 100.0 - 14.0  # the start's relaxed plan has 14 decisions
    with pytest.raises(NotImplementedError):
        h.action_values(bs, np.ones((2, task.n_decisions), dtype=bool))


def test_a_proven_dead_end_is_worth_the_worst_return() -> None:
    sol = solved("tyres")  # goal 10, step_cost 1, no dead-end cost, horizon 20
    bs, ids = space_batch(sol)
    h = make_heuristic("hadd", HeuristicRequest(task=sol.task))
    dead = h.dead_ends(bs)
    assert dead.any() and np.array_equal(dead, sol.prob[ids] == 0.0)
    bs.steps[:] = 3
    v = h.state_values(bs, np.ones((len(bs), sol.task.n_decisions), dtype=bool))
    assert np.all(v[dead] == -17.0)  # every decision left to the horizon costs 1
    assert np.all(v[~dead] > 0)


def test_value_formula_with_discount_horizon_and_time() -> None:
    vp = ValueParams(
        goal=10.0, step_cost=1.0, time_cost=0.5, dead_end_cost=4.0, gamma=0.9, horizon=6
    )
    assert value_of(vp, 3.0, 2.0, 0) == pytest.approx(0.81 * 10 - (1 + 0.9 + 0.81) - 0.5 * 2.0)
    assert value_of(vp, 0.0, 0.0, 0) == pytest.approx(10 - 1)  # one decision at least
    # too far for the decisions left: no goal, every decision to the horizon paid
    assert value_of(vp, 5.0, 0.0, 3) == pytest.approx(-(1 + 0.9 + 0.81))
    assert value_of(vp, np.inf, 0.0, 3) == pytest.approx(-4.0 - (1 + 0.9 + 0.81))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (NO_GOAL, "the task has no goal literal"),
        (FREE, "goal = 0, step_cost = 0, time_cost = 0 and dead_end = 0"),
        (LOCKED, "even ignoring deletes, the goal cannot be reached from the start ((open A)"),
    ],
)
def test_a_task_it_does_not_apply_to_is_a_clear_error(text: str, message: str) -> None:
    task = task_from_text(text)
    for name in RELAXED_HEURISTICS:
        with pytest.raises(HeuristicError) as info:
            make_heuristic(name, HeuristicRequest(task=task))
        assert f"heuristic {name!r} does not apply to task {task.name!r}" in info.value.message
        assert message in info.value.message
        assert "--heuristic none" in info.value.hint


def test_unreachable_goal_is_a_clear_error() -> None:
    task = task_from_text(
        LOCKED.replace("goal { (open A) }", "goal { (open A) (ghost A) }").replace(
            "(open item) }", "(open item) (ghost item) }"
        )
    )
    assert not task.goal_reachable
    with pytest.raises(HeuristicError, match="the goal can never hold"):
        make_heuristic("hmax", HeuristicRequest(task=task))


def test_time_costs_enter_the_value_where_time_costs_something() -> None:
    sol = solved("delivery-family/delivery-1x4x1")  # time_cost 0.5, activities take time
    bs, _ = space_batch(sol)
    applicable = np.ones((len(bs), sol.task.n_decisions), dtype=bool)
    hff = make_heuristic("hff", HeuristicRequest(task=sol.task))
    n = np.maximum(hff.costs(bs), 1.0)
    t = hff.time_costs(bs)
    live = np.isfinite(n)
    assert np.all(t > 0) and live.sum() >= 20
    values = hff.state_values(bs, applicable)
    assert np.allclose(values[live], 100.0 - n[live] - 0.5 * t[live])
    assert np.all(values[~live] == -100.0 - 40.0)  # the dead-end cost and 40 decisions left
    # goal count counts literals, not time
    gc = make_heuristic("goal-count", HeuristicRequest(task=sol.task))
    assert np.all(gc.time_costs(bs) == 0.0)
    g = np.maximum(gc.costs(bs), 1.0)
    assert np.allclose(gc.state_values(bs, applicable)[live], 100.0 - g[live])


def test_starting_an_activity_shows_as_progress() -> None:
    """On delivery, loading a parcel is progress. With not-facts the van is then busy, and
    every later use of it pays the WAIT again in h_add: the estimate goes up. The default
    (negative preconditions ignored in the estimate, dead ends still from not-facts) sees
    the load bring the goal closer."""
    task = task_named("delivery")
    start = R.reset(task, R.RngDraws(np.random.default_rng(0)))
    load = task.decision_index("load V4 P6 S10")
    after = R.step(task, start, load, R.RngDraws(np.random.default_rng(0))).state
    bs = BatchState.from_states(task, [start, after])
    default = make_heuristic("hadd", HeuristicRequest(task=task))
    assert default.negative == "ignore"
    h = default.costs(bs)
    assert h[1] < h[0]
    compiled = RelaxedHeuristic(task, "hadd", negative="compile").costs(bs)
    assert compiled[1] > compiled[0]
    assert make_heuristic("hmax", HeuristicRequest(task=task)).negative == "compile"
    with pytest.raises(ValueError, match="negative must be"):
        RelaxedHeuristic(task, "hadd", negative="drop")
