"""Random-policy episodes on a batch simulator (what `relplan simulate` runs).

The random policy picks uniformly among the applicable decisions, WAIT included, as the
thesis's Monte-Carlo planner does in its rollouts. Every episode has its own
counter-based stream (:mod:`relplan.sim.streams`, key ``e`` of the seed's family), so the
compiled kernel (all cores), the fast engine and the reference interpreter produce the
same episodes for the same seed, in any batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relplan.ground.task import GroundTask
from relplan.sim.batch import BatchState, Simulator
from relplan.sim.engine import FastEngine
from relplan.sim.kernel import STUCK, kernel_for, random_episodes
from relplan.sim.step import DEAD_END, HORIZON, SUCCESS
from relplan.sim.streams import CounterDraws, choose_kth, seed_base, stream_keys

BATCH = 1024


def random_decisions(applicable: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random applicable decision per row ((B, D) bool -> (B,) int64).
    Rows with no applicable decision (done rows) get 0. Draws one uniform per row."""
    b, d = applicable.shape
    u = rng.random(b)
    flat = applicable.ravel().nonzero()[0]  # row-major: each row's choices, in index order
    if flat.size == 0:
        return np.zeros(b, dtype=np.int64)
    counts = np.bincount(flat // d, minlength=b)
    first = np.cumsum(counts) - counts
    # u < 1, so floor(u * count) < count: the pick stays within the row's choices.
    pick = (u * counts).astype(np.int64)
    out = flat[np.minimum(first + pick, flat.size - 1)] % d
    out[counts == 0] = 0
    return out


@dataclass
class TraceStep:
    """One decision of an episode and what it changed (after forward chaining)."""

    decision: str
    added: list[str]
    removed: list[str]
    reward: float
    time: float  # the time after the decision
    # activities with a random duration that this step started, with their drawn lengths
    started: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        data: dict[str, object] = {
            "decision": self.decision,
            "added": self.added,
            "removed": self.removed,
            "reward": self.reward,
            "time": self.time,
        }
        if self.started:
            data["started"] = self.started
        return data


@dataclass
class Episode:
    success: bool
    dead_end: bool
    truncated: bool
    decisions: int
    time: float
    ret: float  # the discounted return
    stuck: bool = False  # ended because no decision was applicable (WAIT disabled)
    trace: list[TraceStep] | None = field(default=None)

    @property
    def outcome(self) -> str:
        if self.success:
            return "success"
        if self.dead_end:
            return "dead end"
        if self.stuck:
            return "no decision"
        return "horizon"

    def to_json(self) -> dict[str, object]:
        data: dict[str, object] = {
            "success": self.success,
            "dead_end": self.dead_end,
            "decisions": self.decisions,
            "time": self.time,
            "return": self.ret,
        }
        if self.trace is not None:
            data["trace"] = [s.to_json() for s in self.trace]
        return data


def run_random_episodes(
    sim: Simulator,
    episodes: int,
    seed: int,
    trace: bool = False,
    compiled: bool | None = None,
) -> list[Episode]:
    """``episodes`` random-policy episodes from the start state, deterministic in ``seed``.

    Episode ``e`` draws everything (policy choices, outcomes) from stream key ``e`` of the
    seed's family (:mod:`relplan.sim.streams`), so it is the same episode whatever the
    engine and the batch. ``compiled``: run in the compiled kernel (None: when numba is
    installed, ``sim`` is the fast engine and no trace is asked for); otherwise in batches
    of ``BATCH`` rows on ``sim``. Raises :class:`relplan.sim.reference.ChainingError` if
    world rules loop."""
    keys = stream_keys(seed_base(seed), episodes)
    if compiled is None:
        compiled = not trace and kernel_for(sim) is not None
    if compiled:
        if trace:
            raise ValueError("the compiled kernel keeps no trace: run traces on an engine")
        if not isinstance(sim, FastEngine) or kernel_for(sim) is None:
            raise ValueError("the compiled kernel needs numba installed and the fast engine")
        return _compiled(sim, keys)
    out: list[Episode] = []
    while len(out) < episodes:
        lo = len(out)
        out.extend(_batch(sim, keys[lo : lo + BATCH], trace))
    return out


def _compiled(engine: FastEngine, keys: np.ndarray) -> list[Episode]:
    res = random_episodes(engine, keys)
    code = res.code
    return [
        Episode(
            success=bool(code[e] == SUCCESS),
            dead_end=bool(code[e] == DEAD_END),
            truncated=bool(code[e] == HORIZON or code[e] == STUCK),
            stuck=bool(code[e] == STUCK),
            decisions=int(res.decisions[e]),
            time=float(res.time[e]),
            ret=float(res.returns[e]),
        )
        for e in range(keys.size)
    ]


def _batch(sim: Simulator, keys: np.ndarray, trace: bool) -> list[Episode]:
    task = sim.task
    n = keys.size
    gamma = task.options.discount
    bs: BatchState = sim.reset(n, CounterDraws(keys, 0))
    ret = np.zeros(n)
    weight = np.ones(n)
    traces: list[list[TraceStep]] = [[] for _ in range(n)]
    stuck = np.zeros(n, dtype=bool)
    random = random_start_facts(task) if trace else np.zeros(0, dtype=np.int64)
    wait = task.wait_index if task.wait_index is not None else -1
    while not bs.done.all():
        app = sim.applicable(bs)
        # Without WAIT a state may offer no decision at all: the episode ends there.
        none = ~bs.done & ~app.any(1)
        if none.any():
            stuck |= none
            bs.truncated |= none
            if bs.done.all():
                break
        live = ~bs.done
        draws = CounterDraws(keys, bs.steps + 1)
        decisions = choose_kth(app, draws.policy(n))
        before = bs.facts.copy() if trace else None
        timers_before = bs.timers.copy() if trace else None
        rewards = sim.step(bs, decisions, draws)
        ret += np.where(live, weight * rewards, 0.0)
        weight = np.where(live, weight * gamma, weight)
        if before is not None:
            for b in live.ravel().nonzero()[0]:
                added = np.flatnonzero(bs.facts[b] & ~before[b])
                removed = np.flatnonzero(before[b] & ~bs.facts[b])
                started = _started(
                    random, timers_before[b], bs.timers[b], bool(decisions[b] == wait)
                )
                traces[b].append(
                    TraceStep(
                        decision=task.decisions[int(decisions[b])].name,
                        added=task.fact_names(added.tolist()),
                        removed=task.fact_names(removed.tolist()),
                        reward=float(rewards[b]),
                        time=float(bs.time[b]),
                        started={task.facts[f]: t for f, t in started.items()},
                    )
                )
    return [
        Episode(
            success=bool(bs.success[b]),
            dead_end=bool(bs.dead_end[b]),
            truncated=bool(bs.truncated[b]),
            stuck=bool(stuck[b]),
            decisions=int(bs.steps[b]),
            time=float(bs.time[b]),
            ret=float(ret[b]),
            trace=traces[b] if trace else None,
        )
        for b in range(n)
    ]


def random_start_facts(task: GroundTask) -> np.ndarray:
    """The activity facts that some effect (or the start state) starts with a random length."""
    facts = {f for f, _ in task.init_random} | {
        f
        for r in (*task.decisions, *task.world_rules)
        for e in r.outcomes
        for f, _ in e.random_starts
    }
    return np.array(sorted(facts), dtype=np.int64)


def _started(
    random: np.ndarray, before: np.ndarray, after: np.ndarray, wait: bool
) -> dict[int, float]:
    """The random-length activities whose timer this step set: running afterwards, and not
    what the step left of their timer before (a WAIT takes ``t - w`` with ``w`` the
    smallest running timer, the engines' operation; a decision takes no time)."""
    running = before[before > 0]
    w = float(running.min()) if wait and running.size else 0.0
    out = {}
    for f in random.tolist():
        t = float(after[f])
        if t > 0 and not (before[f] > 0 and t == float(before[f]) - w):
            out[f] = t
    return out


def summary(episodes: list[Episode]) -> dict[str, object]:
    """The JSON report of `relplan simulate`: per-episode outcomes and the summary."""
    n = len(episodes)
    total = sum(e.decisions for e in episodes)
    return {
        "episodes": [e.to_json() for e in episodes],
        "success_rate": (sum(e.success for e in episodes) / n) if n else 0.0,
        "mean_decisions": (total / n) if n else 0.0,
        "total_decisions": total,
    }
