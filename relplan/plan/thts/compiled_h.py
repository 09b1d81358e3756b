"""The relaxation heuristics (``goal-count``, ``hmax``, ``hadd``, ``hff``) called from the
compiled search itself, without a round trip to Python per wave.

When the planner's heuristic is a :class:`~relplan.plan.relaxed_heuristic.RelaxedHeuristic`,
the search evaluates it inline (on its decision tables, and on its time tables when time
costs something) with :func:`relplan.plan.relaxation.evaluate_in` and converts the
cost-to-go into a value with :func:`relplan.plan.relaxed_heuristic.value_of` (the same
functions and the same numbers as the heuristic's ``state_values``). ``h = inf`` (the
relaxation cannot reach the goal) proves a dead end: a new decision node whose state has
it is labelled solved with the dead-end value, and no trial simulates under it again.

Other heuristics (learned ridge models, the exact table, plugins) go through the Python
protocol once per wave (:mod:`.search`). :class:`Relaxed` bundles the arguments; without
a relaxed heuristic the search gets :func:`no_relaxed`'s stand-in of the same types
(``code < 0``: not used).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.relaxation import H_MAX, RelaxedTables, Scratch, evaluate_in, new_scratch
from relplan.plan.relaxed_heuristic import RelaxedHeuristic, ValueParams, value_of, value_params
from relplan.plan.thts.step import unpack
from relplan.sim.jit import njit


class Relaxed(NamedTuple):
    tables: RelaxedTables
    scratch: Scratch
    time_tables: RelaxedTables  # the "time" metric's (the stand-in when unused)
    time_scratch: Scratch
    dead_tables: RelaxedTables  # h_max with negative preconditions compiled: the dead ends
    dead_scratch: Scratch
    separate_dead: np.ndarray  # (1,) bool: dead_tables are not the estimate's own tables
    params: ValueParams
    code: np.ndarray  # (1,) int64: relaxation.GOAL_COUNT / H_MAX / H_ADD / H_FF; -1 none
    timed: np.ndarray  # (1,) bool: the time tables count


def relaxed_for(heuristic: object) -> Relaxed | None:
    """The compiled form of ``heuristic`` when it has one (see the module docstring)."""
    if not isinstance(heuristic, RelaxedHeuristic):
        return None
    t = heuristic.tables
    tt = heuristic.time_tables if heuristic.time_tables is not None else t
    dt = heuristic.dead_tables
    return Relaxed(
        t,
        new_scratch(t),
        tt,
        new_scratch(tt),
        dt,
        new_scratch(dt),
        np.array([dt is not t]),
        heuristic.params,
        np.array([heuristic.code]),
        np.array([heuristic.time_tables is not None]),
    )


@lru_cache(maxsize=1)
def _stand_in() -> tuple[RelaxedTables, ValueParams]:
    from relplan.ground import ground
    from relplan.lang.load import load_text
    from relplan.plan.relaxation import compile_relaxed
    from relplan.sim.kernel import _WARMUP_RULES

    task: GroundTask = ground(load_text(_WARMUP_RULES, name="<stand-in>").domain)
    return compile_relaxed(task), value_params(task)


def no_relaxed() -> Relaxed:
    tables, params = _stand_in()
    sc = new_scratch(tables)
    no = np.array([False])
    return Relaxed(tables, sc, tables, sc, tables, sc, no, params, np.array([-1]), no.copy())


@njit(cache=True, nogil=True, _nrt=False)
def relaxed_value(rx, st, words, timers, facts, ftimers, steps):  # pragma: no cover - compiled
    """(value, dead): the heuristic's value of the state ``words``/``timers`` (unpacked
    into the (F,) work rows ``facts``/``ftimers`` the relaxation reads) and whether
    h = inf there."""
    unpack(st, words, timers, facts, ftimers)
    h = evaluate_in(rx.tables, rx.scratch, facts, ftimers, rx.code[0])
    if np.isfinite(h) and rx.separate_dead[0]:
        # as RelaxedHeuristic._costs: the dead ends come from h_max with not-facts, which
        # sees the dead ends only a negative precondition makes (the estimate may ignore them)
        if np.isinf(evaluate_in(rx.dead_tables, rx.dead_scratch, facts, ftimers, np.int64(H_MAX))):
            h = np.inf
    h_time = 0.0
    if rx.timed[0] and np.isfinite(h):
        h_time = evaluate_in(rx.time_tables, rx.time_scratch, facts, ftimers, rx.code[0])
    return value_of(rx.params, h, h_time, steps), np.isinf(h)
