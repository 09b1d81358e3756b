"""thts's partial-Bellman backup (relplan.plan.thts.backup) on hand-built trees: the
sampled-frequency expectation, and the initial value kept as pseudo-counts
(``init_prior``)."""

from __future__ import annotations

import numpy as np
import pytest

from relplan.plan.thts.backup import chance_value
from relplan.plan.thts.options import PRIORS, THTSOptions
from relplan.plan.thts.select import MAXUCT
from relplan.plan.thts.step import RUNNING
from relplan.plan.thts.tree import add_chance_nodes, add_node, make_tree

OFF, ALL, RANDOM = (PRIORS.index(p) for p in ("none", "all", "random"))


def _decision(children, q0, visits, det):
    """A root with one decision: initial value ``q0`` weighted ``visits``; ``children`` its
    sampled outcomes as (count, reward, value); ``det`` 0 random, 1 deterministic."""
    tree = make_tree(1, 1)
    words, timers = np.zeros(1, dtype=np.uint64), np.zeros(1)
    root = add_node(tree, words, timers, 0.0, 0, -1, RUNNING, np.uint64(1))
    add_chance_nodes(tree, root, np.array([1]), 1)
    j = tree.cn0[root]
    tree.c_init[j], tree.c_init_n[j], tree.c_det[j] = q0, visits, det
    for k, (count, reward, value) in enumerate(children):
        words[0] = k + 1  # distinct states
        ch = add_node(tree, words, timers, 1.0, 1, 1, RUNNING, np.uint64(k + 2))
        tree.count[ch], tree.reward[ch], tree.v[ch] = count, reward, value
        tree.sibling[ch] = tree.c_child[j]
        tree.c_child[j] = ch
    return tree, root, j


def test_the_initial_value_stays_as_pseudo_counts():
    # two lucky samples of a risky decision: the outcomes say 89, the initial value of 8
    # samples 9; with K = 4 virtual visits, Q = (4·9 + 2·89) / (4 + 2)
    tree, root, j = _decision([(1, -1.0, 90.0), (1, -1.0, 90.0)], 9.0, 4, det=0)
    assert chance_value(tree, root, j, 1.0, MAXUCT, OFF) == pytest.approx(89.0)
    assert chance_value(tree, root, j, 1.0, MAXUCT, RANDOM) == pytest.approx((36 + 178) / 6)
    assert chance_value(tree, root, j, 1.0, MAXUCT, ALL) == pytest.approx((36 + 178) / 6)
    # the outcomes weigh by their counts, the discount applies to the children's values
    tree, root, j = _decision([(3, 1.0, 10.0), (1, 0.0, -20.0)], 2.0, 2, det=0)
    sampled = (3 * (1 + 0.5 * 10) + 1 * (0 + 0.5 * -20)) / 4
    assert chance_value(tree, root, j, 0.5, MAXUCT, OFF) == pytest.approx(sampled)
    assert chance_value(tree, root, j, 0.5, MAXUCT, RANDOM) == pytest.approx(
        (2 * 2.0 + 4 * sampled) / 6
    )


def test_a_deterministic_decision_keeps_its_prior_only_with_all():
    # its one child refines the initial value itself: `random` leaves it out
    tree, root, j = _decision([(5, -1.0, 50.0)], 97.0, 1, det=1)
    assert chance_value(tree, root, j, 1.0, MAXUCT, RANDOM) == pytest.approx(49.0)
    assert chance_value(tree, root, j, 1.0, MAXUCT, ALL) == pytest.approx((97 + 5 * 49) / 6)


def test_init_prior_is_validated():
    with pytest.raises(ValueError, match="init_prior must be one of none, all, random"):
        THTSOptions(init_prior="sometimes")  # type: ignore[arg-type]
