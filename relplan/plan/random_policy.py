"""`random`: a uniformly random applicable decision at every step (the baseline)."""

from __future__ import annotations

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.protocol import Decision, as_row, empty_stats, make_simulator_for
from relplan.sim import reference as R
from relplan.sim.batch import BatchState, Simulator


class RandomPlanner:
    """Takes one uniformly random applicable decision; spends no rollouts."""

    name = "random"

    def __init__(self, task: GroundTask, engine: str = "auto", simulator: Simulator | None = None):
        self.task = task
        self.sim = simulator if simulator is not None else make_simulator_for(task, engine)

    def reset(self) -> None:
        pass

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        row = as_row(self.task, state)
        applicable = self.sim.applicable(row)[0]
        idx = np.flatnonzero(applicable)
        if idx.size == 0:
            raise ValueError("the state has no applicable decision (is the episode over?)")
        best, mean, visits = empty_stats(applicable.size)
        return Decision(
            action=int(idx[rng.integers(idx.size)]),
            applicable=applicable,
            q=np.full(applicable.size, np.nan),
            best=best,
            mean=mean,
            visits=visits,
            rollouts=0,
        )
