"""thts's risk of running activities (relplan.plan.thts.risk): the dead-end mass of their
ends, the values it gives leaves and initialisation, and a WAIT's known dead-end part in
the partial-Bellman backup."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from testsupport import DOMAINS, SHORTCUT, Optimist, task_from_text

from relplan.plan.determinise import without_risky_outcomes
from relplan.plan.episode import run_episodes
from relplan.plan.heuristic import HeuristicRequest, make_heuristic, risk_included
from relplan.plan.protocol import make_simulator_for
from relplan.plan.relaxation import compile_relaxed, h_add_one
from relplan.plan.relaxed_heuristic import value_of
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.thts.backup import chance_value
from relplan.plan.thts.compiled_h import learned_terms, queue_terms, relaxed_value, wait_risk
from relplan.plan.thts.risk import dead_masses, risk_tables
from relplan.plan.thts.select import MAXUCT
from relplan.sim import step as ST

# two agents, two items: the shortcut domain (the risky way ends in a broken item, a
# declared dead end, with 0.4 when the activity ends; the safe way takes two activities and
# never breaks anything), plus `slow`, risky too with a longer activity, so that two risks
# end at different times
SLOW = """\
DecisionRule start_slow { G: agent, X: item
  { (busy G)! (busy X)! (done X)! (half X)! (broken X)! } { (slow G X)=2.0 (busy G) (busy X) } }
Rule end_slow { G: agent, X: item { (Terminate slow G X) }
  { (Terminate slow G X)! (slow G X)! (busy G)! (busy X)! (done X) }
  { (Terminate slow G X)! (slow G X)! (busy G)! (busy X)! (broken X) }
  p=[.5 .5] }
"""
RISKY = (
    SHORTCUT.replace("domain shortcut", "domain risky")
    .replace("(risky agent item) }", "(risky agent item) (slow agent item) }")
    .replace("start { }", SLOW + "start { }")
)

# the same without the dead-end declaration: a broken item can never be started again
# (every start needs (broken X)!), so the goal is out of reach, which only h_max proves
UNDECLARED = RISKY.replace("deadend { X: item { (broken X) } }", "")


def v_dead(steps: int) -> float:
    """The value of a declared dead end revealed by the WAIT after decision ``steps`` of
    the shortcut domain (horizon 30, step cost 1, dead-end cost 100): the WAIT's step,
    the dead-end cost, and every decision after it to the horizon, as a dead end h_max
    proves (compiled_h._dead_value): not the episode's reward at the dead end, -101,
    which is worth more than any live state with more than 101 decisions' cost to go."""
    return -1.0 - 100.0 - (30 - (steps + 1))


def _planner(text, name, **kw):
    task = task_from_text(text, name)
    h = make_heuristic("hadd", HeuristicRequest(task=task))
    opts = THTSOptions(rollouts=kw.pop("rollouts", 1), init="heuristic", backup="maxuct", **kw)
    return task, THTSPlanner(task, opts, h)


@pytest.fixture(scope="module")
def risky():
    return _planner(RISKY, "risky.rules", risk=True, init_ends=False)


def _after(task, planner, *names):
    """The state after the named decisions from the start (no randomness in starts)."""
    st = planner.st
    w, t = ST.initial(st, 1)
    w, t = w[0].copy(), t[0].copy()
    sc = ST.scratch_for(st)
    assert ST.start(st, w, t, np.uint64(7), sc) == ST.LIVE
    for k, name in enumerate(names):
        _, _, status = ST.step(st, w, t, task.decision_index(name), np.uint64(7), k + 1, sc)
        assert status == ST.LIVE
    return w, t


def _masses(planner, w, t, next_only=False, proven=True):
    rx, f = planner.rx, np.zeros(planner.st.n_facts, dtype=bool)
    args = (rx.risk, planner.st, rx.dead_tables, rx.dead_scratch, w, t, f, np.zeros(f.size))
    return dead_masses(*args, next_only, proven)


