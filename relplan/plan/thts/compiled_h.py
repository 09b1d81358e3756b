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
(``code < 0``: not used). A Python heuristic still gets the risk of running activities
and h_max's dead-end labels (:func:`risk_only`, :func:`learned_terms`), and can be mixed
with a relaxation compiled beside it (:func:`queue_terms`): every value the search queues
for Python is ``base + mult · V̂``, the compiled parts in ``base`` and ``mult``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.determinise import without_risky_outcomes
from relplan.plan.fatal import fatal_outcomes
from relplan.plan.relaxation import (
    H_MAX,
    RelaxedTables,
    Scratch,
    compile_relaxed,
    evaluate_in,
    new_scratch,
)
from relplan.plan.relaxed_heuristic import RelaxedHeuristic, ValueParams, value_of, value_params
from relplan.plan.thts.risk import RiskTables, dead_masses, risk_off, risk_tables, with_fatal
from relplan.plan.thts.step import unpack
from relplan.sim.jit import njit
from relplan.sim.ref import ref_class
from relplan.sim.step import StepTask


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
    risk: RiskTables  # the running activities' dead-end risk (:mod:`.risk`; off: on[0] False)
    safe_tables: RelaxedTables  # with the risk: the estimate without risky world outcomes
    safe_scratch: Scratch
    safe_time_tables: RelaxedTables
    safe_time_scratch: Scratch


ref_class(Relaxed)


def relaxed_for(heuristic: object, st: StepTask, risk: bool = False) -> Relaxed | None:
    """The compiled form of ``heuristic`` when it has one (see the module docstring), on
    the step task ``st``; ``risk``: its values weigh the dead-end risk of the activities
    running in the state (:mod:`.risk`)."""
    if not isinstance(heuristic, RelaxedHeuristic):
        return None
    t = heuristic.tables
    tt = heuristic.time_tables if heuristic.time_tables is not None else t
    dt = heuristic.dead_tables
    rk = risk_tables(st, heuristic.dead_tables, on=risk, clock=clock_for(heuristic))
    st_, stt = t, tt
    if rk.on[0]:
        # the estimate on the safe ways (relaxed plans that do not count on luck where a
        # dead end was possible), falling back on the full one where only risky ways lead;
        # the outcomes known fatal are valued as declared dead ends in the risk too
        task = heuristic.task
        fatal = fatal_outcomes(task, heuristic.dead_tables)
        rk = with_fatal(rk, st, fatal)
        safe = without_risky_outcomes(heuristic.determinisation, fatal)
        if safe.operators != heuristic.determinisation.operators:
            st_ = compile_relaxed(task, "decisions", safe, heuristic.negative)
            if heuristic.time_tables is not None:
                stt = compile_relaxed(task, "time", safe, heuristic.negative)
            else:
                stt = st_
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
        rk,
        st_,
        new_scratch(st_),
        stt,
        new_scratch(stt),
    )


def risk_only(task: GroundTask, st: StepTask) -> Relaxed:
    """For a heuristic the search cannot compile (its values come from Python once per
    wave; ``code`` -1): the relaxation the risk needs alongside it, h_max with not-facts
    compiled (the dead ends of running activities' ends, and new nodes' dead-end labels:
    ``risk.proven``), the risk tables (``risk.on`` where some activity's end fires a rule)
    and the task's value parameters (a proven dead end's value). :func:`learned_terms`
    reads it where the search queues a state for the Python heuristic."""
    h = RelaxedHeuristic(task, "hmax")  # negative preconditions compiled (h_max's default)
    t = h.dead_tables
    sc = new_scratch(t)
    no = np.array([False])
    return Relaxed(
        t,
        sc,
        t,
        sc,
        t,
        sc,
        no,
        h.params,
        np.array([-1]),
        no.copy(),
        with_fatal(risk_tables(st, t, on=True, clock=clock_for(h)), st, fatal_outcomes(task, t)),
        t,
        sc,
        t,
        sc,
    )


