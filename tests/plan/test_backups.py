"""The planners' backups, pinned down where mutation testing found them loose
(docs/testing.md lists the mutants each test kills)."""

from __future__ import annotations

import numpy as np
import pytest

from relplan.plan.mc import decision_from_returns
from relplan.plan.protocol import make_simulator_for
from relplan.plan.uct import Node, UCTOptions, UCTPlanner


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
