"""The exact successor distributions agree with the sampling reference interpreter."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from testsupport import DOMAINS, load_task
from testsupport import task_from_text as _task

from relplan.ground.task import GroundTask
from relplan.sim import reference as R
from relplan.sim.outcomes import (
    from_mask,
    initial_distribution,
    outcome_probabilities,
    successors,
    to_mask,
)

# Every corner of the chaining semantics in one small task (see the file's comment).
COINS = (Path(__file__).resolve().parent / "data" / "coins.rules").read_text("utf-8")


def _domain_task(name: str) -> GroundTask:
    return load_task(DOMAINS / name)


def _random_states(task: GroundTask, rng: np.random.Generator, n: int) -> list[R.State]:
    """States visited by random walks of the reference interpreter (terminal ones left out)."""
    out: list[R.State] = []
    while len(out) < n:
        draws = R.RngDraws(rng)
        state = R.reset(task, draws)
        for _ in range(int(rng.integers(0, 25))):
            step = R.step(task, state, int(rng.choice(R.applicable(task, state))), draws)
            if step.done:
                break
            state = step.state
        out.append(state)
    return out


def _check_against_sampling(
    task: GroundTask, state: R.State, decision: int, rng: np.random.Generator, n: int
) -> None:
    dist = successors(task, state, decision)
    assert dist and all(p > 0 for p, _ in dist)
    assert math.isclose(sum(p for p, _ in dist), 1.0, abs_tol=1e-12)
    support = {step: p for p, step in dist}
    assert len(support) == len(dist), "identical results must be merged"
    counts: Counter[R.Step] = Counter()
    draws = R.RngDraws(rng)
    for _ in range(n):
        step = R.step(task, state, decision, draws)
        assert step in support, f"sampled a step outside the support: {step}"
        counts[step] += 1
    for step, p in support.items():
        # 5 standard deviations (plus a little for tiny p): fails only if the model is wrong
        sd = math.sqrt(p * (1 - p) / n)
        assert abs(counts[step] / n - p) <= 5 * sd + 2 / n, (step, counts[step] / n, p)


def test_outcome_probabilities_follow_choose_outcome() -> None:
    assert outcome_probabilities([0.9, 0.1]) == pytest.approx([0.9, 0.1])
    assert outcome_probabilities([1.0]) == [1.0]
    assert outcome_probabilities([0.2, 0.3]) == pytest.approx([0.2, 0.8])  # last takes the rest
    assert outcome_probabilities([0.7, 0.7, 0.2]) == pytest.approx([0.7, 0.3, 0.0])
    assert outcome_probabilities([0.0, 1.0]) == [0.0, 1.0]


@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5),
    st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=50, max_size=50),
)
def test_outcome_probabilities_are_the_measure_choose_outcome_assigns(
    probs: list[float], us: list[float]
) -> None:
    exact = outcome_probabilities(probs)
    assert math.isclose(sum(exact), 1.0, abs_tol=1e-9)
    for u in us:
        # the chosen outcome's interval must contain u, so it has positive probability
        # unless u sits exactly on an interval boundary
        i = R.choose_outcome(probs, u)
        lo = sum(exact[:i])
        assert lo - 1e-12 <= u <= lo + exact[i] + 1e-12


def test_masks_round_trip() -> None:
    facts = frozenset({0, 3, 64, 65, 200})
    assert from_mask(to_mask(facts)) == facts
    assert from_mask(0) == frozenset()


def test_initial_distribution_matches_reset() -> None:
    task = _task(COINS)
    init = initial_distribution(task)
    # sprout: C1 up or down (1/2 each); after "up", count fires in the next round:
    # counted (0.3) or nothing (0.7, which ends the chaining)
    assert sorted(p for p, _ in init) == pytest.approx([0.15, 0.35, 0.5])
    states = {s for _, s in init}
    rng = np.random.default_rng(3)
    seen = Counter(R.reset(task, R.RngDraws(rng)) for _ in range(1000))
    assert set(seen) == states
    for p, s in init:
        assert abs(seen[s] / 1000 - p) < 5 * math.sqrt(p * (1 - p) / 1000)


def test_initial_distribution_toolbox_is_the_start() -> None:
    task = _domain_task("toolbox.rules")
    [(p, state)] = initial_distribution(task)
    assert p == 1.0
    assert state == R.reset(task, R.RngDraws(np.random.default_rng(0)))


def test_coins_every_decision_matches_sampling() -> None:
    task = _task(COINS)
    rng = np.random.default_rng(11)
    for state in _random_states(task, rng, 12):
        for d in R.applicable(task, state):
            _check_against_sampling(task, state, d, rng, 300)


def test_coins_joint_round_is_a_product() -> None:
    """Both coins land in the same WAIT: four landing combinations in one round, then
    `count` rounds that go on only while some coin gets counted."""
    task = _task(COINS)
    spinning = sorted(task.fact_index[f"(spinning {c})"] for c in ("C1", "C2"))
    state = R.State(frozenset(spinning), tuple((f, 1.0) for f in spinning))
    dist = successors(task, state, 0)  # WAIT: both spins end after 1.0
    assert all(s.duration == 1.0 for _, s in dist)
    assert math.isclose(sum(p for p, _ in dist), 1.0)
    up = [task.fact_index[f"(up {c})"] for c in ("C1", "C2")]
    assert sum(p for p, s in dist if all(f in s.state.facts for f in up)) == pytest.approx(0.25)
    # lucky (the goal) needs both counted: both at once (0.09) or one, then the other
    # in a later round (2 * 0.21 * 0.3); a round in which neither is counted ends chaining
    assert sum(p for p, s in dist if s.success) == pytest.approx(0.25 * (0.09 + 2 * 0.21 * 0.3))
    assert sum(p for p, s in dist if s.dead_end) == pytest.approx(0.25)  # both down
    _check_against_sampling(task, state, 0, np.random.default_rng(5), 3000)


@pytest.mark.parametrize("name", sorted(p.name for p in DOMAINS.glob("*.rules")))
def test_domain_random_states_match_sampling(name: str) -> None:
    task = _domain_task(name)
    rng = np.random.default_rng(7)
    for state in _random_states(task, rng, 6):
        for d in R.applicable(task, state)[:12]:
            _check_against_sampling(task, state, d, rng, 200)


def test_chaining_loop_raises() -> None:
    task = _task(
        """
        domain loop
        predicates { (a) (b) (go) }
        options { max_chaining = 5 }
        DecisionRule start { { (go) } { (go)! (a) } }
        Rule flip { { (a) } { (a)! (b) } }
        Rule flop { { (b) } { (b)! (a) } }
        start { (go) }
        goal { (a) (b) }
        """
    )
    state = R.reset(task, R.RngDraws(np.random.default_rng(0)))
    d = task.decision_index("start")
    with pytest.raises(R.ChainingError) as exc:
        successors(task, state, d)
    assert "flip" in str(exc.value) or "flop" in str(exc.value)
    with pytest.raises(R.ChainingError):
        R.step(task, state, d, R.RngDraws(np.random.default_rng(0)))


# Corners mutation testing found untested (docs/testing.md): outcomes that meet again after
# chaining, a start shorter than 1, two rules starting one activity in the same round, a
# running activity deleted, a chain exactly one round longer than max_chaining, and two
# activities whose ends are exactly EPS apart.
EDGES = """
domain edges
predicates { (go) (x) (y) (lit) (trig) (c1) (c2) (c3) (c4) }
activities { (tick) (tock) (act) }
options { max_chaining = 2 }
DecisionRule meet { { (go) } { (go)! (x) } { (go)! (y) } p=[0.3 0.7] }
Rule from_x { { (x) } { (x)! (lit) } }
Rule from_y { { (y) } { (y)! (lit) } }
DecisionRule half { { (go) } { (go)! (tick)=0.5 } }
DecisionRule cancel { { (tick) } { (tick)! } }
DecisionRule both { { (go) } { (go)! (trig) } }
Rule long { { (trig) } { (trig)! (act)=3.0 } }
Rule short { { (trig) } { (trig)! (act)=2.0 } }
DecisionRule chain3 { { (go) } { (go)! (c1) } }
Rule r1 { { (c1) } { (c1)! (c2) } }
Rule r2 { { (c2) } { (c2)! (c3) } }
Rule r3 { { (c3) } { (c3)! (c4) } }
DecisionRule close { { (go) } { (go)! (tick)=0.000000001 (tock)=0.000000002 } }
start { (go) }
goal { (c4) (lit) }
"""


def _only(task: GroundTask, state: R.State, decision: str) -> R.Step:
    """The decision's one successor (with probability 1), checked against sampling."""
    d = task.decision_index(decision)
    dist = successors(task, state, d)
    assert [p for p, _ in dist] == [pytest.approx(1.0)], dist
    _check_against_sampling(task, state, d, np.random.default_rng(3), 50)
    return dist[0][1]


