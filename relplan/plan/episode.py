"""The episode runner: a planner's decisions executed in the simulator until the episode ends.

:func:`run_episode` resets the simulator, asks the planner for a decision at every step,
optionally replaces it by a uniformly random one (``explore``, for collecting training
data that contain bad states), applies it, and stops at success, dead end or the horizon.
Every step is kept as a :class:`StepRecord`: the state, every applicable action's
statistics (best and mean return, rollout count), the action taken and the reward.

Randomness: the seed is split (``numpy.random.SeedSequence.spawn``) into independent
streams for the world (the real outcomes), the planner's rollouts and exploration, so that
for the same seed the world draws do not depend on how many rollouts the planner used
and an episode is reproduced exactly. The world's outcomes come from one counter-based
stream (:mod:`relplan.sim.streams`) keyed by a draw of the world generator.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.protocol import Decision, Planner, make_simulator_for
from relplan.sim import reference as R
from relplan.sim.batch import BatchState, Simulator
from relplan.sim.streams import CounterDraws, base_from


@dataclass
class StepRecord:
    step: int  # decisions taken before this one
    state: R.State  # the state the decision was taken in
    decision: Decision  # what the planner recommended, with its statistics
    action: int  # what was executed (differs from decision.action when explored)
    explored: bool
    reward: float
    seconds: float  # planning time for this decision


@dataclass
class EpisodeResult:
    episode: int
    seed: int
    success: bool
    dead_end: bool
    truncated: bool
    steps: int  # decisions taken
    return_: float  # discounted return
    time: float  # simulated time that passed
    seconds: float  # wall-clock planning time (all decisions)
    records: list[StepRecord] = field(default_factory=list)
    final_state: R.State | None = None

    def to_json(self) -> dict[str, object]:
        return {
            "success": self.success,
            "dead_end": self.dead_end,
            "steps": self.steps,
            "return": self.return_,
            "seconds": self.seconds,
            "truncated": self.truncated,
            "time": self.time,
        }


StepCallback = Callable[[GroundTask, StepRecord], None]


def episode_seeds(seed: int, episode: int) -> tuple[np.random.Generator, ...]:
    """(world, planner, explore) generators for one episode of a seeded run."""
    world, planner, explore = np.random.SeedSequence([seed, episode]).spawn(3)
    return (
        np.random.default_rng(world),
        np.random.default_rng(planner),
        np.random.default_rng(explore),
    )


def run_episode(
    task: GroundTask,
    planner: Planner,
    seed: int,
    episode: int = 0,
    explore: float = 0.0,
    simulator: Simulator | None = None,
    engine: str = "auto",
    keep_records: bool = True,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    """Run one episode. ``(seed, episode)`` fixes every random draw of it.

    ``explore`` is the probability of executing a uniformly random applicable action
    instead of the planner's; the planner is still asked at every step, so that the
    record holds its statistics for the state. The episode ends at success, dead end or
    the horizon, whatever ``explore`` is.
    """
    if not 0.0 <= explore <= 1.0:
        raise ValueError(f"explore must be a probability in [0, 1] (got {explore})")
    sim = simulator if simulator is not None else make_simulator_for(task, engine)
    world_rng, plan_rng, explore_rng = episode_seeds(seed, episode)
    world = np.array([base_from(world_rng)], dtype=np.uint64)  # the world's stream key
    bs: BatchState = sim.reset(1, CounterDraws(world, 0))
    planner.reset()
    gamma = float(task.options.discount)
    disc, ret, seconds = 1.0, 0.0, 0.0
    records: list[StepRecord] = []
    while not bs.done[0]:
        if not sim.applicable(bs)[0].any():
            # stuck: no decision is applicable (possible with WAIT off); the episode ends
            # without success, like a truncated one
            bs.truncated[0] = True
            break
        state = bs.state(0)
        t0 = time.perf_counter()
        decision = planner.plan(bs, plan_rng)
        dt = time.perf_counter() - t0
        seconds += dt
        action, explored = decision.action, False
        if explore > 0.0 and explore_rng.random() < explore:
            options = np.flatnonzero(decision.applicable)
            action, explored = int(options[explore_rng.integers(options.size)]), True
        if not decision.applicable[action]:
            raise RuntimeError(
                f"planner {planner.name} chose {task.decisions[action].name}, "
                "which is not applicable"
            )
        draws = CounterDraws(world, bs.steps + 1)
        reward = float(sim.step(bs, np.array([action], dtype=np.int64), draws)[0])
        ret += disc * reward
        disc *= gamma
        record = StepRecord(int(state.steps), state, decision, action, explored, reward, dt)
        if keep_records:
            records.append(record)
        if on_step is not None:
            on_step(task, record)
    return EpisodeResult(
        episode=episode,
        seed=seed,
        success=bool(bs.success[0]),
        dead_end=bool(bs.dead_end[0]),
        truncated=bool(bs.truncated[0]),
        steps=int(bs.steps[0]),
        return_=ret,
        time=float(bs.time[0]),
        seconds=seconds,
        records=records,
        final_state=bs.state(0),
    )


@dataclass
class RunSummary:
    episodes: list[EpisodeResult]

    @property
    def n(self) -> int:
        return len(self.episodes)

    @property
    def success_rate(self) -> float:
        return sum(e.success for e in self.episodes) / self.n if self.n else 0.0

    @property
    def dead_ends(self) -> int:
        return sum(e.dead_end for e in self.episodes)

    @property
    def successful_steps(self) -> list[int]:
        return [e.steps for e in self.episodes if e.success]

    @property
    def mean_steps(self) -> float | None:
        s = self.successful_steps
        return float(np.mean(s)) if s else None

    @property
    def sd_steps(self) -> float | None:
        # population sd (ddof=0) over successful runs; 0 for a single run
        s = self.successful_steps
        return float(np.std(s)) if s else None

    @property
    def mean_return(self) -> float:
        return float(np.mean([e.return_ for e in self.episodes])) if self.n else 0.0

    @property
    def decisions(self) -> int:
        return sum(e.steps for e in self.episodes)

    @property
    def seconds_per_decision(self) -> float:
        d = self.decisions
        return sum(e.seconds for e in self.episodes) / d if d else 0.0

    def to_json(self) -> dict[str, object]:
        return {
            "episodes": [e.to_json() for e in self.episodes],
            "success_rate": self.success_rate,
            "mean_steps": self.mean_steps,
            "sd_steps": self.sd_steps,
            "seconds_per_decision": self.seconds_per_decision,
            "dead_ends": self.dead_ends,
            "mean_return": self.mean_return,
        }


def run_episodes(
    task: GroundTask,
    planner: Planner,
    episodes: int,
    seed: int,
    explore: float = 0.0,
    simulator: Simulator | None = None,
    engine: str = "auto",
    keep_records: bool = False,
    on_step: StepCallback | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
) -> RunSummary:
    """``episodes`` episodes, episode i seeded by ``(seed, i)``."""
    sim = simulator if simulator is not None else make_simulator_for(task, engine)
    results = []
    for i in range(episodes):
        result = run_episode(
            task, planner, seed, i, explore, sim, keep_records=keep_records, on_step=on_step
        )
        results.append(result)
        if on_episode is not None:
            on_episode(result)
    return RunSummary(results)
