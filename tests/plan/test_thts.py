"""thts: the compiled THTS tree search (decision and chance nodes, backups, solved labels,
heuristic leaves and initialisation, tree reuse, budgets, determinism)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from testsupport import CHAINING_LOOP, DOMAINS, SHORTCUT, Optimist, load_task, task_from_text

from relplan.plan.episode import run_episode, run_episodes
from relplan.plan.exact import solve
from relplan.plan.protocol import make_simulator_for
from relplan.plan.random_policy import RandomPlanner
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.sim.reference import ChainingError

# tiny without the coin: every decision is deterministic, so the root can be solved
SURE = """
domain sure
types { item }
objects { A : item }
predicates { (done item) (broken item) (half item) }
options { wait = off horizon = 6 }
rewards { goal = 10 step_cost = 1 dead_end = 10 }
DecisionRule fix { X: item { (done X)! (broken X)! (half X)! } { (half X) } }
DecisionRule finish { X: item { (half X) (done X)! } { (done X) } }
DecisionRule smash { X: item { (done X)! (broken X)! } { (broken X) } }
start { }
goal { (done A) }
deadend { X: item { (broken X) } }
"""


def _start(task):
    return make_simulator_for(task).reset(1, np.random.default_rng(0))


@pytest.fixture(scope="module")
def sure():
    return task_from_text(SURE, "sure.rules")


@pytest.mark.parametrize("backup", ["mc", "maxuct"])
def test_finds_the_goal_with_exact_values(tiny, backup):
    planner = THTSPlanner(tiny, THTSOptions(rollouts=40, backup=backup))
    d = planner.plan(_start(tiny), np.random.default_rng(1))
    fix, smash = tiny.decision_index("fix A"), tiny.decision_index("smash A")
    assert d.action == fix
    assert d.q[fix] == 9.0 and d.q[smash] == -11.0  # deterministic ends, exact
    assert d.visits.sum() == d.rollouts == 40
    assert (d.visits[d.applicable] > 0).all()


def test_mean_backup_spends_most_trials_on_the_best_action(tiny):
    planner = THTSPlanner(tiny, THTSOptions(rollouts=40, backup="mc"))
    d = planner.plan(_start(tiny), np.random.default_rng(1))
    assert d.visits[tiny.decision_index("fix A")] == d.visits.max()


def test_maxuct_labels_deterministic_ends_solved_and_skips_them(tiny):
    planner = THTSPlanner(tiny, THTSOptions(rollouts=40, backup="maxuct"))
    d = planner.plan(_start(tiny), np.random.default_rng(1))
    fix, smash, flip = (tiny.decision_index(f"{a} A") for a in ("fix", "smash", "flip"))
    tree, root = planner.tree, planner.root
    cn = {int(tree.c_action[j]): j for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])}
    assert tree.c_solved[cn[fix]] and tree.c_solved[cn[smash]]
    assert not tree.c_solved[cn[flip]]  # the coin is random: never solved
    assert tree.c_det[cn[flip]] == 0 and tree.c_det[cn[fix]] == 1
    # solved decisions are not selected again: one trial each, the rest on the coin
    assert d.visits[fix] == 1 and d.visits[smash] == 1 and d.visits[flip] == 38
    # flip then fix: -1 + 9, the partial Bellman value over both outcomes
    assert d.q[flip] == pytest.approx(8.0)


def test_a_solved_root_stops_the_search_early(sure):
    planner = THTSPlanner(sure, THTSOptions(rollouts=50, backup="maxuct"))
    d = planner.plan(_start(sure), np.random.default_rng(0))
    assert d.info["solved"] == 1.0 and d.rollouts < 50
    fix, smash = sure.decision_index("fix A"), sure.decision_index("smash A")
    assert d.action == fix and d.q[fix] == 8.0 and d.q[smash] == -11.0
    # without solved labels the whole budget is spent
    d2 = THTSPlanner(sure, THTSOptions(rollouts=50, backup="maxuct", solve=False)).plan(
        _start(sure), np.random.default_rng(0)
    )
    assert d2.rollouts == 50 and d2.info["solved"] == 0.0


def test_chance_node_has_one_child_per_outcome(tiny):
    planner = THTSPlanner(tiny, THTSOptions(rollouts=60, exploration=5.0))
    planner.plan(_start(tiny), np.random.default_rng(2))
    tree, root = planner.tree, planner.root
    flip = tiny.decision_index("flip A")
    j = next(
        j
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
        if tree.c_action[j] == flip
    )
    children = []
    ch = tree.c_child[j]
    while ch >= 0:
        children.append(ch)
        ch = tree.sibling[ch]
    assert len(children) == 2  # heads and tails, keyed by the resulting state
    heads, tails = tiny.fact_index["(heads A)"], tiny.fact_index["(tails A)"]
    states = [planner.node_state(c).facts[0] for c in children]
    assert sorted((bool(f[heads]), bool(f[tails])) for f in states) == [
        (False, True),
        (True, False),
    ]
    assert all(tree.reward[c] == -1.0 for c in children)
    assert sum(int(tree.count[c]) for c in children) == tree.c_n[j]


def test_tree_is_reused_for_the_actual_outcome(toolbox):
    sim = make_simulator_for(toolbox)
    planner = THTSPlanner(toolbox, THTSOptions(rollouts=60))
    rng = np.random.default_rng(3)
    bs = sim.reset(1, rng)
    d = planner.plan(bs, rng)
    sim.step(bs, np.array([d.action]), rng)
    d2 = planner.plan(bs, rng)
    assert d2.info["reused_simulations"] > 0
    kept = planner.node_state(planner.root)  # the engine's state, through the tree's words
    for f in ("facts", "timers", "time", "steps", "last"):
        assert np.array_equal(getattr(kept, f), getattr(bs, f)), f
    assert planner.tree.n[planner.root] >= 60 + d2.info["reused_simulations"]
    fresh = THTSPlanner(toolbox, THTSOptions(rollouts=60, reuse=False))
    fresh.plan(bs, rng)
    assert fresh.reused == 0 and fresh.tree.n[fresh.root] == 60


def test_same_seed_same_episode(toolbox):
    planner = THTSPlanner(toolbox, THTSOptions(rollouts=30))
    a = run_episode(toolbox, planner, seed=4)
    b = run_episode(toolbox, THTSPlanner(toolbox, THTSOptions(rollouts=30)), seed=4)
    assert (a.steps, a.return_, a.success) == (b.steps, b.return_, b.success)
    assert [r.action for r in a.records] == [r.action for r in b.records]
    assert [r.decision.visits.tolist() for r in a.records] == [
        r.decision.visits.tolist() for r in b.records
    ]
    c = run_episode(toolbox, planner, seed=5)
    assert [r.action for r in a.records] != [r.action for r in c.records]


def test_heuristic_leaves(tiny):
    # flipping leads to states the optimist values at 100: it looks best
    planner = THTSPlanner(tiny, THTSOptions(rollouts=30, depth=0), Optimist())
    assert planner.wave == 5  # round(sqrt(30)): one heuristic call per wave
    d = planner.plan(_start(tiny), np.random.default_rng(0))
    flip = tiny.decision_index("flip A")
    assert d.action == flip and d.mean[flip] > 9.0
    # depth 0 without a heuristic: the leaf is worth 0, fix is still best
    d0 = THTSPlanner(tiny, THTSOptions(rollouts=30, depth=0)).plan(
        _start(tiny), np.random.default_rng(0)
    )
    assert d0.action == tiny.decision_index("fix A")


def test_heuristic_initialisation(tiny):
    planner = THTSPlanner(
        tiny, THTSOptions(rollouts=4, init="heuristic", init_visits=3, backup="maxuct"), Optimist()
    )
    d = planner.plan(_start(tiny), np.random.default_rng(0))
    tree, root = planner.tree, planner.root
    init = {
        int(tree.c_action[j]): (float(tree.c_init[j]), int(tree.c_init_n[j]))
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
    }
    fix, smash, flip = (tiny.decision_index(f"{a} A") for a in ("fix", "smash", "flip"))
    # Q0 = r + γ V̂(s'): the goal and the dead end end the episode, the coin does not
    assert init[fix] == (9.0, 3) and init[smash] == (-11.0, 3) and init[flip] == (99.0, 3)
    assert d.action == flip


def test_options_are_validated(tiny):
    for kw, word in [
        ({"rollouts": 0}, "rollouts"),
        ({"time_limit": 0.0}, "time_limit"),
        ({"backup": "max"}, "backup"),
        ({"wave": 0}, "wave"),
        ({"exploration": -1.0}, "exploration"),
        ({"init_visits": 0}, "init_visits"),
        ({"depth": -1}, "depth"),
    ]:
        with pytest.raises(ValueError, match=word):
            THTSOptions(**kw)
    with pytest.raises(ValueError, match="needs a heuristic"):
        THTSPlanner(tiny, THTSOptions(init="heuristic"))
    with pytest.raises(ValueError, match="does not apply"):
        THTSPlanner(tiny, engine="reference")


def test_time_limit_budget(toolbox):
    planner = THTSPlanner(toolbox, THTSOptions(time_limit=0.02, reuse=False))
    start = _start(toolbox)
    d = planner.plan(start, np.random.default_rng(0))
    assert d.rollouts >= 1 and d.visits.sum() == d.rollouts
    planner.check_time_limit(start)  # 20 ms buys many trials
    with pytest.raises(ValueError, match="below the cost of one simulation"):
        THTSPlanner(toolbox, THTSOptions(time_limit=1e-9)).check_time_limit(start)


def test_chaining_loop_is_a_chaining_error():
    loop = task_from_text(CHAINING_LOOP, "loop.rules")
    planner = THTSPlanner(loop, THTSOptions(rollouts=3))
    with pytest.raises(ChainingError):
        planner.plan(_start(loop), np.random.default_rng(0))


def test_beats_random_on_toolbox(toolbox):
    # thts at N = 100 succeeds in about half the episodes (0.50 and 0.57 over 30 episodes of
    # seeds 2 and 3), random play in 7-10 %: over 30 episodes the difference's standard
    # error is about 0.10, so a margin of 0.2 leaves two of them (10 episodes left one)
    thts = run_episodes(toolbox, THTSPlanner(toolbox, THTSOptions(rollouts=100)), 30, seed=2)
    rnd = run_episodes(toolbox, RandomPlanner(toolbox), episodes=30, seed=2)
    assert thts.success_rate >= rnd.success_rate + 0.2


class _Delegate:
    """A relaxation heuristic hidden behind the plain protocol (so it goes through waves)."""

    def __init__(self, inner):
        self.inner, self.name, self.kind = inner, "delegate", "state"

    def state_values(self, bs, applicable):
        return self.inner.state_values(bs, applicable)

    def action_values(self, bs, applicable):
        raise NotImplementedError


def _root_init(planner):
    tree, root = planner.tree, planner.root
    return {
        int(tree.c_action[j]): float(tree.c_init[j])
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
    }


def test_relaxation_heuristics_run_compiled_with_the_same_values():
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    task = load_task(DOMAINS / "sysadmin.rules")
    h = make_heuristic("hff", HeuristicRequest(task=task))
    opts = THTSOptions(rollouts=1, init="heuristic", backup="maxuct")
    inline = THTSPlanner(task, opts, h)
    assert inline.heuristic is None and inline.rx.code[0] >= 0  # no waves: compiled
    waved = THTSPlanner(task, opts, _Delegate(h))
    assert waved.heuristic is not None and waved.rx.code[0] < 0
    start = _start(task)
    inline.plan(start, np.random.default_rng(0))
    waved.plan(start, np.random.default_rng(0))
    assert _root_init(inline) == _root_init(waved)


def test_relaxation_dead_ends_are_labelled_solved():
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic
    from relplan.plan.thts.step import RUNNING

    task = load_task(DOMAINS / "sysadmin.rules")  # a dead end nobody declared
    h = make_heuristic("hmax", HeuristicRequest(task=task))
    planner = THTSPlanner(task, THTSOptions(rollouts=300, depth=0), h)
    planner.plan(_start(task), np.random.default_rng(0))
    tree, size = planner.tree, int(planner.tree.size[0])
    labelled = tree.solved[:size] & (tree.flag[:size] == RUNNING) & (tree.cn0[:size] < 0)
    assert labelled.any()  # live states proven dead by h_max = inf, never expanded
    i = int(np.flatnonzero(labelled)[0])
    bs = planner.node_state(i)
    assert h.dead_ends(bs)[0] and tree.v[i] == h.state_values(bs, planner.sim.applicable(bs))[0]


def test_a_reached_state_labelled_dead_still_gets_a_decision(toolbox):
    planner = THTSPlanner(toolbox, THTSOptions(rollouts=5))
    start = _start(toolbox)
    planner.plan(start, np.random.default_rng(0))
    tree, root = planner.tree, planner.root
    leaves = [
        ch
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
        for ch in [tree.c_child[j]]
        if ch >= 0 and tree.cn0[ch] < 0 and tree.flag[ch] == 0
    ]
    i = leaves[0]
    tree.solved[i] = True  # as a dead-end label leaves it: solved, never expanded
    bs = planner.node_state(i)
    d = planner.plan(bs, np.random.default_rng(1))  # was: "no applicable decision"
    assert d.applicable.any() and d.rollouts == 5


def test_a_trial_simulates_on_the_engine_s_counter_streams(tiny):
    """Trial i of a search draws from stream key i of a family drawn from the planner's
    generator: at the root (every decision untried at first) its pick is slot 0 at step
    counter 1 among the untried decisions, its transition the engine's step on that key,
    exactly. One trial per decision, so the coin's outcome is drawn too, on eight seeds (a
    wrong step counter would give the same coins on all eight with probability 1/256)."""
    from relplan.sim.streams import (
        SLOT_POLICY,
        CounterDraws,
        base_from,
        counter,
        stream_keys,
        uniforms,
    )

    start = _start(tiny)
    applicable = np.flatnonzero(make_simulator_for(tiny).applicable(start)[0])
    n = applicable.size
    for seed in range(8):
        planner = THTSPlanner(tiny, THTSOptions(rollouts=n, reuse=False, solve=False))
        keys = stream_keys(base_from(np.random.default_rng(seed)), n)
        planner.plan(start, np.random.default_rng(seed))
        tree, root = planner.tree, planner.root
        block = range(int(tree.cn0[root]), int(tree.cn0[root] + tree.ncn[root]))
        chance = {int(tree.c_action[j]): j for j in block}
        untried = list(applicable)
        for i in range(n):
            u = uniforms(keys[i : i + 1], counter(1, SLOT_POLICY))[0]
            a = int(untried.pop(int(u * len(untried))))
            expected = start.copy()
            reward = planner.sim.step(expected, np.array([a]), CounterDraws(keys[i : i + 1], 1))
            child = int(tree.c_child[chance[a]])
            assert child >= 0 and tree.sibling[child] < 0, a  # trial i took decision a, once
            got = planner.node_state(child)
            for f in ("facts", "timers", "time", "steps", "last", "success", "dead_end"):
                assert np.array_equal(getattr(got, f), getattr(expected, f)), (seed, a, f)
            assert tree.reward[child] == reward[0]


# one item, one try that succeeds, changes nothing or breaks it; WAIT changes nothing
RETRY = """
domain retry
types { item }
objects { A : item }
predicates { (done item) (broken item) }
options { wait = on horizon = 30 }
rewards { goal = 100 step_cost = 1 dead_end = 50 }
DecisionRule try { X: item { (done X)! (broken X)! } { (done X) } { } { (broken X) } p=[.5 .3 .2] }
start { }
goal { (done A) }
deadend { X: item { (broken X) } }
"""


def test_self_loops_are_valued_by_their_parent():
    # The optimist values every live state at 100. Searched as a fresh subtree, WAIT's
    # child (the same state) keeps that value while the trials through `try` find its
    # risk, and WAIT wins; valued by its parent, WAIT is worth a step less than trying.
    task = task_from_text(RETRY, "retry.rules")
    try_ = task.decision_index("try A")
    opts = THTSOptions(rollouts=60, init="heuristic", backup="maxuct", depth=0)
    planner = THTSPlanner(task, opts, Optimist())
    d = planner.plan(_start(task), np.random.default_rng(0))
    tree, root = planner.tree, planner.root
    cn = {int(tree.c_action[j]): j for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])}
    wait_child = int(tree.c_child[cn[0]])
    assert tree.loop[wait_child] and tree.cn0[wait_child] < 0  # never expanded
    loops = [int(c) for c in _children(tree, cn[try_]) if tree.loop[c]]
    assert len(loops) == 1  # try's "nothing happened" outcome is one too
    assert d.action == try_ and d.q[0] < d.q[try_]
    # ~ 0.5 * 99 + 0.3 * (Q - 1) + 0.2 * (-51): Q(try) = 55.3, far below the optimist's 99.
    # Sampled over 60 trials on the counter streams, seeds 0-11 give 40.1-78.3 (mean 62.9,
    # sd 11.5; this seed 78.3), so the bounds are the fixed point's side of 99 with ~2.5 sd
    assert 30.0 < d.q[try_] < 90.0
    # and over whole episodes: trying at once is optimal
    summary = run_episodes(task, planner, 20, seed=0)
    assert summary.mean_steps is not None and summary.mean_steps < 2.5


# no goal, only rewards: each running machine pays 1 per decision and stops with 0.15 after
# every decision; a repair takes 2.0, a quick fix 0.5 but ruins the machine with 0.25. With
# every machine running (or nothing to do), a WAIT that stops none is a self-loop that pays
PAYING_LOOP = """
domain upkeep
types { machine }
objects { M1, M2, M3 : machine }
predicates { (running machine) (broken machine) (ruined machine) (busy) }
activities { (repair machine) (quickfix machine) }
options { wait = on horizon = 20 }
rewards {
  reward 1 { { (running M1) } } reward 1 { { (running M2) } } reward 1 { { (running M3) } }
}
Rule wear { M: machine { (running M) } { (running M)! (broken M) } { } p=[.15 .85] }
DecisionRule repair_it { M: machine { (broken M) (busy)! } { (repair M)=2.0 (busy) } }
Rule repaired { M: machine { (Terminate repair M) }
  { (Terminate repair M)! (repair M)! (busy)! (broken M)! (running M) } }
