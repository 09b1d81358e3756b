"""Exact successor distributions: what :func:`relplan.sim.reference.step` does, as probabilities.

The reference interpreter samples: one uniform for the decision's outcome, then per
chaining round one uniform per world-rule instance. This module enumerates instead:

    successors(task, state, d)   every Step that ``reference.step(task, state, d, draws)``
                                 can return, with its probability
    initial_distribution(task)   every State that ``reference.reset`` can return

A chaining round's joint outcome is the product of the outcomes of the instances that fire
in it (the draws are independent); branches that reach the same facts and timers are
merged, both between rounds and in the final distribution. Zero-probability outcomes are
left out, so every listed result has a positive probability.

Internally a state's facts are a Python ``int`` bitset (bit ``i`` = fact ``i``) and its
timers a sorted tuple of ``(fact, remaining)``; :class:`OutcomeModel` holds the task
compiled into masks, which is what the exact solver uses directly.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import product

from relplan.ground.durations import Distribution, joint_lengths
from relplan.ground.task import Conjunction, Effect, GroundRule, GroundTask
from relplan.sim.reference import EPS, IDLE_WAIT, ChainingError, State, Step

Timers = tuple[tuple[int, float], ...]


def outcome_probabilities(probabilities: Sequence[float]) -> list[float]:
    """The probability that :func:`reference.choose_outcome` picks each outcome for a uniform
    ``u`` in [0, 1): outcome ``i`` owns ``[cum[i-1], cum[i])`` clipped to [0, 1), and the last
    outcome also owns whatever the cumulative sum leaves uncovered."""
    n = len(probabilities)
    out: list[float] = []
    acc = 0.0
    for i, p in enumerate(probabilities):
        lo = min(max(acc, 0.0), 1.0)
        acc += p
        hi = 1.0 if i == n - 1 else min(max(acc, 0.0), 1.0)
        out.append(max(hi - lo, 0.0))
    return out


def to_mask(facts: Iterable[int]) -> int:
    m = 0
    for f in facts:
        m |= 1 << f
    return m


def _bits(mask: int) -> list[int]:
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


def from_mask(mask: int) -> frozenset[int]:
    return frozenset(_bits(mask))


@dataclass(frozen=True)
class _Outcome:
    delete: int  # mask of deleted facts (their timers are dropped too)
    add: int
    starts: tuple[tuple[int, float], ...]
    deleted: tuple[int, ...]  # the deleted facts, to drop timers without scanning bits
    random: tuple[tuple[int, Distribution], ...] = ()  # starts with a discrete random length


@dataclass(frozen=True)
class _Rule:
    pos: int
    neg: int
    outcomes: tuple[tuple[float, _Outcome], ...]  # positive-probability outcomes only


@dataclass(frozen=True)
class _Conj:
    pos: int
    neg: int

    def holds(self, m: int) -> bool:
        return (m & self.pos) == self.pos and not (m & self.neg)


def _compile_effect(e: Effect) -> _Outcome:
    return _Outcome(
        to_mask(e.deletes), to_mask(e.adds), tuple(e.starts), tuple(e.deletes), e.random_starts
    )


def _compile_rule(r: GroundRule) -> _Rule:
    probs = outcome_probabilities(r.probabilities)
    # choose_outcome only ever picks among the first len(probabilities) outcomes
    pairs = zip(probs, r.outcomes, strict=False)
    outs = tuple((p, _compile_effect(e)) for p, e in pairs if p > 0.0)
    return _Rule(to_mask(r.pre_pos), to_mask(r.pre_neg), outs)


def _compile_conj(c: Conjunction) -> _Conj:
    return _Conj(to_mask(c.pos), to_mask(c.neg))


def _apply(m: int, timers: dict[int, float], effects: Sequence[_Outcome]) -> int:
    """:func:`reference.apply_effects` on a bitset: all deletes, then adds, then starts."""
    for e in effects:
        if e.delete:
            m &= ~e.delete
            for f in e.deleted:
                timers.pop(f, None)
    for e in effects:
        m |= e.add
    started: dict[int, float] = {}
    for e in effects:
        for f, dur in e.starts:
            started[f] = max(dur, started.get(f, 0.0))
    for f, dur in started.items():
        m |= 1 << f
        timers[f] = dur
    return m


def _apply_one(
    m: int, timers: Timers, effects: Sequence[_Outcome]
) -> list[tuple[float, int, Timers]]:
    """:func:`_apply` as a one-result law (a task without random durations)."""
    t = dict(timers)
    m2 = _apply(m, t, effects)
    return [(1.0, m2, tuple(sorted(t.items())))]


def _apply_all(
    m: int, timers: Timers, effects: Sequence[_Outcome]
) -> list[tuple[float, int, Timers]]:
    """:func:`_apply` with the random lengths enumerated: every (probability, facts,
    timers) the effects can give. An activity's length is the longest of its starts, the
    discrete ones sharing one uniform (:func:`joint_lengths`); different activities draw
    independently, so their laws multiply."""
    t = dict(timers)
    m2 = _apply(m, t, effects)
    laws: dict[int, list[Distribution]] = {}
    fixed: dict[int, float] = {}
    for e in effects:
        drawn = dict(e.random)
        for f, dur in e.starts:
            if f in drawn:
                laws.setdefault(f, []).append(drawn[f])
            else:
                fixed[f] = max(dur, fixed.get(f, 0.0))
    if not laws:
        return [(1.0, m2, tuple(sorted(t.items())))]
    facts = sorted(laws)
    per_fact = [joint_lengths(laws[f], fixed.get(f, 0.0)) for f in facts]
    out = []
    for combo in product(*per_fact):
        p = 1.0
        for f, (q, x) in zip(facts, combo, strict=True):
            p *= q
            t[f] = x
        out.append((p, m2, tuple(sorted(t.items()))))
    return out


class ContinuousDurationError(ValueError):
    """Exact distributions need finitely many lengths; the task has a continuous one."""

    def __init__(self, families: Sequence[str]):
        self.families = list(families)
        super().__init__(
            f"the task has continuous durations ({', '.join(self.families)}): every draw "
            "is a different timer, so the states cannot be enumerated"
        )


class OutcomeModel:
    """A task compiled into bitsets, with the exact distributions of decisions and chaining.

    Chaining results are memoised by the post-decision state (many decisions lead to the
    same intermediate state), so repeated queries are cheap.
    """

    def __init__(self, task: GroundTask):
        continuous = task.continuous_durations
        if continuous:
            raise ContinuousDurationError(continuous)
        self.task = task
        # random lengths enumerated only where there are some (the fixed path stays lean)
        self._apply = _apply_all if task.random_durations else _apply_one
        self.decisions = tuple(_compile_rule(d) for d in task.decisions)
        self.wait = tuple(d.is_wait for d in task.decisions)
        self.world = tuple(_compile_rule(r) for r in task.world_rules)
        self.world_names = tuple(r.name for r in task.world_rules)
        self.goal = _compile_conj(task.goal)
        self.deadends = tuple(_compile_conj(c) for c in task.deadends)
        self.reward_terms = tuple(
            (t.value, tuple(_compile_conj(c) for c in t.conjunctions)) for t in task.reward_terms
        )
        self.terminates = dict(task.terminates)
        self._index_world_rules()
        # (index, pos, neg) per decision, WAIT with empty masks (always applicable)
        self._decision_masks = tuple(
            (i, 0, 0) if w else (i, r.pos, r.neg)
            for i, (r, w) in enumerate(zip(self.decisions, self.wait, strict=True))
        )
        self._chain_cache: dict[tuple[int, Timers], list[tuple[float, int, Timers]]] = {}

    def _index_world_rules(self) -> None:
        """Index world rules by one positive precondition each (the one fewest rules share),
        so that a chaining round looks only at rules whose key fact holds. In the toolbox the
        keys are the (Terminate ...) facts, absent after most decisions."""
        freq: dict[int, int] = {}
        for r in self.world:
            for f in _bits(r.pos):
                freq[f] = freq.get(f, 0) + 1
        self._unkeyed: list[int] = []
        self._keyed: dict[int, list[int]] = {}
        for i, r in enumerate(self.world):
            if r.pos:
                key = min(_bits(r.pos), key=lambda f: (freq[f], f))
                self._keyed.setdefault(key, []).append(i)
            else:
                self._unkeyed.append(i)
        self._keymask = to_mask(self._keyed)

    def firing(self, m: int) -> list[int]:
        """The world rules whose preconditions hold in facts ``m``, in index order."""
        hits = m & self._keymask
        if not hits and not self._unkeyed:
            return []
        cands = list(self._unkeyed)
        for f in _bits(hits):
            cands.extend(self._keyed[f])
        world = self.world
        out = [i for i in cands if (m & world[i].pos) == world[i].pos and not (m & world[i].neg)]
        out.sort()
        return out

    # -- state predicates --------------------------------------------------------------

    def applicable(self, m: int) -> list[int]:
        """Applicable decisions in a state with facts ``m``, in index order (WAIT included)."""
        return [i for i, pos, neg in self._decision_masks if (m & pos) == pos and not (m & neg)]

    def is_goal(self, m: int) -> bool:
        return self.task.goal_reachable and self.goal.holds(m)

    def is_dead_end(self, m: int) -> bool:
        return any(c.holds(m) for c in self.deadends)

    def reward(self, m: int, duration: float, success: bool, dead_end: bool) -> float:
        """:func:`reference.step_reward` on a bitset."""
        o = self.task.options
        r = -o.step_cost - o.time_cost * duration
        for value, conjs in self.reward_terms:
            if any(c.holds(m) for c in conjs):
                r += value
        if success:
            r += o.goal_reward
        if dead_end:
            r -= o.dead_end_cost
        return r

    # -- distributions -----------------------------------------------------------------

    def chain(self, m: int, timers: Timers) -> list[tuple[float, int, Timers]]:
        """The distribution of :func:`reference.chain` from facts ``m`` and ``timers``."""
        if not self.firing(m):
            return [(1.0, m, timers)]  # the common case: nothing fires, nothing to remember
        key = (m, timers)
        hit = self._chain_cache.get(key)
        if hit is None:
            hit = self._chain(m, timers)
            self._chain_cache[key] = hit
        return hit

    def _chain(self, m0: int, timers0: Timers) -> list[tuple[float, int, Timers]]:
        limit = self.task.options.max_chaining
        done: dict[tuple[int, Timers], float] = {}
        frontier: dict[tuple[int, Timers], float] = {(m0, timers0): 1.0}
        rounds = 0  # every branch in the frontier has changed the state this many times
        while frontier:
            nxt: dict[tuple[int, Timers], float] = {}
            for (m, timers), p in frontier.items():
                firing = self.firing(m)
                if not firing:
                    done[(m, timers)] = done.get((m, timers), 0.0) + p
                    continue
                if rounds > limit:
                    raise ChainingError([self.world_names[i] for i in firing], limit)
                choices = [self.world[i].outcomes for i in firing]
                for joint in product(*choices):
                    q = p
                    for pj, _ in joint:
                        q *= pj
                    for r, m2, t2 in self._apply(m, timers, [e for _, e in joint]):
                        target = done if (m2 == m and t2 == timers) else nxt
                        target[(m2, t2)] = target.get((m2, t2), 0.0) + q * r
            frontier = nxt
            rounds += 1
        return [(p, m, t) for (m, t), p in done.items()]

    def after_decision(
        self, m: int, timers: Timers, decision: int
    ) -> tuple[float, list[tuple[float, int, Timers]]]:
        """The decision's own effect (before chaining): its duration and outcome states."""
        if self.wait[decision]:
            t = dict(timers)
            m, duration = self._wait(m, t)
            return duration, [(1.0, m, tuple(sorted(t.items())))]
        outs = []
        for p, e in self.decisions[decision].outcomes:
            outs.extend((p * q, m2, t2) for q, m2, t2 in self._apply(m, timers, [e]))
        return 0.0, outs

    def _wait(self, m: int, timers: dict[int, float]) -> tuple[int, float]:
        """:func:`reference.wait` on a bitset."""
        if not timers:
            return m, IDLE_WAIT
        w = min(timers.values())
        for f in sorted(timers):
            left = timers[f] - w
            if left <= EPS:
                del timers[f]
                m |= 1 << self.terminates[f]
            else:
                timers[f] = left
        return m, w

    def transitions(
        self, m: int, timers: Timers, decision: int
    ) -> tuple[float, list[tuple[float, int, Timers]]]:
        """The decision's duration and the merged distribution of resulting (facts, timers)."""
        duration, outs = self.after_decision(m, timers, decision)
        return duration, self._chained(outs)

    def _chained(self, outs: list[tuple[float, int, Timers]]) -> list[tuple[float, int, Timers]]:
        """Chain each of the weighted states ``outs`` and merge equal results."""
        merged: dict[tuple[int, Timers], float] = {}
        for p, m1, t1 in outs:
            for q, m2, t2 in self.chain(m1, t1):
                merged[(m2, t2)] = merged.get((m2, t2), 0.0) + p * q
        return [(p, m2, t2) for (m2, t2), p in merged.items()]

    def initial(self) -> list[tuple[float, int, Timers]]:
        """The distribution of :func:`reference.reset` (random start timers enumerated)."""
        m0 = to_mask(self.task.init)
        starts = [(1.0, m0, tuple(sorted(self.task.init_timers)))]
        for f, d in self.task.init_random:
            starts = [
                (p * q, m, tuple(sorted({**dict(t), f: x}.items())))
                for p, m, t in starts
                for q, x in joint_lengths([d])
            ]
        return self._chained(starts)


