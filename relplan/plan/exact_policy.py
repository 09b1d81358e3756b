"""The exact solver's optimal policy as a planner: the yardstick for the world's luck.

A planner's success rate over ``n`` episodes is compared with P*, the optimal success
probability, but on a task whose optimum itself fails often the ratio mostly measures
the draws of those ``n`` episodes. :class:`ExactPolicyPlanner` plays the solver's
policy (:meth:`relplan.plan.exact.Solution.best_decision`: the highest Q* within the
horizon, its ties broken towards ending sooner) through the same episode runner, so with
the same ``(seed, episode)`` it meets the same world draws (the world's outcomes come
from a stream keyed by the episode's seed, not by the planner; :mod:`relplan.plan.episode`)
and the two success rates can be compared episode set for episode set.
"""

from __future__ import annotations

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.exact import Solution, solve
from relplan.plan.protocol import Decision
from relplan.sim import reference as R
from relplan.sim.batch import BatchState


class ExactPolicyPlanner:
    """Plays ``solution``'s optimal decisions (solved within the horizon when not given)."""

    name = "exact-policy"

    def __init__(self, task: GroundTask, solution: Solution | None = None):
        self.task = task
        self.solution = solution if solution is not None else solve(task, include_horizon=True)
        if not self.solution.include_horizon:
            raise ValueError(
                "the exact policy needs a solution within the horizon "
                "(solve(task, include_horizon=True)): the episodes stop at it"
            )

    def reset(self) -> None:
        pass

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        s = state.state(0) if isinstance(state, BatchState) else state
        qs = self.solution.q_values(s)
        action = self.solution.best_decision(s)
        if action is None or not qs:
            raise ValueError("the state has no decision left within the horizon")
        d = self.task.n_decisions
        q = np.full(d, np.nan)
        applicable = np.zeros(d, dtype=bool)
        for a, v in qs.items():
            q[a] = v
            applicable[a] = True
        return Decision(
            action=action,
            applicable=applicable,
            q=q,
            best=q.copy(),
            mean=q.copy(),
            visits=np.zeros(d, dtype=np.int64),
            rollouts=0,
        )
