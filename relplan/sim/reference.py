"""The reference interpreter: the semantics of docs/semantics.md in plain Python sets.

It is the oracle the fast engine is tested against, not the fast path. One short
function per step of the semantics:

    reset    start facts and timers, then forward chaining
    step     apply the decision (or WAIT), forward-chain world rules, score, check the end

Randomness comes from a :class:`Draws` object so that the fast engine and this
interpreter can be driven by exactly the same numbers: one uniform per decision (for a
stochastic decision's outcome) and, per chaining round, one uniform per ground world rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from relplan.ground.task import Conjunction, Effect, GroundRule, GroundTask

EPS = 1e-9
IDLE_WAIT = 1.0  # WAIT with no running activity takes one time unit and changes nothing


class ChainingError(Exception):
    """World rules kept changing the state for more than ``max_chaining`` rounds."""

    def __init__(self, rules: Sequence[str], rounds: int):
        self.rules = list(rules)
        self.rounds = rounds
        names = ", ".join(sorted(set(self.rules))[:8])
        super().__init__(
            f"forward chaining did not reach a fixpoint after {rounds} rounds; "
            f"these world rules keep changing the state: {names}"
        )


class Draws(Protocol):
    def decision(self) -> float: ...

    def round(self, n: int) -> Sequence[float]: ...

    def length(self, fact: int) -> float:
        """The uniform for the length of activity ``fact`` starting in the current phase
        (asked in increasing fact order, only for random durations)."""
        ...


class RngDraws:
    """Draws from a numpy Generator, consumed in the same order as the fast engine's."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def decision(self) -> float:
        return float(self.rng.random())

    def round(self, n: int) -> Sequence[float]:
        return self.rng.random(n).tolist()

    def length(self, fact: int) -> float:
        return float(self.rng.random())


@dataclass(frozen=True)
class State:
    facts: frozenset[int]
    timers: tuple[tuple[int, float], ...] = ()  # running activities: (fact, remaining > 0)
    time: float = 0.0
    steps: int = 0
    last: int = -1  # the last decision taken; -1 before the first

    def timer_dict(self) -> dict[int, float]:
        return dict(self.timers)


@dataclass(frozen=True)
class Step:
    state: State
    reward: float
    duration: float
    success: bool
    dead_end: bool
    truncated: bool
    added: tuple[int, ...] = field(default=())
    removed: tuple[int, ...] = field(default=())

    @property
    def done(self) -> bool:
        return self.success or self.dead_end or self.truncated


# -- the semantics, one function each ------------------------------------------------------


def holds(c: Conjunction, facts: frozenset[int] | set[int]) -> bool:
    """Every positive fact present, no negative one."""
    return facts.issuperset(c.pos) and facts.isdisjoint(c.neg)


def is_applicable(rule: GroundRule, facts: frozenset[int] | set[int]) -> bool:
    """Every positive precondition present, no negative one."""
    return facts.issuperset(rule.pre_pos) and facts.isdisjoint(rule.pre_neg)


def applicable(task: GroundTask, state: State) -> list[int]:
    """The decisions available in ``state`` (WAIT included when enabled), in index order."""
    return [d.index for d in task.decisions if d.is_wait or is_applicable(d, state.facts)]


def choose_outcome(probabilities: Sequence[float], u: float) -> int:
    """The outcome that uniform ``u`` selects: the first whose cumulative probability exceeds u."""
    acc = 0.0
    for i, p in enumerate(probabilities):
        acc += p
        if u < acc:
            return i
    return len(probabilities) - 1


def random_facts(effects: Sequence[Effect]) -> list[int]:
    """The activities that ``effects`` start with a random length, in increasing order:
    one uniform each (shared by every effect that starts it)."""
    return sorted({f for e in effects for f, _ in e.random_starts})


def draw_lengths(effects: Sequence[Effect], draws: Draws) -> dict[int, float]:
    """The uniforms of the random lengths that ``effects`` need, asked fact by fact."""
    return {f: draws.length(f) for f in random_facts(effects)}


def apply_effects(
    facts: set[int],
    timers: dict[int, float],
    effects: Sequence[Effect],
    u: Mapping[int, float] | None = None,
) -> None:
    """Apply effects that happen together: all deletes, then all adds, then all starts
    (the longest duration wins when two effects start the same activity). A random
    length is its distribution's inverse CDF at the activity's uniform ``u[f]``."""
    for e in effects:
        for f in e.deletes:
            facts.discard(f)
            timers.pop(f, None)
    for e in effects:
        facts.update(e.adds)
    started: dict[int, float] = {}
    for e in effects:
        drawn = dict(e.random_starts)
        for f, dur in e.starts:
            if f in drawn:
                if u is None or f not in u:
                    raise ValueError(f"no draw given for the random length of fact {f}")
                dur = drawn[f].length(u[f])
            started[f] = max(dur, started.get(f, 0.0))
    for f, dur in started.items():
        facts.add(f)
        timers[f] = dur