def test_the_dead_end_mass_of_running_activities(risky):
    task, planner = risky
    ok, declared, proven, wait = _masses(planner, *_after(task, planner, "start_risky R1 A"))
    assert (ok, declared, proven, wait) == pytest.approx((0.6, 0.4, 0.0, 1.0))
    ok, declared, proven, _ = _masses(planner, *_after(task, planner, "start_safe R1 A"))
    assert (ok, declared, proven) == (1.0, 0.0, 0.0)
    both = _after(task, planner, "start_risky R1 A", "start_slow R2 B")
    ok, declared, proven, wait = _masses(planner, *both)
    assert (ok, declared, proven, wait) == pytest.approx((0.6 * 0.5, 1 - 0.3, 0.0, 1.0))
    # the next WAIT ends only the short activity: its risk, not the slow one's
    ok, declared, _, wait = _masses(planner, *both, next_only=True)
    assert (ok, declared, wait) == pytest.approx((0.6, 0.4, 1.0))


def test_an_undeclared_dead_end_is_found_by_h_max():
    task, planner = _planner(UNDECLARED, "undeclared.rules", risk=True)
    w, t = _after(task, planner, "start_risky R1 A")
    ok, declared, proven, _ = _masses(planner, w, t)
    assert (ok, declared, proven) == pytest.approx((0.6, 0.0, 0.4))
    # where no h_max test is made (the initial samples), the break is still known:
    # random play showed it fatal (relplan.plan.fatal), and it counts as a declared one
    assert planner.rx.risk.any_fatal[0]
    assert _masses(planner, w, t, proven=False)[:3] == pytest.approx((0.6, 0.4, 0.0))
    rx = planner.rx
    planner.rx = rx._replace(risk=risk_tables(planner.st, rx.dead_tables, clock=rx.risk.clock))
    try:  # without that knowledge the untested masses miss it
        assert _masses(planner, w, t, proven=False)[:3] == pytest.approx((1.0, 0.0, 0.0))
    finally:
        planner.rx = rx


COURIER = (DOMAINS / "courier-deadline.rules").read_text()
MISSED = "deadend missed {\n  { (late) (delivered)! }\n}\n"


@pytest.mark.parametrize("declared", [True, False], ids=["declared", "undeclared"])
def test_a_deadline_the_agents_can_beat_is_no_risk_until_the_next_wait_ends_it(declared):
    # courier-deadline: the deadline runs from the start (6.0) and its end makes the
    # courier late, a dead end unless the parcel has arrived (declared, or undeclared: a
    # late van can no longer deliver, which h_max proves). In the start state as it is that
    # end is fatal; but the van can deliver before it, so away from the next WAIT it is no
    # risk (valuing it would make every state of the task look lost), and the WAIT that
    # does end it now is a certain dead end
    assert MISSED in COURIER
    text = COURIER if declared else COURIER.replace(MISSED, "")
    task, planner = _planner(text, "courier.rules", risk=True)
    w, t = _after(task, planner)
    assert _masses(planner, w, t) == pytest.approx((1.0, 0.0, 0.0, 6.0))
    ok, by_declared, by_hmax, wait = _masses(planner, w, t, next_only=True)
    assert (ok, by_declared, by_hmax, wait) == pytest.approx(
        (0.0, 1.0, 0.0, 6.0) if declared else (0.0, 0.0, 1.0, 6.0)
    )
    # on the highway the deadline stays beatable (the drive may still end in time)
    w, t = _after(task, planner, "take_highway V")
    assert _masses(planner, w, t)[0] == 1.0


def test_the_safe_determinisation_keeps_lucky_ends_only_for_running_activities(risky):
    task, planner = risky
    h = planner_h(task)
    det = h.determinisation
    safe = without_risky_outcomes(det)
    changed = {op.name: op for op in safe.operators}
    changed = {n: op for n, op in changed.items() if op not in det.operators}
    # the good outcomes of the two risky ends, for both agents and items (8 operators), now
    # need their activity running in the state: a gamble taken already, not a future one
    assert len(changed) == 8
    for name, op in changed.items():
        assert name.startswith(("end_risky", "end_slow")) and name.endswith("#1")
        activity = name.split(" #")[0].replace("end_", "", 1)  # "risky R1 A"
        assert det.fact_names.index(f"(running {activity})") in op.pre
    assert len(safe.operators) == len(det.operators)
    # the ends that break stay as they are: they only add the dead end's facts
    assert any(op.name.startswith("end_risky") and op.name.endswith("#2") for op in safe.operators)
    # from the start (nothing running) the safe estimate takes the safe way: 2 activities
    # of 2 decisions each per item, against 2 per item the risky way
    start = np.zeros(task.n_facts, dtype=bool)
    h_full = h_add_one(
        compile_relaxed(task, "decisions", det, "ignore"), start, np.zeros(start.size)
    )
    h_safe = h_add_one(
        compile_relaxed(task, "decisions", safe, "ignore"), start, np.zeros(start.size)
    )
    assert (h_full, h_safe) == (4.0, 8.0)


