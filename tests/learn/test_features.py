"""Features F, FF2, FA, FF2A: fact list, action list, and the bits of the thesis's example."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from relplan.learn.dataset import ActionRecord, StateRecord
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind, FeatureSpace, pair_index, parse_kind

# The thesis's start state (section 4, "consists of nine facts") ...
START = [
    "(agent A1)", "(free A1)", "(agent A2)", "(free A2)", "(agent A3)", "(free A3)",
    "(object Handle)", "(object Long1)", "(object Long2)",
]  # fmt: skip
# ... and the second state of its dataset: activate_grasping A3 Long1 was taken first (Fig. 4.1).
SECOND = [
    "(agent A1)", "(free A1)", "(agent A2)", "(free A2)", "(agent A3)",
    "(object Handle)", "(object Long1)", "(object Long2)",
    "decision(activate_grasping A3 Long1)", "(grasping A3 Long1)=5", "(busy A3)", "(busy Long1)",
]  # fmt: skip


def act(name: str, best: float | None = 1.0, n: int = 1) -> ActionRecord:
    return ActionRecord(action=name, best=best if n else None, mean=best if n else None, rollouts=n)


def state(facts, actions=(), step=0) -> StateRecord:
    return StateRecord(
        domain="toolbox",
        domain_hash="h",
        episode=0,
        step=step,
        facts=list(facts),
        actions=list(actions),
    )


def thesis_records() -> list[StateRecord]:
    third = [f.replace("=5", "=4") for f in SECOND if not f.startswith("decision")] + [
        "decision(WAIT)"
    ]
    return [
        state(START, [act("WAIT", 80), act("activate_grasping A3 Long1", 86)]),
        state(SECOND, [act("WAIT", 85), act("activate_grasping A1 Handle", 84)], step=1),
        state(third, [act("WAIT", 86)], step=2),
    ]


def test_fact_list_is_first_seen_order_with_durations_ignored() -> None:
    space = FeatureSpace.from_records("F", thesis_records())
    assert list(space.facts[:9]) == START
    assert list(space.facts[9:]) == [
        "decision(activate_grasping A3 Long1)",
        "(grasping A3 Long1)",  # =5 and =4 are the same fact: stored once, without duration
        "(busy A3)",
        "(busy Long1)",
        "decision(WAIT)",
    ]
    assert space.actions == ("WAIT", "activate_grasping A3 Long1", "activate_grasping A1 Handle")


def test_thesis_start_state_bits_by_hand() -> None:
    """Section 4.2: the nine start-state facts are 1, decision(activate_grasping A3 Long1)
    and everything after it are 0."""
    space = FeatureSpace.from_records("F", thesis_records())
    phi = space.encode_states([state(START)]).toarray()[0]
    assert phi.tolist() == [1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0]
    phi2 = space.encode_states([state(SECOND)]).toarray()[0]
    assert phi2.tolist() == [1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 0]  # (free A3) is gone


def test_unknown_fact_maps_to_nothing() -> None:
    space = FeatureSpace.from_records("F", thesis_records())
    phi = space.encode_states(
        [state(["(free A1)", "(hasscrew A2)", "decision(activate_fixing A1 X Y)"])]
    )
    assert phi.toarray()[0].tolist() == [0, 1] + [0] * 12


def test_ff2_pairs_are_the_products_of_fact_bits() -> None:
    recs = thesis_records()
    space = FeatureSpace.from_records("FF2", recs)
    n = space.n_facts
    assert space.n_features == n + n * (n - 1) // 2
    X = space.encode_states(recs).toarray()
    for row, r in zip(X, recs, strict=True):
        f = space.encode_states([r]).toarray()[0][:n]
        assert row[:n].tolist() == f.tolist()
        for i, j in itertools.combinations(range(n), 2):
            assert row[n + pair_index(np.int64(i), np.int64(j), n)] == f[i] * f[j]
    # every pair position is hit exactly once by the enumeration
    idx = [
        int(pair_index(np.int64(i), np.int64(j), n)) for i, j in itertools.combinations(range(n), 2)
    ]
    assert sorted(idx) == list(range(n * (n - 1) // 2))
    assert (
        space.column_name(n + pair_index(np.int64(0), np.int64(1), n)) == "(agent A1) & (free A1)"
    )


def test_fa_rows_are_state_action_pairs_with_one_action_bit() -> None:
    recs = thesis_records()
    space = FeatureSpace.from_records("FA", recs)
    d = space.design(recs)
    assert d.X.shape == (5, space.n_facts + 3)
    assert d.y.tolist() == [80, 86, 85, 84, 86]
    assert d.groups.tolist() == [0, 0, 1, 1, 2]
    X = d.X.toarray()
    assert X[:, space.n_facts :].tolist() == [[1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [1, 0, 0]]
    assert (X[0, : space.n_facts] == X[1, : space.n_facts]).all()


def test_ff2a_is_ff2_plus_actions() -> None:
    recs = thesis_records()
    ff2 = FeatureSpace.from_records("FF2", recs)
    ff2a = FeatureSpace.from_records("FF2A", recs)
    assert ff2a.n_features == ff2.n_features + 3
    X = ff2a.design(recs).X.toarray()
    S = ff2.encode_states(recs).toarray()
    assert (X[0, : ff2.n_features] == S[0]).all() and (X[2, : ff2.n_features] == S[1]).all()
    assert X[3, ff2a.action_offset + 2] == 1


def test_fxa_repeats_the_fact_bits_in_the_action_block() -> None:
    recs = thesis_records()
    fa = FeatureSpace.from_records("FA", recs)
    fxa = FeatureSpace.from_records("FxA", recs)
    n, m = fxa.n_facts, len(fxa.actions)
    assert fxa.n_features == n + m + n * m and fxa.interaction_offset == n + m
    X = fxa.design(recs).X.toarray()
    assert (X[:, : n + m] == fa.design(recs).X.toarray()).all()  # FA is FxA's first part
    acts = [[1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [1, 0, 0]]
    for row, onehot in enumerate(acts):
        a = onehot.index(1)
        block = X[row, n + m :].reshape(m, n)
        assert (block[a] == X[row, :n]).all()  # the state's facts, in the action's block
        assert block[[b for b in range(m) if b != a]].sum() == 0  # nothing in the others
    first = fxa.facts[0]
    assert fxa.column_name(n + m + 2 * n) == f"{first} & action {fxa.actions[2]}"
    assert fxa.column_name(n + 1) == f"action {fxa.actions[1]}"
    assert parse_kind("fxa") is FeatureKind.FxA and FeatureKind.FxA.target == "Q"


def test_v_targets_are_max_over_actions_and_final_states_give_no_row() -> None:
    recs = thesis_records() + [
        state(START, [], step=3),
        state(START, [act("WAIT", None, 0)], step=4),
    ]
    d = FeatureSpace.from_records("F", recs).design(recs)
    assert d.y.tolist() == [86, 85, 86]
    assert d.groups.tolist() == [0, 1, 2]


def test_data_without_targets_are_an_error() -> None:
    finals = [state(START, [])]
    with pytest.raises(LearnError, match="no state with a rollout"):
        FeatureSpace.from_records("F", finals).design(finals)
    untried = [state(START, [act("WAIT", None, 0)])]
    with pytest.raises(LearnError, match="no state-action pair"):
        FeatureSpace.from_records("FA", untried).design(untried)
    with pytest.raises(LearnError, match="unknown feature kind"):
        parse_kind("FX")
    assert parse_kind("ff2a") is FeatureKind.FF2A


def test_on_collected_toolbox_data(toolbox_dataset) -> None:
    recs = toolbox_dataset.records
    space = FeatureSpace.from_records("FA", recs)
    # the start state is the first record: its facts open the fact list
    assert list(space.facts[:3]) == ["(free A1)", "(free A2)", "(free A3)"]
    assert all("=" not in f for f in space.facts)
    d = space.design(recs)
    assert d.X.shape[0] == toolbox_dataset.n_pairs
    assert set(np.unique(d.X.data)) == {1.0}


def _counted(name: str, best: float, successes: int, n: int = 4) -> ActionRecord:
    return ActionRecord(action=name, best=best, mean=best, rollouts=n, successes=successes)


def test_drop_unreached_leaves_out_targets_no_rollout_reached_the_goal_for() -> None:
    recs = [
        state(START, [_counted("WAIT", 80, 2), _counted("activate_grasping A3 Long1", -100, 0)]),
        state(
            SECOND, [_counted("WAIT", -100, 0), _counted("activate_grasping A1 Handle", -101, 0)]
        ),
        state(START, [], step=2),  # final: no row either way
    ]
    f = FeatureSpace.from_records("F", recs)
    assert f.design(recs).y.tolist() == [80, -100]
    d = f.design(recs, drop_unreached=True)
    assert d.y.tolist() == [80] and d.groups.tolist() == [0] and d.dropped == 1
    fa = FeatureSpace.from_records("FA", recs)
    d = fa.design(recs, drop_unreached=True)
    assert d.y.tolist() == [80] and d.dropped == 3
    with pytest.raises(LearnError, match="no rollout of any state"):
        f.design(recs[1:], drop_unreached=True)
    old = [state(START, [act("WAIT", 80, 3)])]  # collected before success counts existed
    with pytest.raises(LearnError, match="no success counts"):
        f.design(old, drop_unreached=True)
    assert f.design(old).y.tolist() == [80]
