"""The exact solver: hand-computable MDPs, an independent value iteration, the toolbox."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS, load_task
from testsupport import task_from_text as _task

from relplan.ground.task import GroundTask
from relplan.plan.exact import Solution, StateSpaceTooLarge, solve
from relplan.sim import reference as R
from relplan.sim.batch import BatchState
from relplan.sim.outcomes import initial_distribution, successors


def _domain(name: str) -> GroundTask:
    return load_task(DOMAINS / name)


def _start(task: GroundTask) -> R.State:
    return R.reset(task, R.RngDraws(np.random.default_rng(0)))


@pytest.fixture(scope="module")
def toolbox() -> Solution:
    return solve(_domain("toolbox.rules"))


# -- the acceptance figures ----------------------------------------------------------------


def test_toolbox_optimum_is_thirteen_decisions(toolbox: Solution) -> None:
    assert toolbox.min_decisions == 13
    assert toolbox.success_probability == 1.0
    # a failed grasp (p = 0.1) costs extra decisions, so the expectation is above 13
    assert toolbox.expected_decisions is not None
    assert 13.0 < toolbox.expected_decisions < 15.0
    # return = goal 100 - one per decision, and the optimal policy always succeeds
    assert toolbox.expected_return == pytest.approx(100.0 - toolbox.expected_decisions, abs=1e-6)
    assert toolbox.reachable_states > 1000
    assert all(c.converged for c in toolbox.convergence.values())
    assert toolbox.policy_success_probability == pytest.approx(1.0)
    assert toolbox.policy_expected_decisions == pytest.approx(toolbox.expected_decisions)
    assert toolbox.value(_start(toolbox.task)) == pytest.approx(toolbox.expected_return)


def test_toolbox_sampled_trajectories_average_to_the_expectation(toolbox: Solution) -> None:
    rng = np.random.default_rng(2024)
    runs = [toolbox.sample_trajectory(rng) for _ in range(300)]
    assert all(t.success for t in runs)
    assert min(len(t.steps) for t in runs) == 13
    mean_return = float(np.mean([t.discounted_return for t in runs]))
    sd = float(np.std([t.discounted_return for t in runs]))
    assert abs(mean_return - toolbox.expected_return) < 5 * sd / math.sqrt(len(runs)) + 1e-9
    mean_len = float(np.mean([len(t.steps) for t in runs]))
    assert abs(mean_len - toolbox.expected_decisions) < 5 * sd / math.sqrt(len(runs)) + 1e-9


def test_trajectory_is_seeded(toolbox: Solution) -> None:
    a = toolbox.sample_trajectory(np.random.default_rng(5)).to_json()
    b = toolbox.sample_trajectory(np.random.default_rng(5)).to_json()
    assert a == b
    assert a["decisions"][0] == toolbox.task.decisions[toolbox.first_decision()].name


def test_q_values_and_batch_lookups_agree(toolbox: Solution) -> None:
    task = toolbox.task
    rng = np.random.default_rng(9)
    states: list[R.State] = []
    draws = R.RngDraws(rng)
    state = R.reset(task, draws)
    while len(states) < 40:
        states.append(state)
        step = R.step(task, state, int(rng.choice(R.applicable(task, state))), draws)
        state = R.reset(task, draws) if step.done else step.state
    for s in states:
        q = toolbox.q_values(s)
        assert sorted(q) == R.applicable(task, s)
        assert max(q.values()) == pytest.approx(toolbox.value(s))
        best = toolbox.best_decision(s)
        assert best is not None and q[best] == pytest.approx(toolbox.value(s))
        # Q* is the expectation of reward + V* over the exact successors
        for d, qd in q.items():
            expect = sum(
                p * (st.reward + (0.0 if st.success or st.dead_end else toolbox.value(st.state)))
                for p, st in successors(task, s, d)
            )
            assert qd == pytest.approx(expect, abs=1e-9)
    bs = BatchState.from_states(task, states)
    assert np.allclose(toolbox.state_values(bs), [toolbox.value(s) for s in states])
    table = toolbox.action_values(bs)
    for b, s in enumerate(states):
        q = toolbox.q_values(s)
        for d in range(task.n_decisions):
            if d in q:
                assert table[b, d] == pytest.approx(q[d])
            else:
                assert np.isnan(table[b, d])


def test_unknown_state_is_a_key_error(toolbox: Solution) -> None:
    with pytest.raises(KeyError, match="not in the solved state space"):
        toolbox.value(R.State(frozenset(range(toolbox.task.n_facts))))


def test_too_many_states_is_a_clear_error() -> None:
    task = _domain("toolbox.rules")
    with pytest.raises(StateSpaceTooLarge) as exc:
        solve(task, max_states=100)
    assert "more than 100 states" in exc.value.message
    assert "--max-states" in exc.value.hint


# -- small MDPs with known answers ---------------------------------------------------------

RETRY = """
domain retry
predicates { (won) }
options { wait = off  discount = %(discount)s  horizon = %(horizon)s }
rewards { goal = 10  step_cost = 1 }
DecisionRule try { { (won)! } { (won) } { } p=[.25 .75] }
goal { (won) }
"""


def test_geometric_retry() -> None:
    sol = solve(_task(RETRY % {"discount": 1.0, "horizon": 100}))
    assert sol.reachable_states == 2
    assert sol.min_decisions == 1
    assert sol.success_probability == 1.0
    assert sol.expected_decisions == pytest.approx(4.0)
    assert sol.expected_return == pytest.approx(10.0 - 4.0)


def test_geometric_retry_discounted() -> None:
    sol = solve(_task(RETRY % {"discount": 0.9, "horizon": 100}))
    # V = .25 * 9 + .75 * (-1 + .9 V)
    assert sol.expected_return == pytest.approx(1.5 / 0.325, abs=1e-8)


def test_geometric_retry_with_horizon() -> None:
    sol = solve(_task(RETRY % {"discount": 1.0, "horizon": 3}), include_horizon=True)
    p = 1 - 0.75**3
    assert sol.success_probability == pytest.approx(p)
    assert sol.expected_decisions == pytest.approx(
        sum(k * 0.25 * 0.75 ** (k - 1) for k in (1, 2, 3)) / p
    )
    # V_t = 1.5 + .75 V_{t-1}, V_0 = 0
    assert sol.expected_return == pytest.approx(3.46875)
    start = _start(sol.task)
    assert sol.value(start) == pytest.approx(3.46875)
    later = R.State(start.facts, start.timers, steps=2)  # one decision left
    assert sol.value(later) == pytest.approx(1.5)
    assert sol.q_values(R.State(start.facts, start.timers, steps=3)) == {}


# From the start: `gamble` wins or dies at once (1/2 each); `walk` takes ten sure decisions.
GAMBLE = """
domain gamble
predicates { (won) (dead) (at n) }
types { n }
objects { N0, N1, N2, N3, N4, N5, N6, N7, N8, N9 : n }
predicates { (next n n) (start) }
options { wait = off }
rewards { goal = 10  step_cost = 1  dead_end = 0 }
DecisionRule gamble { { (start) } { (start)! (won) } { (start)! (dead) } p=[.5 .5] }
DecisionRule enter { { (start) } { (start)! (at N1) } }
DecisionRule walk { X: n, Y: n { (at X) (next X Y) } { (at X)! (at Y) } }
DecisionRule arrive { { (at N9) } { (at N9)! (won) } }
start { (start) (next N1 N2) (next N2 N3) (next N3 N4) (next N4 N5) (next N5 N6)
        (next N6 N7) (next N7 N8) (next N8 N9) }