def test_outcome_edges_agree_with_sampling_and_by_hand() -> None:
    task = _task(EDGES)
    f = task.fact_index
    start = R.reset(task, R.RngDraws(np.random.default_rng(0)))
    # both outcomes of `meet` become {lit} after chaining: one successor, probability 1
    assert _only(task, start, "meet").state.facts == {f["(lit)"]}
    # a start shorter than 1 keeps its duration
    ticking = _only(task, start, "half").state
    assert ticking.timers == ((f["(tick)"], 0.5),)
    # deleting a running activity deletes its timer
    cancelled = _only(task, ticking, "cancel").state
    assert (cancelled.facts, cancelled.timers) == (frozenset(), ())
    # two rules start `act` in one round: the longer duration wins, whatever the order
    assert _only(task, start, "both").state.timers == ((f["(act)"], 3.0),)
    # r1, r2, r3 change the state in 3 rounds: allowed with max_chaining = 2 (rounds 0..2)
    assert _only(task, start, "chain3").state.facts == {f["(c4)"]}
    # ends EPS apart are one event: WAIT ends both
    closing = _only(task, start, "close").state
    ends = _only(task, closing, "WAIT")
    assert ends.duration == 1e-9 and ends.state.timers == ()
    assert ends.state.facts == {
        f["(tick)"],
        f["(tock)"],
        f["(Terminate tick)"],
        f["(Terminate tock)"],
    }


