"""The exact solver: enumerate the reachable state space, then solve the MDP.

:func:`solve` expands every state reachable from the start distribution with the exact
successor distributions of :mod:`relplan.sim.outcomes`, keyed by facts and timers (time,
step count and last decision are not part of the MDP state). Success and dead-end states
are terminal; so is a state in which no decision is applicable (possible only with WAIT
off): nothing can be done there, it is worth 0 and never succeeds.

The figures (see ``docs/solver.md`` for the definitions and the algorithms):

    min_decisions          fewest decisions to the goal if every outcome goes your way
    success_probability    the highest probability of reaching the goal
    expected_decisions     expected decisions to the goal, given success, under the best
                           policy among those reaching that probability (stochastic
                           shortest path on the max-probability sub-MDP)
    expected_return        optimal expected discounted return (value iteration)

By default the horizon is ignored (episodes last until they end). ``include_horizon=True``
solves the finite-horizon problem instead: values then depend on the decisions left, and
:meth:`Solution.value` reads them from the reference state's ``steps``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from relplan.errors import RelplanError
from relplan.ground.task import GroundTask
from relplan.sim import reference as R
from relplan.sim.batch import BatchState
from relplan.sim.outcomes import OutcomeModel, Timers, from_mask, to_mask

DEFAULT_MAX_STATES = 500_000
DEFAULT_TOLERANCE = 1e-10
DEFAULT_MAX_ITERATIONS = 100_000
TIMER_DIGITS = 9  # timers are compared after rounding to this many decimals (reference EPS)
# Two action values closer than this (relative to their scale) count as tied.
TIE = 1e-9


class SolverError(RelplanError):
    """The task cannot be solved as asked; ``hint`` says what to change."""

    show_hint = True


class StateSpaceTooLarge(SolverError):
    def __init__(self, limit: int, expanded: int):
        super().__init__(
            f"the reachable state space has more than {limit:,} states "
            f"({expanded:,} of them expanded when the limit was hit)",
            "raise --max-states (memory grows by a few kB per state), or solve a smaller problem",
        )
        self.limit = limit
        self.expanded = expanded


def state_key(mask: int, timers: Timers) -> tuple[int, Timers]:
    """The lookup key of a state: its fact bitset and its timers rounded to TIMER_DIGITS."""
    if not timers:
        return mask, ()
    return mask, tuple((f, round(t, TIMER_DIGITS)) for f, t in timers)


# -- the enumerated MDP --------------------------------------------------------------------


@dataclass
class StateSpace:
    """The reachable MDP in flat arrays. State-action pairs ("sa") of a state are contiguous
    (``sa_ptr[s]:sa_ptr[s+1]``), and so are the transitions of a pair (``tr_ptr``)."""

    masks: list[int]
    timers: list[Timers]
    index: dict[tuple[int, Timers], int]
    success: np.ndarray  # (N,) bool
    dead_end: np.ndarray  # (N,) bool
    terminal: np.ndarray  # (N,) bool: success, dead end, or no decision applicable
    sa_ptr: np.ndarray  # (N+1,)
    sa_state: np.ndarray  # (K,)
    sa_decision: np.ndarray  # (K,)
    tr_ptr: np.ndarray  # (K+1,)
    tr_next: np.ndarray  # (T,)
    tr_prob: np.ndarray  # (T,)
    tr_reward: np.ndarray  # (T,)
    initial: list[tuple[float, int]]
    sa_duration: np.ndarray | None = None  # (K,) the time each pair's decision takes

    @property
    def n_states(self) -> int:
        return len(self.masks)

    @property
    def n_pairs(self) -> int:
        return len(self.sa_state)

    def sa_sum(self, per_transition: np.ndarray) -> np.ndarray:
        """(K,) sums of a per-transition array over each state-action pair."""
        if self.n_pairs == 0:
            return np.zeros(0)
        return np.add.reduceat(per_transition, self.tr_ptr[:-1])

    def state_reduce(self, per_pair: np.ndarray, fn: np.ufunc, empty: float) -> np.ndarray:
        """(N,) ``fn``-reduction (np.maximum / np.minimum) of a per-pair array per state;
        states without pairs (terminal) get ``empty``."""
        out = np.full(self.n_states, empty, dtype=np.float64)
        has = self.sa_ptr[1:] > self.sa_ptr[:-1]
        if has.any():
            out[has] = fn.reduceat(per_pair, self.sa_ptr[:-1][has])
        return out

    def sa_all(self, per_transition: np.ndarray) -> np.ndarray:
        if self.n_pairs == 0:
            return np.zeros(0, dtype=bool)
        return np.logical_and.reduceat(per_transition, self.tr_ptr[:-1])

    def sa_any(self, per_transition: np.ndarray) -> np.ndarray:
        if self.n_pairs == 0:
            return np.zeros(0, dtype=bool)
        return np.logical_or.reduceat(per_transition, self.tr_ptr[:-1])

    def state_any(self, per_pair: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_states, dtype=bool)
        out[self.sa_state[per_pair]] = True
        return out


def enumerate_states(model: OutcomeModel, max_states: int) -> StateSpace:
    """Breadth-first expansion of every state reachable from the start distribution."""
    masks: list[int] = []
    timers_of: list[Timers] = []
    index: dict[tuple[int, Timers], int] = {}
    success: list[bool] = []
    dead: list[bool] = []

    def intern(m: int, t: Timers) -> int:
        key = state_key(m, t)
        i = index.get(key)
        if i is None:
            i = len(masks)
            if i >= max_states:
                raise StateSpaceTooLarge(max_states, expanded)
            index[key] = i
            masks.append(m)
            timers_of.append(t)
            g = model.is_goal(m)
            success.append(g)
            dead.append(not g and model.is_dead_end(m))
        return i

    expanded = 0
    initial = [(p, intern(m, t)) for p, m, t in model.initial()]
    sa_ptr = [0]
    sa_state: list[int] = []
    sa_decision: list[int] = []
    sa_duration: list[float] = []
    tr_ptr = [0]
    tr_next: list[int] = []
    tr_prob: list[float] = []
    tr_reward: list[float] = []
    terminal: list[bool] = []
    s = 0
    while s < len(masks):
        m, t = masks[s], timers_of[s]
        decisions = [] if (success[s] or dead[s]) else model.applicable(m)
        terminal.append(not decisions)
        for d in decisions:
            duration, dist = model.transitions(m, t, d)
            for p, m2, t2 in dist:
                j = intern(m2, t2)
                tr_next.append(j)
                tr_prob.append(p)
                tr_reward.append(model.reward(m2, duration, success[j], dead[j]))
            sa_state.append(s)
            sa_decision.append(d)
            sa_duration.append(duration)
            tr_ptr.append(len(tr_next))
        sa_ptr.append(len(sa_state))
        s += 1
        expanded = s
    return StateSpace(
        masks=masks,
        timers=timers_of,
        index=index,
        success=np.array(success, dtype=bool),
        dead_end=np.array(dead, dtype=bool),
        terminal=np.array(terminal, dtype=bool),
        sa_ptr=np.array(sa_ptr, dtype=np.int64),
        sa_state=np.array(sa_state, dtype=np.int64),
        sa_decision=np.array(sa_decision, dtype=np.int64),
        tr_ptr=np.array(tr_ptr, dtype=np.int64),
        tr_next=np.array(tr_next, dtype=np.int64),
        tr_prob=np.array(tr_prob, dtype=np.float64),
        tr_reward=np.array(tr_reward, dtype=np.float64),
        initial=initial,
        sa_duration=np.array(sa_duration, dtype=np.float64),
    )


# -- graph analyses ------------------------------------------------------------------------


def min_decisions_to(space: StateSpace, target: np.ndarray) -> np.ndarray:
    """(N,) fewest decisions from each state to a ``target`` state if every outcome goes
    your way (``inf`` where no path exists): Bellman-Ford on the transition graph."""
    dist = np.where(target, 0.0, np.inf)
    if space.n_pairs == 0:
        return dist
    while True:
        via = np.minimum.reduceat(dist[space.tr_next], space.tr_ptr[:-1])
        new = np.minimum(dist, 1.0 + space.state_reduce(via, np.minimum, np.inf))
        if np.array_equal(new, dist):
            return dist
        dist = new


def almost_sure(
    space: StateSpace,
    target: np.ndarray,
    allowed: np.ndarray | None = None,
    support: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The states from which some policy reaches ``target`` with probability 1 using only
    ``allowed`` pairs (all by default), and the pairs that keep that possible (every
    successor in ``support``, the transitions that can happen, stays in the set): the
    standard Prob1E greatest fixpoint (Baier & Katoen, Principles of Model Checking, 10.6)."""
    if allowed is None:
        allowed = np.ones(space.n_pairs, dtype=bool)
    if support is None:
        support = np.ones(len(space.tr_next), dtype=bool)
    region = np.ones(space.n_states, dtype=bool)
    while True:
        keep = allowed & space.sa_all(region[space.tr_next] | ~support)
        reach = target.copy()
        while True:
            hit = keep & space.sa_any(reach[space.tr_next] & support)
            new = reach | (region & space.state_any(hit))
            if np.array_equal(new, reach):
                break
            reach = new
        if np.array_equal(reach, region):
            return region, keep & region[space.sa_state]
        region = reach


