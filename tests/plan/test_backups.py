"""The planners' backups, pinned down where mutation testing found them loose
(docs/testing.md lists the mutants each test kills)."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import task_from_text

from relplan.plan.mc import decision_from_returns
from relplan.plan.protocol import make_simulator_for
from relplan.plan.uct import Node, UCTOptions, UCTPlanner
from relplan.sim.streams import CounterDraws


def test_mc_statistics_have_their_types_and_one_rollout_is_its_own_mean() -> None:
    app = np.array([True, True, True])
    d = decision_from_returns(app, np.array([0, 1, 1]), np.array([6.0, 2.0, 4.0]), "mean", None)
    assert d.visits.dtype == np.int64 and d.visits.tolist() == [1, 2, 0]
    # a single rollout's return is the action's mean (not halved, not averaged with 0)
    assert d.mean[0] == 6.0 and d.mean[1] == 3.0 and d.action == 0
    assert d.rollouts == 3
    # without the goal flags there are no success counts at all (not an empty value)
    assert d.successes is None
    reached = np.array([True, False, True])
    d = decision_from_returns(
        app, np.array([0, 1, 1]), np.array([6.0, 2.0, 4.0]), "mean", None, reached
    )
    assert d.successes is not None and d.successes.dtype == np.int64
    assert d.successes.tolist() == [1, 1, 0]


def test_mc_ties_are_broken_by_the_tie_rng() -> None:
    app = np.array([True, True, True])
    first = np.array([0, 1, 2])
    returns = np.array([5.0, 5.0, 1.0])
    picks = {
        decision_from_returns(app, first, returns, "max", np.random.default_rng(s)).action
        for s in range(40)
    }
    assert picks == {0, 1}  # the two tied actions, each chosen by some seed; never 2
    assert decision_from_returns(app, first, returns, "max", None).action == 0  # lowest index


def test_mc_never_recommends_an_action_that_is_not_applicable() -> None:
    """Rollouts that began with a now inapplicable action (its row was tried) do not make
    it a candidate, however good its returns."""
    app = np.array([True, True, False])
    first = np.array([0, 2, 2])
    returns = np.array([1.0, 50.0, 50.0])
    for backup in ("max", "mean"):
        d = decision_from_returns(app, first, returns, backup, None)
        assert d.action == 0, backup


def nodes(node: Node):
    yield node
    for outcomes in node.children.values():
        for child, _ in outcomes.values():
            yield from nodes(child)


@pytest.mark.parametrize("wave", [1, 4])
def test_uct_backups_keep_the_tree_consistent(tiny, wave: int) -> None:
    """After a search: every simulation through (node, action) arrived at one of its
    children (terminal ones included), every virtual loss was taken back, and each
    action's best return is a return it gave (fix always gives 9)."""
    planner = UCTPlanner(tiny, UCTOptions(rollouts=60, wave=wave, exploration=5.0))
    start = make_simulator_for(tiny).reset(1, np.random.default_rng(0))
    d = planner.plan(start, np.random.default_rng(3))
    fix = tiny.decision_index("fix A")
    assert d.best[fix] == 9.0 and d.mean[fix] == 9.0
    root = planner.root
    assert root is not None and root.n.sum() == 60
    seen_terminal = False
    for node in nodes(root):
        assert (node.virtual == 0).all()
        for a, outcomes in node.children.items():
            assert node.n[a] == sum(child.total for child, _ in outcomes.values())
            assert np.isfinite(node.best[a]) and node.best[a] >= node.w[a] / node.n[a] - 1e-9
            seen_terminal |= any(child.terminal for child, _ in outcomes.values())
    assert seen_terminal and root.children[fix]  # the goal was reached, more than once
    ((goal, _),) = root.children[fix].values()
    assert goal.terminal and goal.total == root.n[fix] > 1


# Two paths into one state: `left` and `right` lead to different states, `join` from either
# (or from the start) to the same goal state, so within one wave two simulations at
# different nodes can create the same (action, outcome) child at the same depth.
JOIN = """
domain join
types { item }
objects { A : item }
predicates { (left item) (right item) (joined item) }
options { wait = off horizon = 4 }
rewards { goal = 10 step_cost = 1 }
DecisionRule left { X: item { (left X)! (right X)! (joined X)! } { (left X) } }
DecisionRule right { X: item { (left X)! (right X)! (joined X)! } { (right X) } }
DecisionRule join { X: item { (joined X)! } { (joined X) (left X)! (right X)! } }
start { }
goal { (joined A) }
"""


@pytest.mark.parametrize("wave", [2, 4])
def test_uct_children_of_two_parents_in_one_wave_are_each_parents(wave: int) -> None:
    """Simulations of one wave that reach the same new state from different nodes give
    each node its own child: every node's visits are its children's arrivals."""
    task = task_from_text(JOIN, "join.rules")
    for seed in range(3):
        planner = UCTPlanner(task, UCTOptions(rollouts=4 * wave, wave=wave, exploration=5.0))
        start = make_simulator_for(task).reset(1, np.random.default_rng(0))
        planner.plan(start, np.random.default_rng(seed))
        for node in nodes(planner.root):
            for a, outcomes in node.children.items():
                assert node.n[a] == sum(child.total for child, _ in outcomes.values()), seed


def test_uct_tree_steps_draw_at_the_documented_counter(tiny, monkeypatch) -> None:
    """docs/semantics.md's draw contract: a simulation's step from a state at step counter
    s draws at counter t = s + 1, as the real episode and mc's rollouts do."""
    planner = UCTPlanner(tiny, UCTOptions(rollouts=12, wave=4))
    step, checked = planner.sim.step, []

    def spy(rows, actions, draws):
        if isinstance(draws, CounterDraws):
            checked.append(np.array_equal(draws.t, rows.steps.astype(np.uint64) + 1))
        return step(rows, actions, draws)

    monkeypatch.setattr(planner.sim, "step", spy)
    planner.plan(
        make_simulator_for(tiny).reset(1, np.random.default_rng(0)), np.random.default_rng(1)
    )
    assert checked and all(checked)