def test_a_leaf_value_weighs_the_risk(risky):
    # V = 0.6 V_safe + 0.4 V_dead: the WAIT that reveals the break pays its step, the
    # dead-end cost and every decision to the horizon; V_safe is h_add on the safe
    # determinisation
    task, planner = risky
    w, t = _after(task, planner, "start_risky R1 A")
    f = np.zeros(task.n_facts, dtype=bool)
    v_risk, dead = relaxed_value(planner.rx, planner.st, w, t, f, np.zeros(f.size), 1)
    assert not dead
    h = planner_h(task)
    tables = compile_relaxed(task, "decisions", without_risky_outcomes(h.determinisation), "ignore")
    facts, timers = np.zeros((1, task.n_facts), dtype=bool), np.zeros((1, task.n_facts))
    ST.decode(planner.st, w[None], t[None], facts, timers)
    h_safe = h_add_one(tables, facts[0], timers[0])
    assert np.isfinite(h_safe)
    v_safe = value_of(h.params, h_safe, 0.0, 1)
    assert v_risk == pytest.approx(0.6 * v_safe + 0.4 * v_dead(1))
    q, v, proven = wait_risk(planner.rx, planner.st, w, t, f, np.zeros(f.size), 1, True)
    assert (q, v, proven) == pytest.approx((0.4, v_dead(1), False))


def test_without_sampling_the_ends_the_initial_values_see_the_risk(risky):
    # init_ends off: Q0 = r + V(s') right after the start; with the risk valued the
    # shortcut's 0.4 chance of a dead end shows, without it the relaxation's optimism wins
    task, planner = risky
    safe, risky_a = task.decision_index("start_safe R1 A"), task.decision_index("start_risky R1 A")
    start = make_simulator_for(task).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(0))
    init = _root_init(planner)
    assert init[risky_a] < init[safe] - 20.0
    blind = THTSPlanner(task, dataclasses.replace(planner.options, risk=False), planner_h(task))
    blind.plan(start, np.random.default_rng(0))
    assert _root_init(blind)[risky_a] > _root_init(blind)[safe]


def planner_h(task):
    return make_heuristic("hadd", HeuristicRequest(task=task))


def _root_init(planner):
    tree, root = planner.tree, planner.root
    return {
        int(tree.c_action[j]): float(tree.c_init[j])
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
    }


def test_a_wait_backs_up_its_known_dead_end_mass_exactly():
    # from a state where the risky activity runs, the WAIT's value is
    # 0.4 * V_dead + 0.6 * (the sampled children that are not dead ends), however
    # many of the trials happened to draw the break
    task, planner = _planner(RISKY, "risky.rules", risk=True, rollouts=60)
    sim = make_simulator_for(task)
    bs = sim.reset(1, np.random.default_rng(0))
    sim.step(bs, np.array([task.decision_index("start_risky R1 A")]), np.random.default_rng(0))
    planner.plan(bs, np.random.default_rng(3))
    tree, root = planner.tree, planner.root
    (j,) = [
        j for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root]) if tree.c_action[j] == 0
    ]
    assert tree.c_dead[j] == pytest.approx(0.4)
    assert tree.c_dead_v[j] == pytest.approx(v_dead(1))
    live, dead = [], 0
    ch = tree.c_child[j]
    while ch >= 0:
        if tree.flag[ch] == ST.DEAD_END:
            dead += tree.count[ch]
        else:
            live.append((tree.count[ch], tree.reward[ch] + tree.v[ch]))
        ch = tree.sibling[ch]
    assert live and dead  # both outcomes were sampled
    rest = sum(n * v for n, v in live) / sum(n for n, _ in live)
    assert tree.c_q[j] == pytest.approx(0.4 * v_dead(1) + 0.6 * rest)
    assert chance_value(tree, root, j, 1.0, MAXUCT, 0) == pytest.approx(tree.c_q[j])


