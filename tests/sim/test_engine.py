"""The fast engine's own behaviour: protocol details the agreement replay does not isolate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS
from testsupport import load_task as task_of
from testsupport import task_from_text as task_from

from relplan.ground import GroundTask
from relplan.sim import (
    BatchState,
    ChainingError,
    FastEngine,
    RecordingDraws,
    ReferenceBatch,
    RngBatchDraws,
    make_simulator,
)
from relplan.sim.episodes import random_decisions

FIXTURES = Path(__file__).resolve().parent / "fixtures"
FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


@pytest.fixture(scope="module")
def toolbox() -> GroundTask:
    return task_of(DOMAINS / "toolbox.rules")


def test_make_simulator_kinds(toolbox: GroundTask) -> None:
    assert isinstance(make_simulator(toolbox), FastEngine)
    assert isinstance(make_simulator(toolbox, "reference"), ReferenceBatch)
    with pytest.raises(ValueError, match="unknown simulator"):
        make_simulator(toolbox, "quantum")


def test_reset_is_the_start_state(toolbox: GroundTask) -> None:
    bs = FastEngine(toolbox).reset(5, np.random.default_rng(0))
    assert bs.facts.shape == (5, 108)
    for b in range(5):
        assert set(np.flatnonzero(bs.facts[b])) == set(toolbox.init)
    assert not bs.done.any() and (bs.steps == 0).all() and (bs.last == -1).all()


LONGEST = """
domain longest
types { t }
objects { A : t }
predicates { (trigger t) }
activities { (act t) }
DecisionRule go { X: t { (trigger X)! } { (trigger X) } }
Rule short { X: t { (trigger X) } { (trigger X)! (act X)=0.5 } }
Rule long { X: t { (trigger X) } { (trigger X)! (act X)=2.0 } }
Rule ended { X: t { (Terminate act X) } { (Terminate act X)! (act X)! } }
start { }
goal { (trigger A) (act A)! }
"""


@pytest.mark.parametrize("kind", ["fast", "reference"])
def test_two_rules_starting_one_activity_the_longest_wins(kind: str) -> None:
    task = task_from(LONGEST)
    sim = make_simulator(task, kind)
    rng = np.random.default_rng(0)
    bs = sim.reset(3, rng)
    go = task.decision_index("go A")
    sim.step(bs, np.full(3, go), rng)
    act = task.fact_index["(act A)"]
    assert (bs.timers[:, act] == 2.0).all()
    assert bs.facts[:, act].all() and not bs.facts[:, task.fact_index["(trigger A)"]].any()
    # WAIT runs the activity to its end: 2 time units, then `ended` removes it.
    sim.step(bs, np.zeros(3, dtype=np.int64), rng)
    assert (bs.time == 2.0).all() and not bs.facts[:, act].any()
    assert (bs.timers == 0).all()


def test_idle_wait_takes_one_time_unit(toolbox: GroundTask) -> None:
    eng = FastEngine(toolbox)
    rng = np.random.default_rng(1)
    bs = eng.reset(4, rng)
    before = bs.facts.copy()
    rewards = eng.step(bs, np.zeros(4, dtype=np.int64), rng)
    assert (bs.time == 1.0).all() and np.array_equal(bs.facts, before)
    assert (rewards == -1.0).all()  # step_cost 1, time_cost 0


def test_done_rows_stay_unchanged_with_reward_zero(toolbox: GroundTask) -> None:
    eng = FastEngine(toolbox)
    rng = np.random.default_rng(2)
    bs = eng.reset(64, rng)
    while not bs.done.any():
        eng.step(bs, random_decisions(eng.applicable(bs), rng), rng)
    done = bs.done.copy()
    frozen = bs.take(np.flatnonzero(done))
    app = eng.applicable(bs)
    assert not app[done].any() and app[~done, 0].all()  # WAIT for every live row
    rewards = eng.step(bs, random_decisions(app, rng), rng)
    assert (rewards[done] == 0).all()
    after = bs.take(np.flatnonzero(done))
    for f in FIELDS:
        assert np.array_equal(getattr(frozen, f), getattr(after, f)), f


def test_draw_order_one_decision_draw_then_one_per_round(toolbox: GroundTask) -> None:
    eng = FastEngine(toolbox)
    rec = RecordingDraws(RngBatchDraws(np.random.default_rng(3)))
    bs = eng.reset(8, rec)
    assert rec.log == []  # nothing fires in the start state: no round is drawn
    grasp = toolbox.decision_index("activate_grasping A1 Handle")
    eng.step(bs, np.full(8, grasp), rec)
    assert [(k, u.shape) for k, u in rec.log] == [("decision", (8,))]
    rec.log.clear()
    eng.step(bs, np.zeros(8, dtype=np.int64), rec)  # WAIT: the grasp ends, one round fires
    assert [(k, u.shape) for k, u in rec.log] == [("decision", (8,)), ("round", (8, 39))]


def test_same_seed_same_rollouts(toolbox: GroundTask) -> None:
    def run(seed: int) -> BatchState:
        eng = FastEngine(toolbox)
        rng = np.random.default_rng(seed)
        bs = eng.reset(32, rng)
        for _ in range(30):
            eng.step(bs, random_decisions(eng.applicable(bs), rng), rng)
        return bs

    a, b, c = run(5), run(5), run(6)
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.facts, c.facts)


def test_applicable_follows_edits_of_the_batch(toolbox: GroundTask) -> None:
    """applicable() may reuse what the last step computed, but never for changed facts."""
    eng = FastEngine(toolbox)
    rng = np.random.default_rng(4)
    bs = eng.reset(4, rng)
    first = eng.applicable(bs)
    bs.facts[0, toolbox.fact_index["(free A1)"]] = False
    again = eng.applicable(bs)
    ref = ReferenceBatch(toolbox).applicable(bs)
    assert np.array_equal(again, ref) and not np.array_equal(again, first)
    again[:] = False  # the caller owns the returned array
    assert eng.applicable(bs).any()


def test_take_and_from_states_round_trip(toolbox: GroundTask) -> None:
    eng = FastEngine(toolbox)
    rng = np.random.default_rng(7)
    bs = eng.reset(50, rng)
    for _ in range(6):
        eng.step(bs, random_decisions(eng.applicable(bs), rng), rng)
    rows = [3, 3, 10, 49]
    taken = bs.take(rows)
    rebuilt = BatchState.from_states(toolbox, [bs.state(b) for b in rows])
    for f in ("facts", "timers", "time", "steps", "last"):
        assert np.array_equal(getattr(taken, f), getattr(rebuilt, f)), f
    # States carry no end flags; with them copied, both batches offer the same decisions.
    for f in ("success", "dead_end", "truncated"):
        getattr(rebuilt, f)[:] = getattr(taken, f)
    assert np.array_equal(eng.applicable(taken), ReferenceBatch(toolbox).applicable(rebuilt))


def test_dense_product_agrees_with_sparse(toolbox: GroundTask) -> None:
    sparse, dense = FastEngine(toolbox), FastEngine(toolbox, dense=True)
    rng = np.random.default_rng(8)
    bs = sparse.reset(40, rng)
    for _ in range(15):
        app = sparse.applicable(bs)
        assert np.array_equal(app, dense.applicable(bs.copy()))
        sparse.step(bs, random_decisions(app, rng), rng)


def test_bad_decisions_are_rejected(toolbox: GroundTask) -> None:
    eng = FastEngine(toolbox)
    rng = np.random.default_rng(0)
    bs = eng.reset(2, rng)
    with pytest.raises(ValueError, match="out of range"):
        eng.step(bs, np.array([0, 40]), rng)
    with pytest.raises(ValueError, match="expected 2 decisions"):
        eng.step(bs, np.array([0]), rng)


@pytest.mark.parametrize("kind", ["fast", "reference"])
def test_chaining_loop_raises_naming_the_rules(kind: str) -> None:
    task = task_of(FIXTURES / "looping.rules")
    sim = make_simulator(task, kind)
    with pytest.raises(ChainingError) as info:
        sim.reset(3, np.random.default_rng(0))
    assert info.value.rounds == 20
    assert "turn_off X" in info.value.rules
    if kind == "fast":
        assert set(info.value.rules) == {"turn_on X", "turn_off X"}
