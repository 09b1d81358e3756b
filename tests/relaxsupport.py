"""Shared by the relaxation tests: small domains, solved state spaces as batches, and an
independent (naive fixpoint) h_max / h_add over the determinisation's operators."""

from __future__ import annotations

import functools

import numpy as np
from testsupport import DOMAINS, load_task, task_from_text

from relplan.ground.task import GroundTask
from relplan.plan.determinise import Determinisation
from relplan.plan.exact import Solution, solve
from relplan.sim.batch import BatchState
from relplan.sim.outcomes import from_mask

# A triangle-tireworld in miniature: the short road L1-L2-L3 has no spare, so a flat tyre at
# L2 (probability 0.5) strands the car; the long road L1-L4-L3 has a spare at L4. No dead end
# is declared: only the negative precondition (flat)! of move makes L2-with-a-flat hopeless
# (WAIT is on, so that state is not terminal: it just never gets anywhere).
TYRES = """
domain tyres
types { loc }
objects { L1, L2, L3, L4 : loc }
predicates { (at loc) (road loc loc) (spare loc) (flat) (hasspare) }
options { wait = on horizon = 20 }
rewards { goal = 10 step_cost = 1 }
DecisionRule move { X: loc, Y: loc
  { (at X) (road X Y) (flat)! }
  { (at X)! (at Y) }
  { (at X)! (at Y) (flat) }
  p=[.5 .5] }
DecisionRule pickup { X: loc { (at X) (spare X) (hasspare)! } { (spare X)! (hasspare) } }
DecisionRule change { { (flat) (hasspare) } { (flat)! (hasspare)! } }
start { (at L1) (road L1 L2) (road L2 L3) (road L1 L4) (road L4 L3) (spare L4) }
goal { (at L3) }
"""


@functools.cache
def task_named(name: str) -> GroundTask:
    if name == "tyres":
        return task_from_text(TYRES)
    return load_task(DOMAINS / f"{name}.rules")


@functools.cache
def solved(name: str) -> Solution:
    return solve(task_named(name))


def space_batch(sol: Solution) -> tuple[BatchState, np.ndarray]:
    """Every non-terminal state of a solved space as one batch, and their state ids."""
    space = sol.space
    ids = np.flatnonzero(~space.terminal)
    bs = BatchState.empty(len(ids), sol.task.n_facts)
    for row, s in enumerate(ids):
        bs.facts[row, list(from_mask(space.masks[s]))] = True
        for f, t in space.timers[s]:
            bs.timers[row, f] = t
    return bs, ids


def naive_costs(
    det: Determinisation, facts: np.ndarray, timers: np.ndarray, additive: bool
) -> float:
    """h_add / h_max in the decisions metric by a plain Bellman-Ford fixpoint (no queue)."""
    true = det.state_facts(facts, timers)
    cost = {int(f): 0.0 for f in np.flatnonzero(true)}
    changed = True
    while changed:
        changed = False
        for op in det.operators:
            if not all(p in cost for p in op.pre):
                continue
            pre = [cost[p] for p in op.pre]
            c = (sum(pre) if additive else max(pre, default=0.0)) + op.decisions
            for q in op.add:
                if c < cost.get(q, np.inf):
                    cost[q] = c
                    changed = True
    if not det.goal_reachable or any(g not in cost for g in det.goal):
        return np.inf
    goal = [cost[g] for g in det.goal]
    return float(sum(goal) if additive else max(goal, default=0.0))
