"""The domain-independent heuristics ``goal-count``, ``hmax``, ``hadd`` and ``hff`` as
:class:`~relplan.plan.heuristic.Heuristic` objects, and the conversion of a cost-to-go into
the future discounted return the protocol asks for.

The relaxation (:mod:`relplan.plan.relaxation`) estimates ``n``, the decisions to the goal
(WAITs counted), and, on a task whose time costs something and that has durations, ``T``,
the time to the goal (with the same estimator on the "time" metric). The value of a state
that is not done, ``left = horizon - steps`` decisions before the horizon, is
(:func:`value_of`)::

    n = max(h, 1)              # the goal is recognised after a decision, never before
    V = γ^(n-1) · goal - step_cost · S(n) - time_cost · T        if n <= left
    V = -step_cost · S(left)                                     if n > left (too late)
    V = -dead_end - step_cost · S(left)                          if h = inf (dead end)
    S(n) = 1 + γ + ... + γ^(n-1)

where ``goal``, ``step_cost``, ``time_cost``, ``dead_end`` and γ are the task's rewards and
discount; reward terms are left out. A proven dead end is worth the worst return an episode
can have without reward terms: it pays every decision to the horizon and the dead-end cost.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.determinise import determinise
from relplan.plan.heuristic import HeuristicError, HeuristicRequest
from relplan.plan.relaxation import (
    H_MAX,
    KIND_CODES,
    RelaxedTables,
    compile_relaxed,
    evaluate_in,
    new_scratch,
    njit,
    relaxed_values,
)
from relplan.sim.batch import BatchState

RELAXED_HEURISTICS = tuple(KIND_CODES)  # goal-count, hmax, hadd, hff


class ValueParams(NamedTuple):
    """The task's rewards, as :func:`value_of` needs them (numba-friendly)."""

    goal: float
    step_cost: float
    time_cost: float
    dead_end_cost: float
    gamma: float
    horizon: int


def value_params(task: GroundTask) -> ValueParams:
    o = task.options
    return ValueParams(
        float(o.goal_reward),
        float(o.step_cost),
        float(o.time_cost),
        float(o.dead_end_cost),
        float(o.discount),
        int(o.horizon),
    )


@njit(cache=True, nogil=True, _nrt=False)
def _geometric(gamma: float, n: float) -> float:  # pragma: no cover - compiled
    """1 + γ + ... + γ^(n-1)."""
    if gamma == 1.0:
        return n
    return (1.0 - gamma**n) / (1.0 - gamma)


@njit(cache=True, nogil=True, _nrt=False)
def value_of(vp: ValueParams, h: float, h_time: float, steps: int) -> float:  # pragma: no cover
    """The future discounted return of a state ``steps`` decisions into the episode whose
    cost-to-go is ``h`` decisions and ``h_time`` time units (see the module docstring)."""
    left = float(max(vp.horizon - steps, 0))
    if np.isinf(h):
        return -vp.dead_end_cost - vp.step_cost * _geometric(vp.gamma, left)
    n = max(h, 1.0)
    if n > left:
        return -vp.step_cost * _geometric(vp.gamma, left)
    return (
        vp.gamma ** (n - 1.0) * vp.goal
        - vp.step_cost * _geometric(vp.gamma, n)
        - vp.time_cost * h_time
    )


@njit(cache=True, nogil=True)
def _values(vp, h, h_time, steps, out) -> None:  # pragma: no cover - compiled
    for b in range(h.shape[0]):
        out[b] = value_of(vp, h[b], h_time[b], steps[b])