goal { (won) }
deadend { { (dead) } }
"""


def test_return_and_probability_criteria_differ() -> None:
    sol = solve(_task(GAMBLE))
    assert sol.min_decisions == 1  # the gamble, if it goes your way
    assert sol.success_probability == 1.0  # only by walking
    assert sol.expected_decisions == pytest.approx(10.0)  # enter, 8 walks, arrive
    # gamble: .5 * 9 + .5 * (-1) = 4 beats walking's 10 - 10 = 0
    assert sol.expected_return == pytest.approx(4.0)
    assert sol.task.decisions[sol.first_decision()].name == "gamble"
    # ... and the return-optimal policy's own figures are the gamble's
    assert sol.policy_success_probability == pytest.approx(0.5)
    assert sol.policy_expected_decisions == pytest.approx(1.0)


# Success below 1: `now` (0.6 in one decision), `later` (0.6 after two), `worse` (0.5).
CONDITIONED = """
domain conditioned
predicates { (start) (mid) (won) (dead) }
options { wait = off }
rewards { goal = 1 }
DecisionRule now { { (start) } { (start)! (won) } { (start)! (dead) } p=[.6 .4] }
DecisionRule worse { { (start) } { (start)! (won) } { (start)! (dead) } p=[.5 .5] }
DecisionRule later { { (start) } { (start)! (mid) } }
DecisionRule finish { { (mid) } { (mid)! (won) } { (mid)! (dead) } p=[.6 .4] }
start { (start) }
goal { (won) }
deadend { { (dead) } }
"""


def test_expected_decisions_among_max_probability_policies() -> None:
    sol = solve(_task(CONDITIONED))
    assert sol.success_probability == pytest.approx(0.6)
    assert sol.expected_decisions == pytest.approx(1.0)
    assert sol.expected_return == pytest.approx(0.6)


# A WAIT loop that costs nothing competes with a goal that costs 5: over proper policies
# (the criterion with discount 1) the goal wins, although looping forever "earns" 0.
ZERO_LOOP = """
domain zero_loop
predicates { (done) }
options { wait = on  discount = 1 }
rewards { goal = 0  step_cost = 0  reward -5 { { (done) } } }
DecisionRule go { { (done)! } { (done) } }
goal { (done) }
"""


def test_discount_one_optimises_over_proper_policies() -> None:
    sol = solve(_task(ZERO_LOOP))
    assert sol.expected_return == pytest.approx(-5.0)
    start = _start(sol.task)
    assert sol.task.decisions[sol.best_decision(start)].name == "go"
    assert sol.q_values(start)[0] == pytest.approx(-5.0)  # WAIT, then go


TRAP = """
domain trap
predicates { (start) (stuck) (won) }
options { wait = on }
rewards { goal = 10  step_cost = 1 }
DecisionRule fall { { (start) } { (start)! (stuck) } }
DecisionRule win { { (start) } { (start)! (won) } { } p=[.5 .5] }
start { (start) }
goal { (won) }
"""


def test_states_without_a_proper_policy_are_minus_infinity() -> None:
    task = _task(TRAP)
    sol = solve(task)
    start = _start(task)
    q = sol.q_values(start)
    assert q[task.decision_index("fall")] == -math.inf
    assert sol.expected_return == pytest.approx(10 - 2)
    assert any("no policy that ends the episode" in n for n in sol.notes)
    assert sol.to_json()["expected_return"] == pytest.approx(8.0)
    # with the horizon every value is finite
    finite = solve(task, include_horizon=True)
    assert math.isfinite(finite.q_values(start)[task.decision_index("fall")])


# -- an independent check on a task where everything is stochastic --------------------------

COINS = (Path(__file__).resolve().parents[1] / "sim" / "data" / "coins.rules").read_text("utf-8")


def _dict_value_iteration(task: GroundTask, iterations: int) -> tuple[dict, dict]:
    """Plain value iteration over reference states (keyed by facts and timers), built on
    `successors` only: the arrays, reductions and polishing of the solver are not used."""
    key = lambda s: (s.facts, s.timers)  # noqa: E731
    states: dict = {}
    frontier = [s for _, s in initial_distribution(task)]
    while frontier:
        s = frontier.pop()
        if key(s) in states:
            continue
        moves = {d: successors(task, s, d) for d in R.applicable(task, s)}
        states[key(s)] = moves
        for dist in moves.values():
            for _, st in dist:
                if not (st.success or st.dead_end) and key(st.state) not in states:
                    frontier.append(st.state)
    gamma = task.options.discount
    v = dict.fromkeys(states, 0.0)
    p = dict.fromkeys(states, 0.0)
    for _ in range(iterations):
        v = {
            k: max(
                sum(
                    q * (st.reward + (0 if st.success or st.dead_end else gamma * v[key(st.state)]))
                    for q, st in dist
                )
                for dist in moves.values()
            )
            for k, moves in states.items()
        }
        p = {
            k: max(
                sum(
                    q * (1.0 if st.success else 0.0 if st.dead_end else p[key(st.state)])
                    for q, st in dist
                )
                for dist in moves.values()
            )
            for k, moves in states.items()
        }
    return v, p


def test_matches_independent_value_iteration() -> None:
    task = _task(COINS)
    sol = solve(task)
    v, p = _dict_value_iteration(task, 400)
    assert sol.reachable_states >= len(v)
    for facts, timers in v:
        s = R.State(facts, timers)
        assert sol.value(s) == pytest.approx(v[(facts, timers)], abs=1e-8)
        assert sol.prob[sol.state_id(s)] == pytest.approx(p[(facts, timers)], abs=1e-6)
    expected = sum(q * v[(s.facts, s.timers)] for q, s in initial_distribution(task))
    assert sol.expected_return == pytest.approx(expected, abs=1e-8)


def test_goal_beyond_the_horizon() -> None:
    walk_only = "\n".join(line for line in GAMBLE.splitlines() if "DecisionRule gamble" not in line)
    assert solve(_task(walk_only)).min_decisions == 10
    short = _task(walk_only.replace("options { wait = off }", "options { wait = off horizon = 5 }"))
    sol = solve(short, include_horizon=True)
    assert sol.min_decisions is None
    assert sol.success_probability == 0.0
    assert sol.expected_decisions is None
    assert sol.expected_return == pytest.approx(-5.0)  # five steps, then the horizon


def test_unreachable_goal() -> None:
    sol = solve(_task(TRAP.replace("{ (start)! (won) } { } p=[.5 .5]", "{ (start)! (stuck) }")))
    assert sol.min_decisions is None
    assert sol.success_probability == 0.0
    assert sol.expected_decisions is None
    assert sol.to_json()["expected_return"] is None  # -inf: no proper policy at all


@pytest.mark.parametrize("name", sorted(p.name for p in DOMAINS.glob("*.rules")))
def test_every_domain_solves_consistently(name: str) -> None:
    task = _domain(name)
    if task.n_facts > 400:  # domains/delivery.rules: millions of states, by design
        pytest.skip(f"{name}: {task.n_facts} facts, built to be too large for the solver")
    try:
        sol = solve(task, max_states=60_000)
    except StateSpaceTooLarge:
        pytest.skip(f"{name}: more than 60,000 states")
    assert 0.0 <= sol.success_probability <= 1.0
    if sol.expected_decisions is not None:
        assert sol.min_decisions is not None
        assert sol.min_decisions <= sol.expected_decisions + 1e-9
    if sol.policy_success_probability is not None:
        assert sol.policy_success_probability <= sol.success_probability + 1e-9
    # the policy looks up every state the reference interpreter visits (KeyError if unknown)
    trajectory = sol.sample_trajectory(np.random.default_rng(1))
    assert trajectory.steps
    assert math.isfinite(trajectory.discounted_return)