# -- the solution --------------------------------------------------------------------------


@dataclass
class Convergence:
    """How an iterative figure was computed: the iterations run, the last change, whether it
    fell below the tolerance, and whether the iterates were then replaced by the exact value
    of their greedy policy (a linear solve that passed the Bellman check)."""

    iterations: int
    residual: float
    converged: bool
    exact: bool = False

    def to_json(self) -> dict[str, Any]:
        return {
            "iterations": self.iterations,
            "residual": self.residual,
            "converged": self.converged,
            "exact": self.exact,
        }


@dataclass(frozen=True)
class TrajectoryStep:
    decision: int
    name: str
    reward: float
    duration: float
    added: tuple[str, ...]
    removed: tuple[str, ...]
    success: bool
    dead_end: bool
    truncated: bool


@dataclass
class Trajectory:
    steps: list[TrajectoryStep]
    discounted_return: float

    @property
    def success(self) -> bool:
        return bool(self.steps) and self.steps[-1].success

    def to_json(self) -> dict[str, Any]:
        return {
            "decisions": [s.name for s in self.steps],
            "return": self.discounted_return,
            "success": self.success,
            "dead_end": bool(self.steps) and self.steps[-1].dead_end,
            "steps": [
                {
                    "decision": s.name,
                    "reward": s.reward,
                    "duration": s.duration,
                    "added": list(s.added),
                    "removed": list(s.removed),
                }
                for s in self.steps
            ],
        }