def start_timers(task: GroundTask, draws: Draws) -> dict[int, float]:
    """The start state's timers, random lengths drawn (phase 0 of ``t = 0``)."""
    timers = dict(task.init_timers)
    for f, d in task.init_random:
        timers[f] = d.length(draws.length(f))
    return timers


def wait(task: GroundTask, facts: set[int], timers: dict[int, float]) -> float:
    """Advance time to the next activity end; return the time that passed."""
    if not timers:
        return IDLE_WAIT
    w = min(timers.values())
    for f in sorted(timers):
        left = timers[f] - w
        if left <= EPS:
            del timers[f]
            facts.add(task.terminates[f])
        else:
            timers[f] = left
    return w


def chain(task: GroundTask, facts: set[int], timers: dict[int, float], draws: Draws) -> None:
    """Fire world rules until a round changes nothing. In each round every instance whose
    preconditions hold in the round's starting state fires once, with a sampled outcome."""
    rules = task.world_rules
    rounds = 0
    while True:
        firing = [r for r in rules if is_applicable(r, facts)]
        if not firing:
            return
        if rounds > task.options.max_chaining:
            raise ChainingError([r.name for r in firing], task.options.max_chaining)
        u = draws.round(len(rules))
        before = (frozenset(facts), tuple(sorted(timers.items())))
        chosen = [r.outcomes[choose_outcome(r.probabilities, u[r.index])] for r in firing]
        apply_effects(facts, timers, chosen, draw_lengths(chosen, draws))
        if (frozenset(facts), tuple(sorted(timers.items()))) == before:
            return
        rounds += 1


def step_reward(
    task: GroundTask, facts: frozenset[int], duration: float, success: bool, dead_end: bool
) -> float:
    o = task.options
    r = -o.step_cost - o.time_cost * duration
    for term in task.reward_terms:
        if any(holds(c, facts) for c in term.conjunctions):
            r += term.value
    if success:
        r += o.goal_reward
    if dead_end:
        r -= o.dead_end_cost
    return r


def is_goal(task: GroundTask, facts: frozenset[int] | set[int]) -> bool:
    return task.goal_reachable and holds(task.goal, facts)


def is_dead_end(task: GroundTask, facts: frozenset[int] | set[int]) -> bool:
    return any(holds(c, facts) for c in task.deadends)


def reset(task: GroundTask, draws: Draws) -> State:
    facts = set(task.init)
    timers = start_timers(task, draws)
    chain(task, facts, timers, draws)
    return State(frozenset(facts), tuple(sorted(timers.items())))


def step(task: GroundTask, state: State, decision: int, draws: Draws) -> Step:
    """Take one decision in ``state``. The caller makes sure the decision is applicable."""
    rule = task.decisions[decision]
    facts = set(state.facts)
    timers = state.timer_dict()
    u = draws.decision()
    if rule.is_wait:
        duration = wait(task, facts, timers)
    else:
        duration = 0.0
        chosen = [rule.outcomes[choose_outcome(rule.probabilities, u)]]
        apply_effects(facts, timers, chosen, draw_lengths(chosen, draws))
    chain(task, facts, timers, draws)
    new_facts = frozenset(facts)
    success = is_goal(task, new_facts)
    dead_end = not success and is_dead_end(task, new_facts)
    steps = state.steps + 1
    truncated = not (success or dead_end) and steps >= task.options.horizon
    new = State(new_facts, tuple(sorted(timers.items())), state.time + duration, steps, decision)
    return Step(
        state=new,
        reward=step_reward(task, new_facts, duration, success, dead_end),
        duration=duration,
        success=success,
        dead_end=dead_end,
        truncated=truncated,
        added=tuple(sorted(new_facts - state.facts)),
        removed=tuple(sorted(state.facts - new_facts)),
    )


def describe(task: GroundTask, state: State) -> list[str]:
    """The state's facts as canonical strings; running activities carry their remaining time."""
    timers = state.timer_dict()
    out = []
    for f in sorted(state.facts):
        text = task.facts[f]
        if f in timers:
            text += f"={timers[f]:g}"
        out.append(text)
    return out