def test_the_risk_is_off_unless_asked_and_not_added_to_an_exact_value():
    task, planner = _planner(RISKY, "risky.rules")
    assert not planner.values_risk
    _, asked = _planner(RISKY, "risky.rules", risk=True)
    assert asked.values_risk
    # a Python heuristic (a learned model, say) gets the risk too
    opts = THTSOptions(rollouts=1, init="heuristic", backup="maxuct", risk=True)
    assert THTSPlanner(task, opts, _Values(planner_h(task))).values_risk
    assert not THTSPlanner(task, dataclasses.replace(opts, risk=False), Optimist()).values_risk
    # an exact value already is the expectation over the activities' ends
    exact = make_heuristic("exact", HeuristicRequest(task=task))
    assert risk_included(exact)
    assert not THTSPlanner(task, opts, exact).values_risk


# -- a Python heuristic's values (learned models): the same risk, through learned_terms --


def _python(text, name, h=None, **kw):
    task = task_from_text(text, name)
    opts = THTSOptions(rollouts=kw.pop("rollouts", 1), init="heuristic", backup="maxuct", **kw)
    return task, THTSPlanner(task, opts, h if h is not None else Optimist())


def _terms(planner, w, t, steps=1):
    f = np.zeros(planner.st.n_facts, dtype=bool)
    return learned_terms(planner.rx, planner.st, w, t, f, np.zeros(f.size), steps)


def test_a_learned_value_is_blended_with_the_dead_end_mass():
    # start_risky ends in a declared dead end with q = 0.4: V = 0.6 V̂ + 0.4 V_dead
    task, planner = _python(RISKY, "risky.rules", risk=True, init_ends=False)
    dead, base, mult = _terms(planner, *_after(task, planner, "start_risky R1 A"))
    assert (dead, base, mult) == (False, pytest.approx(0.4 * v_dead(1)), pytest.approx(0.6))
    # two risks at once (0.4 and 0.5, independent): P_ok = 0.3
    both = _after(task, planner, "start_risky R1 A", "start_slow R2 B")
    assert _terms(planner, *both) == (False, pytest.approx(0.7 * v_dead(1)), pytest.approx(0.3))
    assert _terms(planner, *_after(task, planner, "start_safe R1 A")) == (False, 0.0, 1.0)
    # in the tree: Q0(s, a) = r + γ (P_ok V̂(s') + (1 - P_ok) V_dead), V̂ = 100 (Optimist)
    start = make_simulator_for(task).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(0))
    init = _root_init(planner)
    index = task.decision_index
    assert init[index("start_safe R1 A")] == pytest.approx(-1.0 + 100.0)
    assert init[index("start_risky R1 A")] == pytest.approx(-1.0 + 0.6 * 100.0 + 0.4 * v_dead(1))
    assert init[index("start_slow R2 B")] == pytest.approx(-1.0 + 0.5 * 100.0 + 0.5 * v_dead(1))
    # without the risk the learned value is taken as it is: every start looks the same
    blind = THTSPlanner(task, dataclasses.replace(planner.options, risk=False), Optimist())
    blind.plan(start, np.random.default_rng(0))
    assert list(_root_init(blind).values()) == pytest.approx([99.0] * len(init))