# One compiled model per live task object, so that repeated calls do not recompile. Tasks
# are not hashable (they hold dicts), so the cache is keyed by id() and checks identity
# through a weak reference; entries of collected tasks are dropped when a new one is added.
_MODELS: dict[int, tuple[weakref.ref[GroundTask], OutcomeModel]] = {}


def model_for(task: GroundTask) -> OutcomeModel:
    hit = _MODELS.get(id(task))
    if hit is not None and hit[0]() is task:
        return hit[1]
    for key in [k for k, (ref, _) in _MODELS.items() if ref() is None]:
        del _MODELS[key]
    model = OutcomeModel(task)
    _MODELS[id(task)] = (weakref.ref(task), model)
    return model


def successors(task: GroundTask, state: State, decision: int) -> list[tuple[float, Step]]:
    """Every Step :func:`reference.step` can return for ``decision`` in ``state``, with its
    probability (positive, summing to 1). The caller makes sure the decision is applicable,
    as for ``reference.step``. Raises :class:`ChainingError` when chaining can fail to reach
    a fixpoint with positive probability."""
    model = model_for(task)
    m0 = to_mask(state.facts)
    duration, dist = model.transitions(m0, tuple(sorted(state.timers)), decision)
    steps = state.steps + 1
    out: list[tuple[float, Step]] = []
    for p, m, timers in dist:
        facts = from_mask(m)
        success = model.is_goal(m)
        dead_end = not success and model.is_dead_end(m)
        truncated = not (success or dead_end) and steps >= task.options.horizon
        new = State(facts, timers, state.time + duration, steps, decision)
        step = Step(
            state=new,
            reward=model.reward(m, duration, success, dead_end),
            duration=duration,
            success=success,
            dead_end=dead_end,
            truncated=truncated,
            added=tuple(sorted(facts - state.facts)),
            removed=tuple(sorted(state.facts - facts)),
        )
        out.append((p, step))
    return out


def initial_distribution(task: GroundTask) -> list[tuple[float, State]]:
    """Every State :func:`reference.reset` can return, with its probability."""
    return [(p, State(from_mask(m), t)) for p, m, t in model_for(task).initial()]
