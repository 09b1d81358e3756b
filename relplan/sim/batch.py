"""The batch-simulator protocol shared by the fast engine and the reference interpreter.

Planners simulate many rollouts at once. A :class:`BatchState` holds ``B`` states as
dense arrays (the format heuristics read); a :class:`Simulator` resets, lists applicable
decisions and steps a whole batch. :class:`ReferenceBatch` implements the protocol by
running the reference interpreter row by row: it is slow, and it is what the fast engine
is checked and benchmarked against.

Draw order (both implementations): per step one uniform per row for the decision's
outcome, then per chaining round one uniform per row and ground world rule, for as
long as any row's chaining is still going. A row that is already done is left as it is.
Activities started with a random length take one more uniform each, per phase (the
decision's effect or the start state, then each chaining round) in one ``lengths`` call
over the (row, fact) pairs in increasing row-then-fact order, made only when a pair exists.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from typing import Protocol

import numpy as np

from relplan.ground.task import Effect, GroundTask
from relplan.sim import reference as R


@dataclass
class BatchState:
    facts: np.ndarray  # (B, F) bool
    timers: np.ndarray  # (B, F) float64, remaining time of running activities, else 0
    time: np.ndarray  # (B,) float64
    steps: np.ndarray  # (B,) int64, decisions taken
    last: np.ndarray  # (B,) int64, last decision (-1 before the first)
    success: np.ndarray  # (B,) bool
    dead_end: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool

    def __len__(self) -> int:
        return int(self.facts.shape[0])

    @property
    def done(self) -> np.ndarray:
        return self.success | self.dead_end | self.truncated

    def copy(self) -> BatchState:
        return BatchState(*(getattr(self, f).copy() for f in _FIELDS))

    def take(self, rows: np.ndarray | Sequence[int]) -> BatchState:
        """The given rows (with repetition) as a new batch."""
        idx = np.asarray(rows, dtype=np.int64)
        return BatchState(*(getattr(self, f)[idx].copy() for f in _FIELDS))

    @classmethod
    def empty(cls, n: int, n_facts: int) -> BatchState:
        return cls(
            facts=np.zeros((n, n_facts), dtype=bool),
            timers=np.zeros((n, n_facts), dtype=np.float64),
            time=np.zeros(n, dtype=np.float64),
            steps=np.zeros(n, dtype=np.int64),
            last=np.full(n, -1, dtype=np.int64),
            success=np.zeros(n, dtype=bool),
            dead_end=np.zeros(n, dtype=bool),
            truncated=np.zeros(n, dtype=bool),
        )

    @classmethod
    def from_states(cls, task: GroundTask, states: Sequence[R.State]) -> BatchState:
        """Reference states as one batch (not done). Vectorised: one scatter for all facts,
        one for all timers, so planners can build large batches cheaply."""
        n = len(states)
        bs = cls.empty(n, task.n_facts)
        if n == 0:
            return bs
        lens = [len(s.facts) for s in states]
        cols = np.fromiter(chain.from_iterable(s.facts for s in states), np.int64, sum(lens))
        bs.facts[np.repeat(np.arange(n), lens), cols] = True
        tlens = [len(s.timers) for s in states]
        if any(tlens):
            pairs = np.array(
                list(chain.from_iterable(s.timers for s in states)), dtype=np.float64
            ).reshape(-1, 2)
            bs.timers[np.repeat(np.arange(n), tlens), pairs[:, 0].astype(np.int64)] = pairs[:, 1]
        bs.time[:] = np.fromiter((s.time for s in states), np.float64, n)
        bs.steps[:] = np.fromiter((s.steps for s in states), np.int64, n)
        bs.last[:] = np.fromiter((s.last for s in states), np.int64, n)
        return bs

    def state(self, b: int) -> R.State:
        """Row ``b`` as a reference-interpreter state."""
        facts = frozenset(np.flatnonzero(self.facts[b]).tolist())
        running = np.flatnonzero(self.timers[b] > 0)
        timers = tuple((int(f), float(self.timers[b, f])) for f in running)
        return R.State(facts, timers, float(self.time[b]), int(self.steps[b]), int(self.last[b]))


_FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


class BatchDraws(Protocol):
    def decision(self, n: int) -> np.ndarray: ...

    def round(self, n: int, rules: int) -> np.ndarray: ...

    def lengths(self, rows: np.ndarray, facts: np.ndarray) -> np.ndarray:
        """One uniform per (row, activity fact) pair starting with a random length."""
        ...


class RngBatchDraws:
    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def decision(self, n: int) -> np.ndarray:
        return self.rng.random(n)

    def round(self, n: int, rules: int) -> np.ndarray:
        return self.rng.random((n, rules))

    def lengths(self, rows: np.ndarray, facts: np.ndarray) -> np.ndarray:
        return self.rng.random(len(rows))


class RecordingDraws:
    """Wraps draws and keeps every array handed out (for replaying in another engine)."""

    def __init__(self, inner: BatchDraws):
        self.inner = inner
        self.log: list[tuple[str, np.ndarray]] = []

    def decision(self, n: int) -> np.ndarray:
        u = self.inner.decision(n)
        self.log.append(("decision", u.copy()))
        return u

    def round(self, n: int, rules: int) -> np.ndarray:
        u = self.inner.round(n, rules)
        self.log.append(("round", u.copy()))
        return u

    def lengths(self, rows: np.ndarray, facts: np.ndarray) -> np.ndarray:
        u = self.inner.lengths(rows, facts)
        self.log.append(("lengths", u.copy()))
        return u


def as_draws(rng_or_draws: np.random.Generator | BatchDraws) -> BatchDraws:
    if isinstance(rng_or_draws, np.random.Generator):
        return RngBatchDraws(rng_or_draws)
    return rng_or_draws


class Simulator(Protocol):
    task: GroundTask

    def reset(self, n: int, rng: np.random.Generator | BatchDraws) -> BatchState: ...

    def applicable(self, bs: BatchState) -> np.ndarray:
        """(B, D) bool: which decisions each row may take (all False for done rows)."""
        ...

    def step(
        self, bs: BatchState, decisions: np.ndarray, rng: np.random.Generator | BatchDraws
    ) -> np.ndarray:
        """Apply one decision per row in place; return the (B,) rewards (0 for done rows)."""
        ...


def batch_lengths(
    chosen: Sequence[tuple[int, Sequence[Effect]]], draws: BatchDraws
) -> dict[int, dict[int, float]]:
    """The uniforms of one phase's random lengths: ``chosen`` is (row, effects) in row
    order; one ``lengths`` call for all pairs, none when there is none."""
    pairs = [(b, f) for b, effects in chosen for f in R.random_facts(effects)]
    out: dict[int, dict[int, float]] = {b: {} for b, _ in chosen}
    if pairs:
        rows = np.array([b for b, _ in pairs], dtype=np.int64)
        facts = np.array([f for _, f in pairs], dtype=np.int64)
        for (b, f), u in zip(pairs, draws.lengths(rows, facts).tolist(), strict=True):
            out[b][f] = u
    return out


class ReferenceBatch:
    """The :class:`Simulator` protocol on top of the reference interpreter, row by row."""

    def __init__(self, task: GroundTask):
        self.task = task

    def _chain_rows(
        self, rows: list[tuple[int, set[int], dict[int, float]]], draws: BatchDraws, n: int
    ) -> None:
        task = self.task
        active = [r for r in rows]
        rules = task.world_rules
        rounds = 0
        while active:
            firing = [(b, f, t, [r for r in rules if R.is_applicable(r, f)]) for b, f, t in active]
            firing = [x for x in firing if x[3]]
            if not firing:
                return
            if rounds > task.options.max_chaining:
                raise R.ChainingError(
                    [r.name for x in firing for r in x[3]], task.options.max_chaining
                )
            u = draws.round(n, len(rules))
            chosen = [
                (b, [r.outcomes[R.choose_outcome(r.probabilities, u[b, r.index])] for r in fr])
                for b, _, _, fr in firing
            ]
            lengths = batch_lengths(chosen, draws)
            still = []
            for (b, f, t, _), (_, effects) in zip(firing, chosen, strict=True):
                before = (frozenset(f), tuple(sorted(t.items())))
                R.apply_effects(f, t, effects, lengths[b])
                if (frozenset(f), tuple(sorted(t.items()))) != before:
                    still.append((b, f, t))
            active = still
            rounds += 1

    def reset(self, n: int, rng: np.random.Generator | BatchDraws) -> BatchState:
        draws = as_draws(rng)
        task = self.task
        timers = dict(task.init_timers)
        rows = [(b, set(task.init), dict(timers)) for b in range(n)]
        if task.init_random and n:
            facts = np.array([f for f, _ in task.init_random], dtype=np.int64)
            u = draws.lengths(np.repeat(np.arange(n), facts.size), np.tile(facts, n))
            for b, t in enumerate(rows):
                for j, (f, d) in enumerate(task.init_random):
                    t[2][f] = d.length(float(u[b * facts.size + j]))
        self._chain_rows(rows, draws, n)
        states = [R.State(frozenset(f), tuple(sorted(t.items()))) for _, f, t in rows]
        return BatchState.from_states(self.task, states)

    def applicable(self, bs: BatchState) -> np.ndarray:
        out = np.zeros((len(bs), self.task.n_decisions), dtype=bool)
        done = bs.done
        for b in range(len(bs)):
            if not done[b]:
                out[b, R.applicable(self.task, bs.state(b))] = True
        return out

    def step(
        self, bs: BatchState, decisions: np.ndarray, rng: np.random.Generator | BatchDraws
    ) -> np.ndarray:
        task = self.task
        draws = as_draws(rng)
        n = len(bs)
        u_dec = draws.decision(n)
        rewards = np.zeros(n)
        done = bs.done.copy()
        rows = []
        durations = {}
        chosen: list[tuple[int, list[Effect]]] = []
        for b in range(n):
            if done[b]:
                continue
            s = bs.state(b)
            rule = task.decisions[int(decisions[b])]
            facts, timers = set(s.facts), s.timer_dict()
            if rule.is_wait:
                durations[b] = R.wait(task, facts, timers)
            else:
                durations[b] = 0.0
                chosen.append((b, [rule.outcomes[R.choose_outcome(rule.probabilities, u_dec[b])]]))
            rows.append((b, facts, timers))
        lengths = batch_lengths(chosen, draws)
        effects_of = dict(chosen)
        for b, facts, timers in rows:
            if b in effects_of:
                R.apply_effects(facts, timers, effects_of[b], lengths[b])
        self._chain_rows(rows, draws, n)
        for b, facts, timers in rows:
            f = frozenset(facts)
            success = R.is_goal(task, f)
            dead = not success and R.is_dead_end(task, f)
            steps = int(bs.steps[b]) + 1
            trunc = not (success or dead) and steps >= task.options.horizon
            rewards[b] = R.step_reward(task, f, durations[b], success, dead)
            bs.facts[b] = False
            bs.facts[b, list(facts)] = True
            bs.timers[b] = 0.0
            for fid, t in timers.items():
                bs.timers[b, fid] = t
            bs.time[b] += durations[b]
            bs.steps[b] = steps
            bs.last[b] = int(decisions[b])
            bs.success[b], bs.dead_end[b], bs.truncated[b] = success, dead, trunc
        return rewards