def test_a_learned_heuristic_gets_h_max_dead_end_labels():
    # undeclared: a broken item can never be started again; h_max proves the goal gone
    task, planner = _python(UNDECLARED, "undeclared.rules", risk=True)
    vp = planner.rx.params
    v_inf = value_of(vp, np.inf, 0.0, 2)
    w, t = _after(task, planner, "start_risky R1 A")
    dead, base, mult = _terms(planner, w, t)
    # the WAIT that reveals the break pays its step, then the proven dead end's value
    assert (dead, mult) == (False, pytest.approx(0.6))
    assert base == pytest.approx(0.4 * (-1.0 + value_of(vp, np.inf, 0.0, 2)))
    # a state with B broken (and nothing running): h_max proves it dead, V̂ is not asked
    broken = _after(task, planner)[0].copy()
    f = task.facts.index("(broken B)")
    broken[f >> 6] |= np.uint64(1) << np.uint64(f & 63)
    assert _terms(planner, broken, t * 0.0, 2) == (True, pytest.approx(v_inf), 0.0)
    assert v_inf < -100.0


class _Values:
    """A relaxation heuristic behind the plain protocol (not compiled into the search)."""

    def __init__(self, inner):
        self.inner, self.name, self.kind = inner, "values", "state"

    def state_values(self, bs, applicable):
        return self.inner.state_values(bs, applicable)

    def action_values(self, bs, applicable):
        raise NotImplementedError


# three items, each done by a safe activity in two stages or a one-stage shortcut that
# breaks it (a dead end) with 0.2 when it ends: the risk a value of the state as it stands
# (a relaxation's, a learned model's) does not see
THREE = (
    SHORTCUT.replace("A, B : item", "A, B, C : item")
    .replace("p=[.6 .4]", "p=[.8 .2]")
    .replace("goal { (done A) (done B) }", "goal { (done A) (done B) (done C) }")
)


def test_a_learned_heuristic_with_the_risk_avoids_the_trap():
    # h_add behind the Python protocol stands for a learned V̂: it values the shortcut's
    # lucky end. With the risk weighed the planner takes the safe way every time; without
    # it, it walks into the trap (22/30 and 25/30 on these seeds; with q ignored at the
    # leaves the second gives 23/30)
    task = task_from_text(THREE, "three.rules")
    h = _Values(planner_h(task))
    for ends in (True, False):  # initial samples that run the activities to their ends or not
        runs = {}
        for risk in (True, False):
            opts = THTSOptions(
                rollouts=60, init="heuristic", backup="maxuct", depth=0, risk=risk, init_ends=ends
            )
            runs[risk] = run_episodes(task, THTSPlanner(task, opts, h), 30, seed=0)
        assert runs[True].success_rate == 1.0, ends
        assert runs[False].dead_ends >= 4, ends


def test_a_learned_value_mixed_with_the_relaxation_weighs_the_risk_in_both():
    # V = (1 - w) V_hadd + w (P_ok V̂ + (1 - P_ok) V_dead), V_hadd with the risk weighed
    task = task_from_text(RISKY, "risky.rules")
    opts = THTSOptions(rollouts=1, init="heuristic", backup="maxuct", risk=True, init_ends=False)
    opts = dataclasses.replace(opts, learned_weight=0.25)
    planner = THTSPlanner(task, opts, Optimist(), relaxation=planner_h(task))
    assert planner.values_risk and planner.mixed == 0.75
    w, t = _after(task, planner, "start_risky R1 A")
    f = np.zeros(task.n_facts, dtype=bool)
    v_hadd, _ = relaxed_value(planner.rx, planner.st, w, t, f, np.zeros(f.size), 1)
    dead, base, mult = queue_terms(planner.rx, planner.st, w, t, f, np.zeros(f.size), 1, 0.25)
    assert not dead
    assert base == pytest.approx(0.75 * v_hadd + 0.25 * 0.4 * v_dead(1))
    assert mult == pytest.approx(0.25 * 0.6)
    start = make_simulator_for(task).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(0))
    risky_a = task.decision_index("start_risky R1 A")
    assert _root_init(planner)[risky_a] == pytest.approx(-1.0 + base + mult * 100.0)
    # an exact value is not mixed (nor given the risk): it is the expectation already
    exact = make_heuristic("exact", HeuristicRequest(task=task))
    assert THTSPlanner(task, opts, exact, relaxation=planner_h(task)).mixed == 0.0


# the shortcut at a cost of 40 a decision: every way to the goal costs more than the goal
# pays, so the value of carrying on sits below a dead end's own reward (-40 - 100)
DEAR = RISKY.replace("step_cost = 1", "step_cost = 40")