def values_of(vp: ValueParams, h: np.ndarray, h_time: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(B,) :func:`value_of` row by row."""
    out = np.empty(len(h), dtype=np.float64)
    if len(h):
        _values(
            vp,
            np.ascontiguousarray(h, dtype=np.float64),
            np.ascontiguousarray(h_time, dtype=np.float64),
            np.ascontiguousarray(steps, dtype=np.int64),
            out,
        )
    return out


class RelaxedHeuristic:
    """A delete-relaxation heuristic (``goal-count``, ``hmax``, ``hadd``, ``hff``) of kind
    "state". :meth:`costs` gives the raw cost-to-go in decisions, :meth:`dead_ends` the
    rows h_max proves dead.

    ``negative`` says how the estimate treats negative preconditions: "compile" (not-facts)
    or "ignore". By default h_max compiles them (admissible, and more informed) and the
    others ignore them (see docs/heuristics.md: a started activity makes its agent busy,
    and with not-facts every later use of the agent pays the WAIT again, so progress looks
    like regress); every heuristic takes its dead ends from h_max with not-facts."""

    kind: Literal["state", "action"] = "state"

    def __init__(self, task: GroundTask, name: str, negative: str | None = None):
        if name not in KIND_CODES:
            raise ValueError(f"unknown relaxed heuristic {name!r}")
        self.name = name
        self.task = task
        self.code = KIND_CODES[name]
        self.negative = negative or ("compile" if self.code == H_MAX else "ignore")
        det = determinise(task)
        self.determinisation = det
        self.tables: RelaxedTables = compile_relaxed(task, "decisions", det, self.negative)
        self.dead_tables: RelaxedTables = (
            self.tables
            if self.negative == "compile" and self.code == H_MAX
            else compile_relaxed(task, "decisions", det, "compile")
        )
        o = task.options
        # The time to the goal matters only if time costs something and anything takes time
        # (goal count has no notion of time: it counts literals).
        timed = o.time_cost != 0 and det.has_durations and name != "goal-count"
        self.time_tables: RelaxedTables | None = (
            compile_relaxed(task, "time", det, self.negative) if timed else None
        )
        self.params = value_params(task)

    def _costs(self, facts: np.ndarray, timers: np.ndarray) -> np.ndarray:
        """(B,) the estimate, inf where h_max (not-facts compiled) proves a dead end."""
        h = relaxed_values(self.tables, facts, timers, self.code)
        if self.dead_tables is not self.tables:
            rows = np.flatnonzero(np.isfinite(h))
            if len(rows):
                hmax = relaxed_values(self.dead_tables, facts[rows], timers[rows], H_MAX)
                h[rows[np.isinf(hmax)]] = np.inf
        return h

    def costs(self, bs: BatchState) -> np.ndarray:
        """(B,) cost-to-go in decisions (inf: unreachable goal); done rows 0."""
        out = np.zeros(len(bs), dtype=np.float64)
        live = ~bs.done
        if live.any():
            out[live] = self._costs(bs.facts[live], bs.timers[live])
        return out

    def time_costs(self, bs: BatchState) -> np.ndarray:
        """(B,) cost-to-go in time (0 everywhere when time is free or nothing takes time)."""
        out = np.zeros(len(bs), dtype=np.float64)
        live = ~bs.done
        if self.time_tables is not None and live.any():
            out[live] = relaxed_values(self.time_tables, bs.facts[live], bs.timers[live], self.code)
        return out

    def dead_ends(self, bs: BatchState) -> np.ndarray:
        """(B,) bool: live rows from which h_max proves the goal unreachable."""
        out = np.zeros(len(bs), dtype=bool)
        live = ~bs.done
        if live.any():
            h = relaxed_values(self.dead_tables, bs.facts[live], bs.timers[live], H_MAX)
            out[live] = np.isinf(h)
        return out

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        out = np.zeros(len(bs), dtype=np.float64)
        live = np.flatnonzero(~bs.done)
        if len(live) == 0:
            return out
        facts, timers = bs.facts[live], bs.timers[live]
        h = self._costs(facts, timers)
        h_time = np.zeros(len(live))
        if self.time_tables is not None:
            rows = np.flatnonzero(np.isfinite(h))
            if len(rows):
                h_time[rows] = relaxed_values(
                    self.time_tables, facts[rows], timers[rows], self.code
                )
        out[live] = values_of(self.params, h, h_time, bs.steps[live])
        return out

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{self.name} is a state-value heuristic")


def check_applies(task: GroundTask, name: str, heuristic: RelaxedHeuristic) -> None:
    """Raise :class:`HeuristicError` when ``name`` cannot say anything about ``task``."""
    what = f"heuristic {name!r} does not apply to task {task.name!r}"
    if not task.goal.pos and not task.goal.neg:
        raise HeuristicError(
            f"{what}: the task has no goal literal, so there is no distance to estimate",
            "give the task a goal { ... }, or use --heuristic none",
        )
    o = task.options
    if o.goal_reward == 0 and o.step_cost == 0 and o.time_cost == 0 and o.dead_end_cost == 0:
        raise HeuristicError(
            f"{what}: its rewards are goal = 0, step_cost = 0, time_cost = 0 and dead_end = 0, "
            "so a distance to the goal is worth nothing (every value would be 0)",
            "set the rewards (e.g. rewards { goal = 100 step_cost = 1 }), or use --heuristic none",
        )
    if not task.goal_reachable:
        raise HeuristicError(
            f"{what}: the goal can never hold (a goal literal is unreachable from the start, "
            "as grounding found)",
            "check the goal against `relplan ground FILE --list`, or use --heuristic none",
        )
    start = np.zeros(task.n_facts, dtype=bool)
    start[list(task.init)] = True
    timers = np.zeros(task.n_facts, dtype=np.float64)
    for f, dur in task.init_timers:
        timers[f] = dur
    t = heuristic.dead_tables  # negative preconditions compiled: the sharpest test
    # one state through evaluate_in, the version the compiled search calls too (a batch
    # through relaxed_values would compile a loop of its own on a first run)
    s = new_scratch(t)
    h = evaluate_in(t, s, start, timers, np.int64(H_MAX))
    if np.isinf(h):
        names = heuristic.determinisation.fact_names
        missing = [names[g] for g in t.goal if np.isinf(s.dist[g])]
        raise HeuristicError(
            f"{what}: even ignoring deletes, the goal cannot be reached from the start "
            f"({', '.join(missing[:5])} never hold{'s' if len(missing) == 1 else ''})",
            "no decision or world rule can make those facts true: check the rules that "
            "should add them, or use --heuristic none",
        )


def make_relaxed_heuristic(name: str, request: HeuristicRequest) -> RelaxedHeuristic:
    """Factory for the registry (``goal-count``, ``hmax``, ``hadd``, ``hff``)."""
    heuristic = RelaxedHeuristic(request.task, name)
    check_applies(request.task, name, heuristic)
    return heuristic