DecisionRule quick_fix { M: machine { (broken M) (busy)! } { (quickfix M)=0.5 (busy) } }
Rule quick_done { M: machine { (Terminate quickfix M) }
  { (Terminate quickfix M)! (quickfix M)! (busy)! (broken M)! (running M) }
  { (Terminate quickfix M)! (quickfix M)! (busy)! (broken M)! (ruined M) }
  p=[.75 .25] }
start { (running M1) (running M2) (running M3) }
"""


def test_a_self_loop_that_pays_is_searched_not_valued_by_its_parent():
    # Valued by its parent, a paying loop is worth its reward plus the best decision of the
    # state it returns to, itself included, every time round, with no horizon to stop it:
    # waiting beat repairs (`relplan run` at 300 trials: return 2.9, optimum 32.9). Searched as
    # any other child, it is worth what waiting gets within the horizon
    task = task_from_text(PAYING_LOOP, "upkeep.rules")
    optimum = solve(task, include_horizon=True).expected_return
    assert optimum == pytest.approx(32.92, abs=0.01)
    planner = THTSPlanner(task, THTSOptions(rollouts=300, backup="maxuct"))
    summary = run_episodes(task, planner, 20, seed=0)
    assert summary.mean_return > optimum - 8.0  # 27.45 (valued by the parent: 22.5)


def _children(tree, j):
    ch = tree.c_child[j]
    while ch >= 0:
        yield ch
        ch = tree.sibling[ch]


@pytest.mark.parametrize("compiled", [True, False])
def test_initialisation_samples_the_end_of_a_started_activity(compiled):
    # r + γ V̂(s') right after the start rates the shortcut above the safe way (the
    # relaxation takes its good outcome for granted); sampled on to the activity's end,
    # its risk shows: 0.6 * (good) + 0.4 * (dead end, -100)
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    task = task_from_text(SHORTCUT, "shortcut.rules")
    h = make_heuristic("hadd", HeuristicRequest(task=task))
    hh = h if compiled else _Delegate(h)
    safe, risky = task.decision_index("start_safe R1 A"), task.decision_index("start_risky R1 A")
    opts = THTSOptions(rollouts=1, init="heuristic", backup="maxuct", init_samples=64)
    planner = THTSPlanner(task, opts, hh)
    planner.plan(_start(task), np.random.default_rng(0))
    init = _root_init(planner)
    assert init[risky] < init[safe] - 20.0
    blind = THTSPlanner(task, dataclasses.replace(opts, init_ends=False), hh)
    blind.plan(_start(task), np.random.default_rng(0))
    assert _root_init(blind)[risky] > _root_init(blind)[safe]


# a spoiled item can never be finished: a dead end nobody declared, made only by the
# negative precondition (dirty X)!, which h_add's estimate ignores (h_max's not-facts see it)
SPOIL = """
domain spoil
types { item }
objects { A : item }
predicates { (done item) (dirty item) }
options { wait = on horizon = 20 }
rewards { goal = 100 step_cost = 1 }
DecisionRule quick { X: item { (done X)! (dirty X)! } { (done X) } { (dirty X) } p=[.5 .5] }
start { }
goal { (done A) }
"""


def test_compiled_hadd_labels_dead_ends_of_negative_preconditions():
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    task = task_from_text(SPOIL, "spoil.rules")
    h = make_heuristic("hadd", HeuristicRequest(task=task))
    planner = THTSPlanner(task, THTSOptions(rollouts=20, init="heuristic", backup="maxuct"), h)
    planner.plan(_start(task), np.random.default_rng(0))
    tree, root = planner.tree, planner.root
    cn = {int(tree.c_action[j]): j for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])}
    quick = cn[task.decision_index("quick A")]
    dirty = task.fact_index["(dirty A)"]
    spoiled = [int(c) for c in _children(tree, quick) if planner.node_state(c).facts[0, dirty]]
    assert len(spoiled) == 1
    i = spoiled[0]
    assert tree.solved[i] and tree.cn0[i] < 0  # labelled dead, never searched
    bs = planner.node_state(i)
    assert h.dead_ends(bs)[0]
    assert tree.v[i] == h.state_values(bs, planner.sim.applicable(bs))[0]  # -19: the horizon