def test_a_dead_end_costs_more_than_carrying_on_whatever_the_scale_of_the_values():
    # a declared dead end is valued as a proven one (every decision to the horizon and the
    # dead-end cost), not at its reward, the episode ending one step and 100 later: with
    # that reward the shortcut's 0.4 chance to break cost it 48 against the safe way
    # (-228 against -180), since dying early saves the step costs the safe way pays
    assert "step_cost = 40" in DEAR
    task, planner = _planner(DEAR, "dear.rules", risk=True, init_ends=False)
    vp = planner.rx.params
    w, t = _after(task, planner, "start_risky R1 A")
    f = np.zeros(task.n_facts, dtype=bool)
    q, v, _ = wait_risk(planner.rx, planner.st, w, t, f, np.zeros(f.size), 1, True)
    assert q == pytest.approx(0.4)
    assert v == pytest.approx(-40.0 + value_of(vp, np.inf, 0.0, 2))
    start = make_simulator_for(task).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(0))
    init = _root_init(planner)
    safe, risky_a = task.decision_index("start_safe R1 A"), task.decision_index("start_risky R1 A")
    assert init[safe] < -40.0 - 100.0  # carrying on is worth less than the dead end's reward
    assert init[risky_a] < init[safe] - 100.0


# a fire collapses at 1.0 unless it is out; the spray started now also ends at 1.0 and puts
# it out with 0.6. Both ends come in the same WAIT and their rules fire in the same round,
# merged (docs/semantics.md): the collapse is a dead end only when the spray fails
FIRE = """
domain fire
types { crew }
objects { C : crew }
predicates { (burning) (safe) (burnt) }
activities { (spray crew) (collapse) }
options { wait = on horizon = 10 }
rewards { goal = 100 step_cost = 1 dead_end = 100 }
DecisionRule spray_it { X: crew { (burning) (spray X)! } { (spray X)=1.0 } }
Rule spray_done { X: crew { (Terminate spray X) (burning) }
  { (Terminate spray X)! (spray X)! (burning)! (safe) }
  { (Terminate spray X)! (spray X)! }
  p=[.6 .4] }
Rule collapses { { (Terminate collapse) (burning) }
  { (Terminate collapse)! (collapse)! (burning)! (burnt) } }
Rule collapse_averted { { (Terminate collapse) (burning)! }
  { (Terminate collapse)! (collapse)! } }
start { (burning) (collapse)=1.0 }
goal { (safe) }
deadend { { (burnt) } }
"""


@pytest.mark.parametrize("declared", [True, False], ids=["declared", "undeclared"])
def test_ends_in_the_same_wait_are_valued_jointly(declared):
    text = FIRE if declared else FIRE.replace("deadend { { (burnt) } }", "")
    task, planner = _planner(text, "fire.rules", risk=True)
    w, t = _after(task, planner, "spray_it C")
    ok, by_declared, by_hmax, wait = _masses(planner, w, t, next_only=True)
    lost = (0.4, 0.0) if declared else (0.0, 0.4)
    assert (ok, by_declared, by_hmax, wait) == pytest.approx((0.6, *lost, 1.0))
    # untested (the initial samples), the undeclared loss is known from random play
    # (relplan.plan.fatal: the collapse always comes with the failed spray here)
    untested = _masses(planner, w, t, next_only=True, proven=False)
    assert untested == pytest.approx((0.6, 0.4, 0.0, 1.0))
    # what the engine does from that state: the WAIT loses the fire when the spray fails
    st, sc = planner.st, ST.scratch_for(planner.st)
    outcomes = []
    for seed in range(400):
        w2, t2 = w.copy(), t.copy()
        _, _, status = ST.step(st, w2, t2, 0, np.uint64(seed), 2, sc)
        outcomes.append(status)
    success = sum(s == ST.SUCCESS for s in outcomes) / len(outcomes)
    assert success == pytest.approx(0.6, abs=0.08)
    # alone (no spray running) the collapse is certain
    w, t = _after(task, planner)
    assert _masses(planner, w, t, next_only=True)[0] == pytest.approx(0.0)