@dataclass
class Solution:
    """The solved MDP. Lookups take reference :class:`~relplan.sim.reference.State` objects
    (or batch rows) and key them by facts and timers."""

    task: GroundTask
    space: StateSpace
    include_horizon: bool
    tolerance: float
    min_decisions: int | None
    success_probability: float
    expected_decisions: float | None
    expected_return: float
    # Per-state results; in horizon mode ``values`` is (H+1, N): row t = t decisions left.
    values: np.ndarray
    q: np.ndarray | None  # (K,) Q*(s, a) in infinite-horizon mode
    prob: np.ndarray  # (N,) max success probability (within the horizon in horizon mode)
    decisions_to_goal: np.ndarray  # (N,) expected decisions given success (NaN where P = 0)
    distance: np.ndarray  # (N,) fewest decisions to the goal (inf if unreachable)
    tiebreak: np.ndarray  # (K,) secondary key among tied Q values: lower is better
    convergence: dict[str, Convergence] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    # The return-optimal policy's own figures (infinite horizon; None where it may not end):
    # with other rewards than a step cost it need not be the max-probability policy.
    policy_success_probability: float | None = None
    policy_expected_decisions: float | None = None
    policy_expected_time: float | None = None  # the time to the end of the episode

    # -- lookups -----------------------------------------------------------------------

    @property
    def reachable_states(self) -> int:
        return self.space.n_states

    @property
    def horizon(self) -> int:
        return self.task.options.horizon

    def state_id(self, state: R.State) -> int:
        """The index of a reference state; ``KeyError`` if it is not reachable."""
        key = state_key(to_mask(state.facts), tuple(sorted(state.timers)))
        try:
            return self.space.index[key]
        except KeyError:
            raise KeyError(
                "state not in the solved state space (not reachable from the start): "
                + " ".join(R.describe(self.task, state))
            ) from None

    def state_ids(self, bs: BatchState) -> np.ndarray:
        """(B,) state indices of a batch's rows (``KeyError`` for an unreachable row)."""
        packed = np.packbits(bs.facts, axis=1, bitorder="little")
        out = np.empty(len(bs), dtype=np.int64)
        for b in range(len(bs)):
            mask = int.from_bytes(packed[b].tobytes(), "little")
            running = np.flatnonzero(bs.timers[b] > 0)
            timers = tuple((int(f), float(bs.timers[b, f])) for f in running)
            key = state_key(mask, timers)
            if key not in self.space.index:
                raise KeyError(f"batch row {b} is not in the solved state space")
            out[b] = self.space.index[key]
        return out

    def _left(self, steps: int) -> int:
        return max(self.horizon - steps, 0)

    def value(self, state: R.State) -> float:
        """V*(s): the optimal expected discounted return from ``state`` on (0 if terminal)."""
        s = self.state_id(state)
        if self.include_horizon:
            return float(self.values[self._left(state.steps), s])
        return float(self.values[s])

    def _pair_q(self, s: int, left: int | None) -> tuple[np.ndarray, np.ndarray]:
        sp_ = self.space
        lo, hi = sp_.sa_ptr[s], sp_.sa_ptr[s + 1]
        decisions = sp_.sa_decision[lo:hi]
        if not self.include_horizon:
            assert self.q is not None
            return decisions, self.q[lo:hi]
        if left is None or left <= 0:
            return decisions, np.zeros(0)
        gamma = self.task.options.discount
        qs = np.empty(hi - lo)
        for k in range(lo, hi):
            a, b = sp_.tr_ptr[k], sp_.tr_ptr[k + 1]
            nxt = sp_.tr_next[a:b]
            qs[k - lo] = np.dot(
                sp_.tr_prob[a:b], sp_.tr_reward[a:b] + gamma * self.values[left - 1, nxt]
            )
        return decisions, qs

    def q_values(self, state: R.State) -> dict[int, float]:
        """Q*(s, a) for every decision applicable in ``state`` (empty if terminal, or when
        no decisions are left within the horizon)."""
        s = self.state_id(state)
        left = self._left(state.steps) if self.include_horizon else None
        decisions, qs = self._pair_q(s, left)
        if len(qs) == 0:
            return {}
        return {int(d): float(q) for d, q in zip(decisions, qs, strict=True)}

    def state_values(self, bs: BatchState) -> np.ndarray:
        """(B,) V* of a batch's rows; rows that are done are worth 0."""
        out = np.zeros(len(bs))
        live = np.flatnonzero(~bs.done)
        if len(live) == 0:
            return out
        ids = self.state_ids(bs.take(live))
        if self.include_horizon:
            left = np.maximum(self.horizon - bs.steps[live], 0)
            out[live] = self.values[left, ids]
        else:
            out[live] = self.values[ids]
        return out

    def action_values(self, bs: BatchState) -> np.ndarray:
        """(B, D) Q* of a batch's rows; NaN where a decision is not applicable or the row is
        done."""
        out = np.full((len(bs), self.task.n_decisions), np.nan)
        live = np.flatnonzero(~bs.done)
        if len(live) == 0:
            return out
        ids = self.state_ids(bs.take(live))
        for b, s in zip(live, ids, strict=True):
            left = self._left(int(bs.steps[b])) if self.include_horizon else None
            decisions, qs = self._pair_q(int(s), left)
            if len(qs):
                out[b, decisions] = qs
        return out

    # -- the optimal policy ------------------------------------------------------------

    def best_decision(self, state: R.State) -> int | None:
        """An optimal decision in ``state`` (None if terminal): the highest Q*, ties broken
        towards ending the episode sooner, then by decision index."""
        s = self.state_id(state)
        left = self._left(state.steps) if self.include_horizon else None
        decisions, qs = self._pair_q(s, left)
        if len(qs) == 0:
            return None
        lo = self.space.sa_ptr[s]
        best = np.max(qs)
        tied = np.flatnonzero(qs >= best - TIE * max(1.0, abs(best)))
        k = min(tied, key=lambda i: (self.tiebreak[lo + i], int(decisions[i])))
        return int(decisions[k])

    @property
    def unbounded_below(self) -> bool:
        """Whether every policy's expected return from the start is -inf (discount 1, the
        horizon ignored, and no policy ends the episode with certainty): then no decision
        is better than another, and there is no optimal first decision to name."""
        return math.isinf(self.expected_return) and self.expected_return < 0

    def first_decision(self) -> int | None:
        """An optimal first decision from the most likely start state."""
        start = self.start_state()
        return self.best_decision(start)

    def start_state(self) -> R.State:
        _, s = max(self.space.initial, key=lambda x: x[0])
        return R.State(from_mask(self.space.masks[s]), self.space.timers[s])

    def sample_trajectory(self, rng: np.random.Generator) -> Trajectory:
        """One episode of the optimal policy, simulated by the reference interpreter (so it
        ends at the goal, a dead end or the horizon)."""
        task = self.task
        draws = R.RngDraws(rng)
        state = R.reset(task, draws)
        steps: list[TrajectoryStep] = []
        ret, disc = 0.0, 1.0
        while True:
            d = self.best_decision(state)
            if d is None:
                break
            st = R.step(task, state, d, draws)
            ret += disc * st.reward
            disc *= task.options.discount
            steps.append(
                TrajectoryStep(
                    decision=d,
                    name=task.decisions[d].name,
                    reward=st.reward,
                    duration=st.duration,
                    added=tuple(task.facts[f] for f in st.added),
                    removed=tuple(task.facts[f] for f in st.removed),
                    success=st.success,
                    dead_end=st.dead_end,
                    truncated=st.truncated,
                )
            )
            state = st.state
            if st.done:
                break
        return Trajectory(steps, ret)

    def to_json(self) -> dict[str, Any]:
        first = None if self.unbounded_below else self.first_decision()
        return {
            "task": self.task.name,
            "reachable_states": self.reachable_states,
            "state_action_pairs": self.space.n_pairs,
            "transitions": len(self.space.tr_next),
            "min_decisions": self.min_decisions,
            "success_probability": self.success_probability,
            "expected_decisions": self.expected_decisions,
            # -inf (no policy ends the episode with certainty, discount 1) is not JSON: null
            "expected_return": _json_number(self.expected_return),
            "discount": self.task.options.discount,
            "horizon": self.horizon if self.include_horizon else None,
            "first_decision": None if first is None else self.task.decisions[first].name,
            "policy": {
                "success_probability": self.policy_success_probability,
                "expected_decisions": self.policy_expected_decisions,
                "expected_time": self.policy_expected_time,
            },
            "convergence": {k: v.to_json() for k, v in self.convergence.items()},
            "notes": list(self.notes),
            "seconds": self.seconds,
        }