def clock_for(heuristic: RelaxedHeuristic) -> RelaxedTables | None:
    """The goal's earliest time from a state: the task's relaxation on the "time" metric
    (h_max on it; None when nothing takes time). Ends after it are deadlines the search
    may beat, not outcomes to wait for (init.py). Not-facts compiled: an agent or item
    busy in a running activity is free again only at its end; with them ignored, an
    instant way round it would put the goal's time before every end."""
    det = heuristic.determinisation
    if not det.has_durations:
        return None
    return compile_relaxed(heuristic.task, "time", det, "compile")


@lru_cache(maxsize=1)
def _stand_in() -> tuple[RelaxedTables, ValueParams]:
    from relplan.ground import ground
    from relplan.lang.load import load_text
    from relplan.sim.kernel import _WARMUP_RULES

    task: GroundTask = ground(load_text(_WARMUP_RULES, name="<stand-in>").domain)
    return compile_relaxed(task), value_params(task)


def no_relaxed() -> Relaxed:
    tables, params = _stand_in()
    sc = new_scratch(tables)
    no = np.array([False])
    off = risk_off(tables)
    return Relaxed(
        tables,
        sc,
        tables,
        sc,
        tables,
        sc,
        no,
        params,
        np.array([-1]),
        no.copy(),
        off,
        tables,
        sc,
        tables,
        sc,
    )


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def relaxed_value(rx, st, words, timers, facts, ftimers, steps):  # pragma: no cover - compiled
    """(value, dead): the heuristic's value of the state ``words``/``timers`` (unpacked
    into the (F,) work rows ``facts``/``ftimers`` the relaxation reads) and whether
    h = inf there."""
    unpack(st, words, timers, facts, ftimers)
    safe = rx.risk.on[0]
    h = np.inf
    if safe:
        h = evaluate_in(rx.safe_tables, rx.safe_scratch, facts, ftimers, rx.code[0])
        safe = np.isfinite(h)
    if not safe:
        h = evaluate_in(rx.tables, rx.scratch, facts, ftimers, rx.code[0])
    if np.isfinite(h) and rx.separate_dead[0]:
        # as RelaxedHeuristic._costs: the dead ends come from h_max with not-facts, which
        # sees the dead ends only a negative precondition makes (the estimate may ignore them)
        if np.isinf(evaluate_in(rx.dead_tables, rx.dead_scratch, facts, ftimers, np.int64(H_MAX))):
            h = np.inf
    h_time = 0.0
    if rx.timed[0] and np.isfinite(h):
        if safe:
            h_time = evaluate_in(
                rx.safe_time_tables, rx.safe_time_scratch, facts, ftimers, rx.code[0]
            )
        else:
            h_time = evaluate_in(rx.time_tables, rx.time_scratch, facts, ftimers, rx.code[0])
    v = value_of(rx.params, h, h_time, steps)
    if rx.risk.on[0] and np.isfinite(h):
        ok, v_dead = end_risk(rx, st, words, timers, facts, ftimers, steps)
        if ok < 1.0:
            v = ok * v + (1.0 - ok) * v_dead
    return v, np.isinf(h)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _masses(rx, st, words, timers, facts, ftimers, next_only, proven):  # pragma: no cover
    """:func:`.risk.dead_masses` on the search's risk tables and dead-end relaxation."""
    return dead_masses(
        rx.risk,
        st,
        rx.dead_tables,
        rx.dead_scratch,
        words,
        timers,
        facts,
        ftimers,
        next_only,
        proven,
    )


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def end_risk(rx, st, words, timers, facts, ftimers, steps):  # pragma: no cover - compiled
    """(P_ok, V_dead) of the state: the chance that no running activity ends in a dead end
    and the value of those dead ends (:mod:`.risk`; (1, 0) when nothing can end in one).
    ``facts``/``ftimers`` are overwritten (h_max's tests of the outcomes)."""
    ok, _, _, wait = _masses(rx, st, words, timers, facts, ftimers, np.bool_(False), np.bool_(True))
    if ok < 1.0:
        return ok, _dead_value(rx, st, wait, steps)
    return 1.0, 0.0


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def learned_terms(rx, st, words, timers, facts, ftimers, steps):  # pragma: no cover - compiled
    """For a state whose value ``V̂`` comes from a Python heuristic (``rx.code < 0``):
    (dead, base, mult) with the value ``base + mult · V̂``. With the risk valued
    (``rx.risk.on``: :func:`risk_only`'s relaxation) a state h_max proves dead is
    ``dead`` with the dead-end value as ``base`` (``V̂`` not asked for), and otherwise the
    risk of its running activities is weighed as for a relaxation's value::

        V = P_ok · V̂ + (1 - P_ok) · V_dead

    Without :func:`risk_only`'s relaxation (``risk.proven`` False: :func:`no_relaxed`):
    (False, 0, 1), ``V̂`` as it is."""
    if not rx.risk.proven[0]:
        return False, 0.0, 1.0
    unpack(st, words, timers, facts, ftimers)
    if np.isinf(evaluate_in(rx.dead_tables, rx.dead_scratch, facts, ftimers, np.int64(H_MAX))):
        return True, value_of(rx.params, np.inf, 0.0, steps), 0.0
    if not rx.risk.on[0]:
        return False, 0.0, 1.0
    ok, v_dead = end_risk(rx, st, words, timers, facts, ftimers, steps)
    return False, (1.0 - ok) * v_dead, ok


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def queue_terms(rx, st, words, timers, facts, ftimers, steps, mix):  # pragma: no cover
    """(dead, base, mult) for a state valued by a Python heuristic: the value is
    ``base + mult · V̂`` (``dead``: known without ``V̂``, ``base`` alone). Without a
    compiled relaxation (``rx.code < 0``) :func:`learned_terms`. With one beside the
    Python heuristic (the default planner's h_add under a learned one) the two are mixed,
    ``mix`` the learned value's weight::

        V = (1 - mix) · V_relaxed + mix · (P_ok · V̂ + (1 - P_ok) · V_dead)

    ``V_relaxed`` the relaxation's value with the risk weighed (:func:`relaxed_value`),
    so the risk enters both parts alike; a state the relaxation proves dead is ``dead``."""
    if rx.code[0] < 0:
        return learned_terms(rx, st, words, timers, facts, ftimers, steps)
    hv, dead = relaxed_value(rx, st, words, timers, facts, ftimers, steps)
    if dead:
        return True, hv, 0.0
    ok, v_dead = 1.0, 0.0
    if rx.risk.on[0]:
        ok, v_dead = end_risk(rx, st, words, timers, facts, ftimers, steps)
    return False, (1.0 - mix) * hv + mix * (1.0 - ok) * v_dead, mix * ok


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _dead_value(rx, st, wait, steps):  # pragma: no cover - compiled
    """The value of the dead ends an activity's end leads to: the WAIT that reveals them
    (its step and its time), then the value of a dead end proven by the relaxation, every
    decision to the horizon and the dead-end cost (``value_of`` at h = inf), for declared
    dead ends too. A declared dead end's own reward (the episode ends: the step and the
    dead-end cost, no step to the horizon) would undercut it: on a long instance, whose
    value of carrying on sits near the step costs to the horizon (h_add sums every
    parcel's cost), ending in a dead end looks about as good as carrying on, and risk
    comes free (delivery at 12 parcels: a loaded van's breakdown, p 0.2, cost the
    planner about 3; docs/planners.md, "The value of a dead end"). Valued as the worst
    return an episode can have, a dead end costs at least the dead-end cost more than
    any live state, whatever the scale of the estimate."""
    step = -st.step_cost - st.time_cost * (0.0 if np.isinf(wait) else wait)
    return step + st.gamma * value_of(rx.params, np.inf, 0.0, steps + 1)


@njit(cache=True, nogil=True, internal=True)
def wait_risk(rx, st, words, timers, facts, ftimers, steps, proven):  # pragma: no cover
    """(mass, value, proven): the chance that a WAIT from the state ends an activity in a
    dead end (the activities it ends; :mod:`.risk`), what those dead ends are worth from
    the state, and whether some are undeclared ones h_max proves. (0, 0, False) when the
    risk is not valued. ``proven`` False: declared dead ends only (cheaper)."""
    if not rx.risk.on[0]:
        return 0.0, 0.0, False
    ok, _, by_hmax, wait = _masses(rx, st, words, timers, facts, ftimers, np.bool_(True), proven)
    if ok >= 1.0:
        return 0.0, 0.0, False
    return 1.0 - ok, _dead_value(rx, st, wait, steps), by_hmax > 0.0
