"""Collecting training data: run a planner (``mc`` by default) and record every state it visits.

Each decision step becomes one :class:`~relplan.learn.dataset.StateRecord` holding the
planner's statistics for every applicable action (best return, mean return, rollouts;
with a tree search, ``planner=`` a :class:`~relplan.plan.thts.THTSPlanner`, also its
backed-up Q, which becomes the state's target: :meth:`StateRecord.value`);
the state where an episode ends is recorded too, with its end flags and no actions. With
``explore = ε`` the episode runner executes a uniformly random action with probability ε
instead of the planner's (the thesis's "new training data", which reach dead ends); the
episode still ends at the first dead end.

With ``twin`` a second ``mc`` planner with the same options evaluates every recorded
state again, after the first one decided, with a generator of its own (see
:func:`twin_generator`); each action's best return in that evaluation is its ``twin``. The
twin evaluations draw from none of the episode's streams, so the records are the same with
and without them, ``twin`` values aside. They cost one more planning call per step: about
twice the collection time.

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
from relplan.plan.heuristic import Heuristic
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import Decision, Planner, make_simulator_for
from relplan.sim.batch import Simulator

# run_episode splits SeedSequence([seed, episode]) into children 0, 1, 2 (world, planner,
# exploration); the twin planner takes child 3, a stream independent of those three.
_TWIN_SPAWN_KEY = 3


@dataclass
class CollectStats:
    episodes: int = 0
    records: int = 0
    successes: int = 0
    dead_ends: int = 0
    truncated: int = 0
    explored: int = 0
    twins: int = 0  # states evaluated a second time (with twin=True)
    timed_out: bool = False  # a caller's time limit stopped the collection early


def default_planner(task: GroundTask, trials: int | None = None, engine: str = "auto") -> Planner:
    """``relplan run``'s default planner (:data:`relplan.plan.defaults.DEFAULT`: thts,
    MaxUCT, h_add, the risk of running activities valued), at ``trials`` per decision if
    given: the collector whose Q weigh every outcome (``collect --planner thts``)."""
    import dataclasses

    from relplan.plan.defaults import DEFAULT, build_planner
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    setting = (
        DEFAULT if trials is None else dataclasses.replace(DEFAULT, rollouts=trials, effort=None)
    )
    h = make_heuristic(setting.heuristic, HeuristicRequest(task=task, quiet=True))
    return build_planner(task, setting, h, engine=engine)


def twin_generator(seed: int, episode: int) -> np.random.Generator:
    """The twin planner's generator for episode ``(seed, episode)``.

    Derived from the same ``SeedSequence([seed, episode])`` as the episode's own streams
    (:func:`relplan.plan.episode.episode_seeds`) but as another child, so it is fixed by
    ``(seed, episode)`` and draws nothing from the world, planner or exploration streams."""
    return np.random.default_rng(
        np.random.SeedSequence([seed, episode], spawn_key=(_TWIN_SPAWN_KEY,))
    )


class TwinEvaluator:
    """A second planner, identical to the collecting one, that evaluates each state again.

    ``start(seed, episode)`` before an episode; then ``evaluate(state)`` for each recorded
    step, in step order (the generator carries on from one step to the next)."""

    def __init__(
        self,
        task: GroundTask,
        options: MCOptions,
        *,
        engine: str = "auto",
        simulator: Simulator | None = None,
    ):
        # its own planner instance: nothing the first planner keeps can leak into the twin
        self.planner = MCPlanner(task, options, engine=engine, simulator=simulator)
        self._rng: np.random.Generator | None = None

    def start(self, seed: int, episode: int) -> None:
        self._rng = twin_generator(seed, episode)

    def evaluate(self, rec: StepRecord) -> Decision:
        if self._rng is None:
            raise RuntimeError("TwinEvaluator.start(seed, episode) was not called")
        return self.planner.plan(rec.state, self._rng)


def step_record(
    task: GroundTask,
    episode: int,
    rec: StepRecord,
    twin: Decision | None = None,
    instance: str | None = None,
    with_q: bool = False,
) -> StateRecord:
    """The record of one decision step; ``twin`` is the second evaluation of its state;
    ``with_q``: keep the decision's Q per action (a tree search's backed-up values; mc's
    Q is its best return, already recorded)."""
    d = rec.decision
    applicable = np.flatnonzero(d.applicable)
    actions = [(int(a), _num(d.best[a]), _num(d.mean[a]), int(d.visits[a])) for a in applicable]
    qs = [_num(d.q[a]) for a in applicable] if with_q else None
    twins: list[float | None] | None = None
    twin_successes: list[int | None] | None = None
    if twin is not None:
        if not np.array_equal(twin.applicable, d.applicable):
            raise RuntimeError("the twin evaluation saw other applicable actions than the planner")
        twins = [_num(twin.best[a]) if twin.visits[a] > 0 else None for a in applicable]
        if twin.successes is not None:
            twin_successes = [
                int(twin.successes[a]) if twin.visits[a] > 0 else None for a in applicable
            ]
    successes = None if d.successes is None else [int(d.successes[a]) for a in applicable]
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
        twins=twins,
        successes=successes,
        twin_successes=twin_successes,
        instance=instance,
        qs=qs,
    )


def final_record(
    task: GroundTask, result: EpisodeResult, instance: str | None = None
) -> StateRecord:
    assert result.final_state is not None
    return make_record(
        task,
        result.final_state,
        episode=result.episode,
        step=result.steps,
        success=result.success,
        dead_end=result.dead_end,
        truncated=result.truncated,
        instance=instance,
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
    twin: bool = False,
    instance: str | None = None,
    heuristic: Heuristic | None = None,
    planner: Planner | None = None,
) -> CollectStats:
    """Run ``episodes`` mc episodes (or ``planner``'s) and write a record per visited state.

    Episode ``first_episode + i`` is seeded by ``(seed, first_episode + i)``, so appending
    to a file continues its numbering with fresh episodes. ``stats`` (updated in place) lets a
    caller that is interrupted see how far the collection got. With ``twin`` every step's
    state is evaluated a second time (see the module docstring; final states have no
    actions and get no twin). ``planner`` replaces mc (``rollouts``, ``options`` and
    ``heuristic`` are then its own business); its records keep its Q per action when it is
    not mc. Twins are mc's only.
    """
    if planner is not None and twin:
        raise ValueError("twin evaluations are an mc collection's (planner mc)")
    twins = None
    if planner is None:
        opts = options or MCOptions(rollouts=rollouts)
        planner = MCPlanner(task, opts, heuristic, engine=engine)
        # the same options and rollout simulator: an identical planner, independent draws
        if twin:
            twins = TwinEvaluator(task, opts, engine=engine, simulator=planner.rollouts.sim)
    with_q = not isinstance(planner, MCPlanner)
    world = make_simulator_for(task, engine)
    stats = stats if stats is not None else CollectStats()
    for i in range(episodes):
        ep = first_episode + i
        if twins is not None:
            twins.start(seed, ep)

        def _step(t: GroundTask, rec: StepRecord, ep: int = ep) -> None:
            second = twins.evaluate(rec) if twins is not None else None
            writer.write(step_record(t, ep, rec, second, instance, with_q))
            stats.records += 1
            stats.explored += rec.explored
            stats.twins += second is not None
            if on_step is not None:
                on_step(stats)

        result = run_episode(
            task, planner, seed, ep, explore, world, keep_records=False, on_step=_step
        )
        writer.write(final_record(task, result, instance))
        stats.records += 1
        stats.episodes += 1
        stats.successes += result.success
        stats.dead_ends += result.dead_end
        stats.truncated += result.truncated
        if on_episode is not None:
            on_episode(stats, result)
    return stats