def _json_number(x: float) -> float | None:
    return x if math.isfinite(x) else None


# -- solving -------------------------------------------------------------------------------


def _initial_mean(space: StateSpace, per_state: np.ndarray) -> float:
    return float(sum(p * per_state[s] for p, s in space.initial))


def _reach_probability(
    space: StateSpace, tol: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray, Convergence]:
    """Max probability of reaching the goal, per state and per pair. The 0 and 1 states come
    from graph analyses (exact); value iteration from below fills in the rest."""
    goal = space.success
    can = np.isfinite(min_decisions_to(space, goal))
    sure, _ = almost_sure(space, goal)
    prob = np.where(sure, 1.0, 0.0)
    free = can & ~sure & ~space.terminal
    it, res = 0, 0.0
    if free.any():
        while it < max_iter:
            it += 1
            qp = space.sa_sum(space.tr_prob * prob[space.tr_next])
            new = np.where(free, space.state_reduce(qp, np.maximum, 0.0), prob)
            res = float(np.max(np.abs(new - prob)))
            prob = new
            if res < tol:
                break
    qp = space.sa_sum(space.tr_prob * prob[space.tr_next])
    # without undecided states the graph analyses alone gave every probability exactly
    return prob, qp, Convergence(it, res, res < tol, exact=not free.any())


