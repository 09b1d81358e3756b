"""Collecting training data: run the ``mc`` planner and record every state it visits.

Each decision step becomes one :class:`~relplan.learn.dataset.StateRecord` holding the
planner's statistics for every applicable action (best return, mean return, rollouts);
the state where an episode ends is recorded too, with its end flags and no actions. With
``explore = ε`` the episode runner executes a uniformly random action with probability ε
instead of the planner's (the thesis's "new training data", which reach dead ends); the
episode still ends at the first dead end.

Records go to the writer as soon as they exist, so an interrupted collection keeps every
completed record.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from relplan.ground.task import GroundTask
from relplan.learn.dataset import DatasetWriter, StateRecord, make_record
from relplan.plan.episode import EpisodeResult, StepRecord, run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import make_simulator_for


@dataclass
class CollectStats:
    episodes: int = 0
    records: int = 0
    successes: int = 0
    dead_ends: int = 0
    truncated: int = 0
    explored: int = 0


def step_record(task: GroundTask, episode: int, rec: StepRecord) -> StateRecord:
    d = rec.decision
    actions = [
        (int(a), _num(d.best[a]), _num(d.mean[a]), int(d.visits[a]))
        for a in np.flatnonzero(d.applicable)
    ]
    return make_record(
        task,
        rec.state,
        episode=episode,
        step=rec.step,
        success=False,
        dead_end=False,
        truncated=False,
        actions=actions,
        taken=rec.action,
        explored=rec.explored,
    )


def final_record(task: GroundTask, result: EpisodeResult) -> StateRecord:
    assert result.final_state is not None
    return make_record(
        task,
        result.final_state,
        episode=result.episode,
        step=result.steps,
        success=result.success,
        dead_end=result.dead_end,
        truncated=result.truncated,
    )


def _num(v: float) -> float | None:
    return None if not np.isfinite(v) else float(v)


def collect(
    task: GroundTask,
    writer: DatasetWriter,
    *,
    rollouts: int,
    episodes: int,
    explore: float = 0.0,
    seed: int = 0,
    first_episode: int = 0,
    options: MCOptions | None = None,
    engine: str = "auto",
    on_step: Callable[[CollectStats], None] | None = None,
    on_episode: Callable[[CollectStats, EpisodeResult], None] | None = None,
    stats: CollectStats | None = None,
) -> CollectStats:
    """Run ``episodes`` mc episodes and write a record per visited state.

    Episode ``first_episode + i`` is seeded by ``(seed, first_episode + i)``, so appending
    to a file continues its numbering with fresh episodes. ``stats`` (updated in place) lets a
    caller that is interrupted see how far the collection got.
    """
    opts = options or MCOptions(rollouts=rollouts)
    planner = MCPlanner(task, opts, engine=engine)
    world = make_simulator_for(task, engine)
    stats = stats if stats is not None else CollectStats()
    for i in range(episodes):
        ep = first_episode + i

        def _step(t: GroundTask, rec: StepRecord, ep: int = ep) -> None:
            writer.write(step_record(t, ep, rec))
            stats.records += 1
            stats.explored += rec.explored
            if on_step is not None:
                on_step(stats)

        result = run_episode(
            task, planner, seed, ep, explore, world, keep_records=False, on_step=_step
        )
        writer.write(final_record(task, result))
        stats.records += 1
        stats.episodes += 1
        stats.successes += result.success
        stats.dead_ends += result.dead_end
        stats.truncated += result.truncated
        if on_episode is not None:
            on_episode(stats, result)
    return stats
