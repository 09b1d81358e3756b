"""thts with a deadline: an activity running from the start state whose end is a dead end
unless the goal comes first. The initial samples wait for the ends of what the valued
decision started, not for the deadline's (relplan.plan.thts.init); the risk of running
activities leaves out the ends that the goal may come before (relplan.plan.thts.risk)."""

from __future__ import annotations

import numpy as np
import pytest
from testsupport import task_from_text

from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.protocol import make_simulator_for
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.thts.compiled_h import relaxed_value
from relplan.sim import step as ST

# one cook, two dishes of 2 time units each, dinner at DINNER: the optimum cooks both
# (done at 4) and returns 100 - 4 decisions - 4 time = 92 when dinner is at 5
DINNER = """
domain dinner
types { dish }
objects { Soup, Pie : dish }
predicates { (free) (done dish) (late) }
activities { (cooking dish) (dinner) }
options { wait = on horizon = 20 }
rewards { goal = 100 step_cost = 1 time_cost = 1 dead_end = 100 }
DecisionRule cook { D: dish { (free) (done D)! (late)! } { (cooking D)=2.0 (free)! } }
Rule cooked { D: dish { (Terminate cooking D) (late)! }
  { (Terminate cooking D)! (cooking D)! (done D) (free) } }
Rule dinner_time { { (Terminate dinner) } { (Terminate dinner)! (dinner)! (late) } }
start { (free) (dinner)=DINNER }
goal { (done Soup) (done Pie) }
deadend missed { { (late) } }
"""


def _planner(dinner: float, **kw):
    task = task_from_text(DINNER.replace("DINNER", str(dinner)), "dinner.rules")
    h = make_heuristic("hadd", HeuristicRequest(task=task))
    opts = THTSOptions(rollouts=1, init="heuristic", backup="maxuct", **kw)
    return task, THTSPlanner(task, opts, h)


def _root_init(task, planner):
    start = make_simulator_for(task).reset(1, np.random.default_rng(0))
    planner.plan(start, np.random.default_rng(0))
    tree, root = planner.tree, planner.root
    return {
        task.decisions[int(tree.c_action[j])].name: float(tree.c_init[j])
        for j in range(tree.cn0[root], tree.cn0[root] + tree.ncn[root])
    }


@pytest.mark.parametrize("risk", [False, True])
def test_initial_samples_do_not_wait_for_a_deadline(risk):
    # cooking the soup: its sample ends when the cooking does (time 2, soup done, dinner
    # 3 units away), valued there: 92. Waiting on until dinner ends (until no activity
    # runs) made every decision a dead end (-108). A WAIT from the start does end the
    # dinner first: that is a dead end, and its sample shows it.
    task, planner = _planner(5.0, risk=risk)
    init = _root_init(task, planner)
    assert init["cook Soup"] == pytest.approx(92.0)
    assert init["WAIT"] < -100.0


def _soup_done(task, planner):
    """The state after cooking the soup and waiting for it (time 2)."""
    st = planner.st
    w, t = ST.initial(st, 1)
    w, t = w[0].copy(), t[0].copy()
    sc = ST.scratch_for(st)
    assert ST.start(st, w, t, np.uint64(7), sc) == ST.LIVE
    for k, d in enumerate((task.decision_index("cook Soup"), 0)):
        _, _, status = ST.step(st, w, t, d, np.uint64(7), k + 1, sc)
        assert status == ST.LIVE
    return w, t


def test_a_leaf_under_a_deadline_the_goal_can_beat_is_not_a_dead_end():
    # at time 2 the pie needs 2 more units and dinner is 3 away: the value is the
    # relaxation's (cook, WAIT, 2 time units: 96), not the dead end dinner's end would be
    # in the state as it is (risk.py's avoidable ends)
    task, planner = _planner(5.0, risk=True)
    w, t = _soup_done(task, planner)
    f = np.zeros(task.n_facts, dtype=bool)
    v, proven = relaxed_value(planner.rx, planner.st, w, t, f, np.zeros(f.size), 2)
    assert not proven
    assert v == pytest.approx(96.0)