def test_chaining_error_names_the_limit() -> None:
    task = _task(EDGES.replace("max_chaining = 2", "max_chaining = 1"))
    start = R.reset(task, R.RngDraws(np.random.default_rng(0)))
    with pytest.raises(R.ChainingError) as exc:
        successors(task, start, task.decision_index("chain3"))
    assert exc.value.rounds == 1 and "after 1 rounds" in str(exc.value)


# A world rule that starts an activity of random (discrete) length while chaining: the
# end of `first` starts `second` for 1 or 2 time units.
RELAY = """
domain relay
predicates { (go) (done) }
activities { (first) (second) }
options { wait = on horizon = 10 }
rewards { goal = 1 }
DecisionRule start { { (go)! } { (first)=1.0 (go) } }
Rule { { (Terminate first) }
  { (Terminate first)! (first)! (second)=discrete(1.0 2.0 p=[.25 .75]) } }
Rule { { (Terminate second) } { (Terminate second)! (second)! (done) } }
start { }
goal { (done) }
"""


def test_a_random_length_started_while_chaining_weights_its_branches() -> None:
    """Each chained branch's probability is the rule outcome's times the length's (a branch
    of the chaining frontier with probability q, a length drawn with r: q * r)."""
    task = _task(RELAY)
    second = task.fact_index["(second)"]
    started = _only(task, R.reset(task, R.RngDraws(np.random.default_rng(0))), "start").state
    wait = task.decision_index("WAIT")
    dist = sorted((s.state.timers, p) for p, s in successors(task, started, wait))
    assert dist == [
        (((second, 1.0),), pytest.approx(0.25)),
        (((second, 2.0),), pytest.approx(0.75)),
    ]
    _check_against_sampling(task, started, wait, np.random.default_rng(4), 400)
