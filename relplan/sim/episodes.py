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

    def to_json(self) -> dict[str, object]:
        return {
            "decision": self.decision,
            "added": self.added,
            "removed": self.removed,
            "reward": self.reward,
            "time": self.time,
        }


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
        rewards = sim.step(bs, decisions, draws)
        ret += np.where(live, weight * rewards, 0.0)
        weight = np.where(live, weight * gamma, weight)
        if before is not None:
            for b in live.ravel().nonzero()[0]:
                added = np.flatnonzero(bs.facts[b] & ~before[b])
                removed = np.flatnonzero(before[b] & ~bs.facts[b])
                traces[b].append(
                    TraceStep(
                        decision=task.decisions[int(decisions[b])].name,
                        added=task.fact_names(added.tolist()),
                        removed=task.fact_names(removed.tolist()),
                        reward=float(rewards[b]),
                        time=float(bs.time[b]),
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