def _ssp_decisions(
    space: StateSpace, allowed: np.ndarray, probs: np.ndarray, target: np.ndarray, max_iter: int
) -> tuple[np.ndarray, np.ndarray, Convergence]:
    """Fewest expected decisions to ``target`` using only ``allowed`` pairs, whose transition
    probabilities are ``probs``. States that cannot reach the target with certainty get
    ``inf``; on the others value iteration from 0 with unit costs rises to the optimum over
    proper policies (improper ones cost infinitely much, so they never win)."""
    region, keep = almost_sure(space, target, allowed, probs > 0)
    live = region & ~target
    cost = np.zeros(space.n_states)
    it, res, stop = 0, 0.0, 1e-9
    qe = np.full(space.n_pairs, np.inf)
    polished = False
    if live.any():
        while it < max_iter:
            it += 1
            qe = np.where(keep, 1.0 + space.sa_sum(probs * cost[space.tr_next]), np.inf)
            new = np.where(live, space.state_reduce(qe, np.minimum, np.inf), 0.0)
            res = float(np.max(np.abs(new[live] - cost[live])))
            cost = new
            if res < stop * max(1.0, float(np.max(cost[live]))):
                break
        qe = np.where(keep, 1.0 + space.sa_sum(probs * cost[space.tr_next]), np.inf)
        cost, qe, polished = _polish_ssp(space, keep, probs, live, cost, qe)
    cost[~region] = np.inf
    scale = max(1.0, float(np.max(cost, where=live, initial=0.0)))
    return cost, qe, Convergence(it, res, res < stop * scale, polished)


def _polish_ssp(
    space: StateSpace,
    keep: np.ndarray,
    probs: np.ndarray,
    live: np.ndarray,
    cost: np.ndarray,
    qe: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The exact expected decisions of the greedy (argmin) policy, when they pass the
    Bellman check; otherwise the iterates (and False)."""
    pairs = _greedy_pairs(space, -qe, np.zeros(space.n_pairs))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            exact = _evaluate_policy(space, pairs, live, 1.0, probs, np.ones(len(probs)))
        except (RuntimeError, ValueError):
            return cost, qe, False
    if not np.all(np.isfinite(exact[live])):
        return cost, qe, False
    q2 = np.where(keep, 1.0 + space.sa_sum(probs * exact[space.tr_next]), np.inf)
    check = np.where(live, space.state_reduce(q2, np.minimum, np.inf), 0.0)
    scale = max(1.0, float(np.max(exact[live])))
    if np.max(np.abs(check[live] - exact[live])) > 1e-8 * scale:
        return cost, qe, False
    return exact, q2, True


def _evaluate_policy(
    space: StateSpace,
    pairs: np.ndarray,
    unknown: np.ndarray,
    gamma: float,
    probs: np.ndarray | None = None,
    rewards: np.ndarray | None = None,
) -> np.ndarray:
    """V of the deterministic policy taking pair ``pairs[s]`` in each ``unknown`` state (all
    other states are worth 0): a sparse linear solve. ``probs`` and ``rewards`` (per
    transition) default to the task's."""
    probs = space.tr_prob if probs is None else probs
    rewards = space.tr_reward if rewards is None else rewards
    ids = np.flatnonzero(unknown)
    value = np.zeros(space.n_states)
    if len(ids) == 0:
        return value
    pos = np.full(space.n_states, -1)
    pos[ids] = np.arange(len(ids))
    chosen = pairs[ids]
    lengths = space.tr_ptr[chosen + 1] - space.tr_ptr[chosen]
    row = np.repeat(np.arange(len(ids)), lengths)
    first = np.repeat(space.tr_ptr[chosen] - np.cumsum(lengths) + lengths, lengths)
    tr = first + np.arange(int(lengths.sum()))
    rhs = np.bincount(row, weights=probs[tr] * rewards[tr], minlength=len(ids))
    col = pos[space.tr_next[tr]]
    inside = col >= 0
    n = len(ids)
    step = sp.csr_matrix((gamma * probs[tr][inside], (row[inside], col[inside])), shape=(n, n))
    value[ids] = spla.spsolve((sp.identity(n, format="csr") - step).tocsc(), rhs)
    return value


def _return_values(
    space: StateSpace, gamma: float, tol: float, max_iter: int, notes: list[str]
) -> tuple[np.ndarray, np.ndarray, Convergence]:
    """V* and Q* (infinite horizon). With discount < 1 plain value iteration (a contraction).
    With discount 1 the criterion is total reward over *proper* policies (those that end the
    episode with probability 1): states with none are worth -inf, pairs that may leave the
    proper region too, and value iteration starts from the value of a proper policy (a lower
    bound), so it rises to the best proper value instead of a zero-reward loop's."""
    n = space.n_states
    if gamma < 1.0:
        value = np.zeros(n)
        allowed = np.ones(space.n_pairs, dtype=bool)
        region = np.ones(n, dtype=bool)
        stop = tol * (1.0 - gamma) / max(gamma, 1e-12)
    else:
        region, allowed = almost_sure(space, space.terminal)
        if not region.all():
            notes.append(
                f"{int((~region).sum())} states have no policy that ends the episode with "
                "certainty; with discount 1 and no horizon their value is -inf "
                "(solve with the horizon, or a discount < 1, for finite values)"
            )
        # A lower bound to start from: the policy that ends the episode soonest is proper.
        _, qe, _ = _ssp_decisions(space, allowed, space.tr_prob, space.terminal, max_iter)
        pairs = _greedy_pairs(space, -qe, np.zeros(space.n_pairs))
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            value = _evaluate_policy(space, pairs, region & ~space.terminal, 1.0)
        if not np.all(np.isfinite(value[region])):
            value = np.zeros(n)
            notes.append("value iteration started from 0 (no proper start policy was found)")
        value[~region] = -np.inf
        stop = tol
    it, res = 0, math.inf
    q = np.zeros(space.n_pairs)
    safe = np.where(np.isfinite(value), value, 0.0)
    while it < max_iter:
        it += 1
        q = space.sa_sum(space.tr_prob * (space.tr_reward + gamma * safe[space.tr_next]))
        q = np.where(allowed, q, -np.inf)
        new = np.where(space.terminal, 0.0, space.state_reduce(q, np.maximum, 0.0))
        new[~region] = -np.inf
        both = np.isfinite(new) & np.isfinite(value)
        res = float(np.max(np.abs(new[both] - value[both]), initial=0.0))
        value = new
        safe = np.where(np.isfinite(value), value, 0.0)
        if res < stop:
            break
    converged = res < stop
    if not converged:
        notes.append(
            f"value iteration stopped after {it} iterations without converging "
            f"(last change {res:.3g}); the return figures are approximate"
            + (
                " — with discount 1 a loop with positive reward makes them unbounded"
                if gamma >= 1
                else ""
            )
        )
    q = space.sa_sum(space.tr_prob * (space.tr_reward + gamma * safe[space.tr_next]))
    q = np.where(allowed, q, -np.inf)
    return value, q, Convergence(it, res, converged)


def _greedy_pairs(space: StateSpace, q: np.ndarray, tiebreak: np.ndarray) -> np.ndarray:
    """(N,) the pair each non-terminal state's greedy policy takes (-1 for terminal states):
    the highest Q, ties (within TIE) broken by the lower ``tiebreak``, then the lower index."""
    pairs = np.full(space.n_states, -1)
    if space.n_pairs == 0:
        return pairs
    best = space.state_reduce(q, np.maximum, -np.inf)[space.sa_state]
    with np.errstate(invalid="ignore"):
        tied = q >= best - TIE * np.maximum(1.0, np.abs(best))
    tied |= ~np.isfinite(best)  # no finite value: choose by the tie-break alone
    idx = np.arange(space.n_pairs)
    order = np.lexsort((idx, tiebreak, ~tied, space.sa_state))
    first = np.ones(len(order), dtype=bool)
    first[1:] = space.sa_state[order[1:]] != space.sa_state[order[:-1]]
    pairs[space.sa_state[order[first]]] = order[first]
    return pairs


def _polish(
    space: StateSpace,
    gamma: float,
    value: np.ndarray,
    q: np.ndarray,
    tiebreak: np.ndarray,
    tol: float,
    conv: Convergence,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Replace the value-iteration values by the exact value of the greedy policy (a sparse
    linear solve) when that policy is proper and its value passes the Bellman check: the
    figures then carry no iteration error. Otherwise keep the iterates."""
    if not conv.converged:
        return value, q, False
    region = np.isfinite(value)
    pairs = _greedy_pairs(space, q, tiebreak)
    pairs[~region] = -1
    if gamma >= 1.0 and np.any(np.isinf(tiebreak[pairs[region & ~space.terminal]])):
        return value, q, False  # the greedy policy may loop forever: no unique linear solution
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            exact = _evaluate_policy(space, pairs, region & ~space.terminal, gamma)
        except (RuntimeError, ValueError):
            return value, q, False
    exact[~region] = -np.inf
    if not np.all(np.isfinite(exact[region])):
        return value, q, False
    safe = np.where(region, exact, 0.0)
    q2 = space.sa_sum(space.tr_prob * (space.tr_reward + gamma * safe[space.tr_next]))
    q2 = np.where(np.isfinite(q), q2, -np.inf)
    check = np.where(space.terminal, 0.0, space.state_reduce(q2, np.maximum, 0.0))
    scale = max(1.0, float(np.max(np.abs(exact[region]), initial=0.0)))
    if np.max(np.abs(check[region] - exact[region]), initial=0.0) > 10 * tol * scale:
        return value, q, False
    return exact, q2, True


def _conditioned_probs(
    space: StateSpace, prob: np.ndarray, qp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The max-probability sub-MDP conditioned on success (Doob's h-transform): the pairs that
    keep the max probability, and their transitions re-weighted by P(s') / P(s)."""
    p_state = prob[space.sa_state]
    keep = (p_state > 0) & (qp >= p_state - TIE * np.maximum(p_state, 1e-300) - 1e-12)
    denom = np.where(keep, qp, 1.0)
    per_tr_denom = np.repeat(denom, np.diff(space.tr_ptr))
    weights = space.tr_prob * prob[space.tr_next] / per_tr_denom
    return keep, weights


def _solve_infinite(
    space: StateSpace, task: GroundTask, tol: float, max_iter: int, sol: dict
) -> None:
    notes: list[str] = sol["notes"]
    prob, qp, conv_p = _reach_probability(space, tol, max_iter)
    keep, weights = _conditioned_probs(space, prob, qp)
    cost, _, conv_e = _ssp_decisions(space, keep, weights, space.success, max_iter)
    value, q, conv_v = _return_values(space, task.options.discount, tol, max_iter, notes)
    # Tie-break among optimal actions: fewest expected decisions to the end of the episode,
    # using only optimal actions; this keeps the greedy policy proper when rewards tie.
    best = value[space.sa_state]
    optimal = np.isfinite(q) & (q >= best - TIE * np.maximum(1.0, np.abs(best)))
    _, q_end, _ = _ssp_decisions(space, optimal, space.tr_prob, space.terminal, max_iter)
    value, q, conv_v.exact = _polish(space, task.options.discount, value, q, q_end, tol, conv_v)
    sol.update(
        values=value,
        q=q,
        prob=prob,
        decisions_to_goal=np.where(prob > 0, cost, np.nan),
        tiebreak=q_end,
        **_policy_figures(space, _greedy_pairs(space, q, q_end)),
        convergence={
            "success_probability": conv_p,
            "expected_decisions": conv_e,
            "expected_return": conv_v,
        },
    )


def _policy_figures(space: StateSpace, pairs: np.ndarray) -> dict[str, float | None]:
    """Success probability and expected decisions (to the end of the episode) of the
    deterministic policy ``pairs``, from the start distribution, by two linear solves over
    the states it reaches; None when it may never end an episode."""
    seen = np.zeros(space.n_states, dtype=bool)
    stack = [s for _, s in space.initial]
    while stack:
        s = stack.pop()
        if seen[s]:
            continue
        seen[s] = True
        k = pairs[s]
        if k >= 0:
            stack.extend(int(t) for t in space.tr_next[space.tr_ptr[k] : space.tr_ptr[k + 1]])
    unknown = seen & ~space.terminal
    none: dict[str, float | None] = {
        "policy_success_probability": None,
        "policy_expected_decisions": None,
        "policy_expected_time": None,
    }
    assert space.sa_duration is not None
    durations = np.repeat(space.sa_duration, np.diff(space.tr_ptr))
    reaches = np.where(space.success[space.tr_next], 1.0, 0.0)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            steps = _evaluate_policy(space, pairs, unknown, 1.0, None, np.ones(len(space.tr_next)))
            prob = _evaluate_policy(space, pairs, unknown, 1.0, None, reaches)
            elapsed = _evaluate_policy(space, pairs, unknown, 1.0, None, durations)
        except (RuntimeError, ValueError):
            return none
    if not all(np.all(np.isfinite(x[unknown])) for x in (steps, prob, elapsed)):
        return none
    prob = np.where(space.success, 1.0, prob)
    return {
        "policy_success_probability": min(_initial_mean(space, prob), 1.0),
        "policy_expected_decisions": _initial_mean(space, steps),
        "policy_expected_time": _initial_mean(space, elapsed),
    }


def _solve_horizon(space: StateSpace, task: GroundTask, sol: dict) -> None:
    """Backward induction over the decisions left, t = 1..H (t = 0: the episode is over)."""
    horizon = task.options.horizon
    gamma = task.options.discount
    n = space.n_states
    values = np.zeros((horizon + 1, n))
    prob = np.where(space.success, 1.0, 0.0)
    cost = np.zeros(n)  # expected decisions to the goal given success within t
    live = ~space.terminal
    rep = np.diff(space.tr_ptr)
    for t in range(1, horizon + 1):
        q = space.sa_sum(space.tr_prob * (space.tr_reward + gamma * values[t - 1, space.tr_next]))
        values[t] = np.where(live, space.state_reduce(q, np.maximum, 0.0), 0.0)
        qp = space.sa_sum(space.tr_prob * prob[space.tr_next])
        new_prob = np.where(live, space.state_reduce(qp, np.maximum, 0.0), prob)
        p_state = new_prob[space.sa_state]
        keep = (p_state > 0) & (qp >= p_state - TIE * np.maximum(p_state, 1e-300) - 1e-12)
        denom = np.repeat(np.where(keep, qp, 1.0), rep)
        w = space.tr_prob * prob[space.tr_next] / denom
        qe = np.where(keep, 1.0 + space.sa_sum(w * cost[space.tr_next]), np.inf)
        new_cost = np.where(live, space.state_reduce(qe, np.minimum, np.inf), 0.0)
        cost = np.where(np.isfinite(new_cost), new_cost, 0.0)
        cost[live & (new_prob <= 0)] = 0.0
        prob = new_prob
    dist = min_decisions_to(space, space.success)
    exp_dist = space.sa_sum(space.tr_prob * np.where(np.isfinite(dist), dist, 1e9)[space.tr_next])
    sol.update(
        values=values,
        q=None,
        prob=prob,
        decisions_to_goal=np.where(prob > 0, cost, np.nan),
        tiebreak=exp_dist,
        convergence={},
    )


def solve(
    task: GroundTask,
    max_states: int = DEFAULT_MAX_STATES,
    include_horizon: bool = False,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> Solution:
    """Enumerate the reachable state space of ``task`` and solve it exactly.

    Raises :class:`StateSpaceTooLarge` past ``max_states`` states and
    :class:`~relplan.sim.reference.ChainingError` when forward chaining can loop.
    """
    if max_states < 1:
        raise SolverError(
            f"max_states must be at least 1, got {max_states}", "pass --max-states 1000"
        )
    continuous = task.continuous_durations
    if continuous:
        raise SolverError(
            f"the exact solver cannot solve continuous durations ({', '.join(continuous)}): "
            "every draw leaves a different timer in the state, so the reachable states "
            "cannot be enumerated",
            "discretise them (e.g. `uniform(1.0 3.0)` as `discrete(1.0 2.0 3.0)`), or plan "
            "with a sampling planner: `relplan run FILE --planner mc` (or uct, thts)",
        )
    t0 = time.perf_counter()
    model = OutcomeModel(task)
    space = enumerate_states(model, max_states)
    sol: dict[str, Any] = {"notes": []}
    if include_horizon:
        _solve_horizon(space, task, sol)
    else:
        _solve_infinite(space, task, tolerance, max_iterations, sol)
    dist = min_decisions_to(space, space.success)
    start_dist = min((dist[s] for _, s in space.initial), default=math.inf)
    if include_horizon and start_dist > task.options.horizon:
        start_dist = math.inf
    values = sol["values"][-1] if include_horizon else sol["values"]
    prob = sol["prob"]
    p0 = _initial_mean(space, prob)
    if p0 > 0:
        e0 = (
            sum(p * prob[s] * sol["decisions_to_goal"][s] for p, s in space.initial if prob[s] > 0)
            / p0
        )
    else:
        e0 = None
    return Solution(
        task=task,
        space=space,
        include_horizon=include_horizon,
        tolerance=tolerance,
        min_decisions=None if not math.isfinite(start_dist) else int(start_dist),
        success_probability=min(p0, 1.0),
        expected_decisions=None if e0 is None else float(e0),
        expected_return=_initial_mean(space, values),
        distance=dist,
        seconds=time.perf_counter() - t0,
        **sol,
    )
