"""Delete-relaxation heuristics over the all-outcomes determinisation: goal count, h_max,
h_add, h_FF, and the dead-end test h_max = inf.

:func:`compile_relaxed` turns the operators of :func:`relplan.plan.determinise.determinise`
into :class:`RelaxedTables`, a NamedTuple of plain numpy arrays (and a few scalars) that
numba-compiled code can take as an argument. The per-state functions are ``@njit`` and may be
called from other compiled code (a tree search initialising its nodes, say)::

    tables = compile_relaxed(task)                      # metric "decisions" (WAITs count)
    h = h_add_one(tables, facts_row, timers_row)        # float; inf: the goal is unreachable
    h = h_max_one(tables, facts_row, timers_row)        # admissible; inf proves a dead end
    h = h_ff_one(tables, facts_row, timers_row)         # the cost of an FF relaxed plan
    g = goal_count_one(tables, facts_row, timers_row)   # goal literals that do not hold
    dead = dead_end_one(tables, facts_row, timers_row)  # h_max(s) == inf

``facts_row`` is a task-fact row (``(F,) bool``, as ``BatchState.facts[b]``) and
``timers_row`` the matching ``(F,) float64`` timer row (activities running in the state end
after their remaining time). The costs are those of the metric the tables were compiled for:
``"decisions"`` (a decision or WAIT costs 1, world rules 0: the exact solver's
``min_decisions``), ``"time"`` (the time that passes: activity durations, and the remaining
timer of an activity already running) or ``"cost"`` (``step_cost * decisions + time_cost *
time``, the task's own step reward). ``compile_relaxed(task, negative="ignore")`` drops
negative preconditions (the not-facts) from the operators; the registry's ``hadd``, ``hff``
and ``goal-count`` estimate on such tables and take their dead ends from ``dead_end_one``
on the default tables (see :mod:`relplan.plan.relaxed_heuristic` for why). Batched
versions over a whole ``(B, F)`` batch are
:func:`relaxed_values` (and :func:`dead_end_mask` over a ``BatchState``);
:func:`relaxed_plan` returns h_FF's plan as operator indices in an order that can be
replayed.

The algorithm is the generalised Dijkstra of Bonet & Geffner (2001) / Fast Downward's
``relaxation_heuristic``: every fact that holds costs 0, an operator becomes enabled when
its last precondition is settled, at the max (h_max) or the sum (h_add) of its
preconditions' costs plus its own, and the search stops as soon as every goal fact is
settled. h_FF (Hoffmann & Nebel 2001) extracts a relaxed plan backwards from the goal
through h_add's best supporters and sums the costs of its distinct operators.

Where numba cannot be imported the same functions run as plain Python with the same
results, about 85 times slower (:data:`HAVE_NUMBA` says which). :func:`warmup` compiles them
into numba's cache ahead of use (``relplan warmup``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal, NamedTuple

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.determinise import Determinisation, determinise
from relplan.sim.jit import HAVE_NUMBA, njit
from relplan.sim.ref import ref_class

Metric = Literal["decisions", "time", "cost"]
METRICS: tuple[str, ...] = ("decisions", "time", "cost")

# Which value the batched entry point computes.
GOAL_COUNT = 0
H_MAX = 1
H_ADD = 2
H_FF = 3
KIND_CODES = {"goal-count": GOAL_COUNT, "hmax": H_MAX, "hadd": H_ADD, "hff": H_FF}


class RelaxedTables(NamedTuple):
    """The relaxation as flat arrays. Extended fact ids: task facts ``0..F-1``, then the
    not-facts (``neg_src[i]`` is the task fact whose absence fact ``F + i`` stands for),
    then the running facts (``run_src[j]``: activity fact, running when its timer is > 0).
    Operator ``o`` needs ``op_pre[op_pre_ptr[o]:op_pre_ptr[o + 1]]``, adds
    ``op_add[op_add_ptr[o]:op_add_ptr[o + 1]]`` and costs ``op_cost[o]``, plus
    ``w_time * timers[op_timer[o]]`` when ``op_timer[o] >= 0`` (the end of an activity
    running in the state)."""

    n_facts: int  # task facts F
    n_ext: int  # extended facts
    w_time: float  # cost per time unit of a running activity's remaining timer
    goal_ok: bool  # False: the goal can never hold (every h is inf)
    neg_src: np.ndarray  # (N,) int64
    run_src: np.ndarray  # (M,) int64
    op_pre_ptr: np.ndarray  # (O+1,) int64
    op_pre: np.ndarray
    op_add_ptr: np.ndarray  # (O+1,) int64
    op_add: np.ndarray
    op_npre: np.ndarray  # (O,) int64 distinct preconditions
    op_cost: np.ndarray  # (O,) float64
    op_timer: np.ndarray  # (O,) int64 task fact whose timer adds to the cost, or -1
    fact_op_ptr: np.ndarray  # (F_ext+1,) int64: the operators needing each fact
    fact_op: np.ndarray
    free_ops: np.ndarray  # operators without preconditions
    goal: np.ndarray  # (G,) int64 extended fact ids
    is_goal: np.ndarray  # (F_ext,) bool


# the tree search holds them as refs (relplan.sim.ref): one pointer per call
ref_class(RelaxedTables)


def metric_weights(task: GroundTask, metric: str) -> tuple[float, float]:
    """(cost per decision, cost per time unit) of a metric."""
    if metric == "decisions":
        return 1.0, 0.0
    if metric == "time":
        return 0.0, 1.0
    if metric == "cost":
        return float(task.options.step_cost), float(task.options.time_cost)
    raise ValueError(f"unknown metric {metric!r}; one of {', '.join(METRICS)}")


def _csr(rows: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    flat = np.fromiter((x for r in rows for x in r), dtype=np.int64, count=int(ptr[-1]))
    return ptr, flat


def compile_relaxed(
    task: GroundTask,
    metric: str = "decisions",
    det: Determinisation | None = None,
    negative: str = "compile",
) -> RelaxedTables:
    """The relaxation of ``task`` as :class:`RelaxedTables` for ``metric`` ("decisions",
    "time" or "cost"; see the module docstring). ``negative="ignore"`` drops the not-facts
    from the operators' preconditions (negative preconditions ignored; negative goal
    literals still count)."""
    w_dec, w_time = metric_weights(task, metric)
    det = det if det is not None else determinise(task)
    if negative not in ("compile", "ignore"):
        raise ValueError(f"negative must be 'compile' or 'ignore', not {negative!r}")
    ops = det.operators
    if negative == "ignore":
        lo, hi = task.n_facts, task.n_facts + len(det.negated)
        ops = tuple(replace(op, pre=tuple(f for f in op.pre if not lo <= f < hi)) for op in ops)
    pre_ptr, pre = _csr([op.pre for op in ops])
    add_ptr, add = _csr([op.add for op in ops])
    users: list[list[int]] = [[] for _ in range(det.n_facts)]
    for o, op in enumerate(ops):
        for f in op.pre:
            users[f].append(o)
    fact_op_ptr, fact_op = _csr([tuple(u) for u in users])
    return RelaxedTables(
        n_facts=task.n_facts,
        n_ext=det.n_facts,
        w_time=float(w_time),
        goal_ok=bool(det.goal_reachable),
        neg_src=np.asarray(det.negated, dtype=np.int64),
        run_src=np.asarray(det.running, dtype=np.int64),
        op_pre_ptr=pre_ptr,
        op_pre=pre,
        op_add_ptr=add_ptr,
        op_add=add,
        op_npre=np.diff(pre_ptr),
        op_cost=np.array([w_dec * op.decisions + w_time * op.duration for op in ops]),
        op_timer=np.array([op.timer_fact for op in ops], dtype=np.int64),
        fact_op_ptr=fact_op_ptr,
        fact_op=fact_op,
        free_ops=np.array([o for o, op in enumerate(ops) if not op.pre], dtype=np.int64),
        goal=np.asarray(det.goal, dtype=np.int64),
        is_goal=np.isin(np.arange(det.n_facts), det.goal),
    )


# -- compiled core -------------------------------------------------------------------------


class Scratch(NamedTuple):
    """Work arrays of one exploration (reused across the rows of a batch)."""

    true0: np.ndarray  # (F_ext,) bool: holds in the state
    dist: np.ndarray  # (F_ext,) float64
    done: np.ndarray  # (F_ext,) bool: settled
    sup: np.ndarray  # (F_ext,) int64: best supporter (-1: holds in the state)
    unsat: np.ndarray  # (O,) int64
    val: np.ndarray  # (O,) float64: max / sum of the preconditions' costs
    order: np.ndarray  # (O,) int64: when the operator was enabled (-1: never)
    heap_k: np.ndarray  # heap keys
    heap_v: np.ndarray  # heap values (fact ids)
    mark_f: np.ndarray  # (F_ext,) bool (h_FF extraction)
    mark_o: np.ndarray  # (O,) bool
    stack: np.ndarray  # (F_ext,) int64 (the current cost's facts; h_FF's open facts)


ref_class(Scratch)


@njit(cache=True, nogil=True)
def new_scratch(t: RelaxedTables) -> Scratch:  # pragma: no cover - compiled
    n_ops = t.op_npre.shape[0]
    cap = t.n_ext + t.op_add.shape[0] + 1
    return Scratch(
        np.zeros(t.n_ext, dtype=np.bool_),
        np.empty(t.n_ext, dtype=np.float64),
        np.zeros(t.n_ext, dtype=np.bool_),
        np.empty(t.n_ext, dtype=np.int64),
        np.empty(n_ops, dtype=np.int64),
        np.empty(n_ops, dtype=np.float64),
        np.empty(n_ops, dtype=np.int64),
        np.empty(cap, dtype=np.float64),
        np.empty(cap, dtype=np.int64),
        np.zeros(t.n_ext, dtype=np.bool_),
        np.zeros(n_ops, dtype=np.bool_),
        np.empty(t.n_ext, dtype=np.int64),
    )


@njit(cache=True, nogil=True, inline="always")
def _push(hk, hv, n, key, value):  # pragma: no cover - compiled
    """Binary min-heap insert; returns the new size."""
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if hk[parent] <= key:
            break
        hk[i] = hk[parent]
        hv[i] = hv[parent]
        i = parent
    hk[i] = key
    hv[i] = value
    return n + 1


@njit(cache=True, nogil=True, inline="always")
def _pop_into(hk, hv, n):  # pragma: no cover - compiled
    """Remove the root (the caller read it); returns the new size."""
    n -= 1
    key = hk[n]
    value = hv[n]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] >= key:
            break
        hk[i] = hk[c]
        hv[i] = hv[c]
        i = c
    if n > 0:
        hk[i] = key
        hv[i] = value
    return n


# The per-state functions allocate nothing, so they run without numba's reference counting
# (_nrt=False): no increments and decrements on the tables' arrays, and less code for each
# compiled caller to re-optimise (a first default `relplan run` 75 -> 71 s of CPU).
@njit(cache=True, nogil=True, _nrt=False)
def set_state(t: RelaxedTables, s: Scratch, facts, timers) -> None:  # pragma: no cover
    """Which extended facts hold in the state (``s.true0``)."""
    true0, neg_src, run_src = s.true0, t.neg_src, t.run_src
    nf = t.n_facts
    nn = neg_src.shape[0]
    for f in range(nf):
        true0[f] = facts[f]
    for i in range(nn):
        true0[nf + i] = not facts[neg_src[i]]
    for j in range(run_src.shape[0]):
        a = run_src[j]
        true0[nf + nn + j] = facts[a] and timers[a] > 0.0


@njit(cache=True, nogil=True, inline="always")
def _op_cost(op_cost, op_timer, w_time, timers, o):  # pragma: no cover - compiled
    # (arrays, not the tables: passing the tuple costs a reference count per array per call)
    c = op_cost[o]
    a = op_timer[o]
    if a >= 0 and w_time != 0.0:
        c += w_time * timers[a]
    return c


@njit(cache=True, nogil=True, _nrt=False)
def explore(t: RelaxedTables, s: Scratch, timers, additive: bool) -> float:  # pragma: no cover
    """Generalised Dijkstra from the state in ``s.true0``: h_add (``additive``) or h_max of
    the goal; fills ``s.dist``, ``s.sup`` and ``s.order`` for the facts settled."""
    if not t.goal_ok:
        return np.inf
    # locals, so that the loops below do not touch the tuples
    true0, dist, done, sup = s.true0, s.dist, s.done, s.sup
    unsat, val, order, hk, hv = s.unsat, s.val, s.order, s.heap_k, s.heap_v
    npre, add_ptr, add = t.op_npre, t.op_add_ptr, t.op_add
    use_ptr, use = t.fact_op_ptr, t.fact_op
    goal, is_goal = t.goal, t.is_goal
    op_cost, op_timer, w_time = t.op_cost, t.op_timer, t.w_time
    # Facts settle in cost order: those at the current cost ``cur`` wait on a stack (what
    # holds in the state, and what zero-cost operators such as world rules add), the
    # others in a binary heap. Both only take a fact whose cost just went down.
    stack = s.stack
    top = 0
    n = 0
    for f in range(t.n_ext):
        done[f] = False
        sup[f] = -1
        if true0[f]:
            dist[f] = 0.0
            stack[top] = f
            top += 1
        else:
            dist[f] = np.inf
    g_left = 0
    for i in range(goal.shape[0]):
        if not true0[goal[i]]:
            g_left += 1
    if g_left == 0:
        return 0.0
    for o in range(npre.shape[0]):
        unsat[o] = npre[o]
        val[o] = 0.0
        order[o] = -1
    enabled = 0
    free = t.free_ops
    for i in range(free.shape[0]):  # operators without preconditions
        o = free[i]
        order[o] = enabled
        enabled += 1
        c = _op_cost(op_cost, op_timer, w_time, timers, o)
        for j in range(add_ptr[o], add_ptr[o + 1]):
            q = add[j]
            if c < dist[q]:
                dist[q] = c
                sup[q] = o
                if c == 0.0:
                    stack[top] = q
                    top += 1
                else:
                    n = _push(hk, hv, n, c, q)
    cur = 0.0
    while True:
        if top > 0:
            top -= 1
            f = stack[top]
            d = cur
        elif n > 0:
            d = hk[0]
            f = hv[0]
            n = _pop_into(hk, hv, n)
            cur = d
        else:
            break
        if done[f] or d > dist[f]:
            continue
        done[f] = True
        if is_goal[f] and not true0[f]:
            g_left -= 1
            if g_left == 0:
                break
        for j in range(use_ptr[f], use_ptr[f + 1]):
            o = use[j]
            if additive:
                val[o] += d
            elif d > val[o]:
                val[o] = d
            unsat[o] -= 1
            if unsat[o] == 0:
                order[o] = enabled
                enabled += 1
                c = val[o] + _op_cost(op_cost, op_timer, w_time, timers, o)
                for k in range(add_ptr[o], add_ptr[o + 1]):
                    q = add[k]
                    if c < dist[q]:
                        dist[q] = c
                        sup[q] = o
                        if c == cur:
                            stack[top] = q
                            top += 1
                        else:
                            n = _push(hk, hv, n, c, q)
    if g_left > 0:
        return np.inf
    h = 0.0
    for i in range(goal.shape[0]):
        d = dist[goal[i]]
        if additive:
            h += d
        elif d > h:
            h = d
    return h


@njit(cache=True, nogil=True, _nrt=False)
def extract_plan(t: RelaxedTables, s: Scratch, timers) -> float:  # pragma: no cover
    """h_FF after an additive :func:`explore`: mark the relaxed plan's operators
    (``s.mark_o``) backwards from the goal through the best supporters; returns their cost."""
    op_cost, op_timer, w_time = t.op_cost, t.op_timer, t.w_time
    pre_ptr, pre, goal = t.op_pre_ptr, t.op_pre, t.goal
    true0, sup, mark_f, mark_o, stack = s.true0, s.sup, s.mark_f, s.mark_o, s.stack
    mark_f[:] = False
    mark_o[:] = False
    top = 0
    for i in range(goal.shape[0]):
        g = goal[i]
        if not true0[g] and not mark_f[g]:
            mark_f[g] = True
            stack[top] = g
            top += 1
    h = 0.0
    while top > 0:
        top -= 1
        o = sup[stack[top]]
        if mark_o[o]:
            continue
        mark_o[o] = True
        h += _op_cost(op_cost, op_timer, w_time, timers, o)
        for j in range(pre_ptr[o], pre_ptr[o + 1]):
            p = pre[j]
            if not true0[p] and not mark_f[p]:
                mark_f[p] = True
                stack[top] = p
                top += 1
    return h


@njit(cache=True, nogil=True, _nrt=False)
def goal_count_in(t: RelaxedTables, s: Scratch) -> float:  # pragma: no cover - compiled
    """Goal literals that do not hold (inf if the goal can never hold)."""
    if not t.goal_ok:
        return np.inf
    k = 0
    for i in range(t.goal.shape[0]):
        if not s.true0[t.goal[i]]:
            k += 1
    return float(k)


@njit(cache=True, nogil=True, _nrt=False)
def evaluate_in(
    t: RelaxedTables, s: Scratch, facts, timers, kind: int
) -> float:  # pragma: no cover - compiled
    """One state's value of the given kind (GOAL_COUNT, H_MAX, H_ADD, H_FF), scratch reused."""
    set_state(t, s, facts, timers)
    if kind == GOAL_COUNT:
        return goal_count_in(t, s)
    # one call with a run-time flag, not explore(..., True) and explore(..., False): a
    # literal argument compiles a version of explore of its own, and every compiled caller
    # would re-optimise both
    h = explore(t, s, timers, kind != H_MAX)
    if kind == H_MAX or kind == H_ADD or not np.isfinite(h):
        return h
    return extract_plan(t, s, timers)


@njit(cache=True, nogil=True)
def h_max_one(t: RelaxedTables, facts, timers) -> float:  # pragma: no cover - compiled
    """h_max of one state (admissible; inf proves the goal unreachable)."""
    return evaluate_in(t, new_scratch(t), facts, timers, np.int64(H_MAX))


@njit(cache=True, nogil=True)
def h_add_one(t: RelaxedTables, facts, timers) -> float:  # pragma: no cover - compiled
    """h_add of one state (inf: the goal is unreachable)."""
    return evaluate_in(t, new_scratch(t), facts, timers, np.int64(H_ADD))


@njit(cache=True, nogil=True)
def h_ff_one(t: RelaxedTables, facts, timers) -> float:  # pragma: no cover - compiled
    """The cost of h_FF's relaxed plan from one state (inf: the goal is unreachable)."""
    return evaluate_in(t, new_scratch(t), facts, timers, np.int64(H_FF))


@njit(cache=True, nogil=True)
def goal_count_one(t: RelaxedTables, facts, timers) -> float:  # pragma: no cover - compiled
    """Goal literals that do not hold in one state."""
    return evaluate_in(t, new_scratch(t), facts, timers, np.int64(GOAL_COUNT))


@njit(cache=True, nogil=True)
def dead_end_one(t: RelaxedTables, facts, timers) -> bool:  # pragma: no cover - compiled
    """Whether h_max(s) = inf: not even the relaxation reaches the goal from the state."""
    return np.isinf(evaluate_in(t, new_scratch(t), facts, timers, np.int64(H_MAX)))


@njit(cache=True, nogil=True)
def _evaluate_rows(t: RelaxedTables, facts, timers, kind: int, out) -> None:  # pragma: no cover
    s = new_scratch(t)
    for b in range(facts.shape[0]):
        out[b] = evaluate_in(t, s, facts[b], timers[b], kind)


# -- Python entry points -------------------------------------------------------------------


def relaxed_values(
    tables: RelaxedTables, facts: np.ndarray, timers: np.ndarray, kind: str | int
) -> np.ndarray:
    """(B,) values of ``kind`` ("goal-count", "hmax", "hadd", "hff" or its code) for a batch
    of task-fact rows ``facts`` (B, F) and timer rows ``timers`` (B, F)."""
    code = KIND_CODES[kind] if isinstance(kind, str) else int(kind)
    f = np.ascontiguousarray(facts, dtype=np.bool_)
    tm = np.ascontiguousarray(timers, dtype=np.float64)
    out = np.empty(f.shape[0], dtype=np.float64)
    if f.shape[0]:
        _evaluate_rows(tables, f, tm, code, out)
    return out


def dead_end_mask(tables: RelaxedTables, bs) -> np.ndarray:
    """(B,) bool: rows of a :class:`~relplan.sim.batch.BatchState` that are not done and from
    which the relaxation cannot reach the goal (h_max = inf): proven dead ends."""
    live = ~bs.done
    out = np.zeros(len(bs), dtype=bool)
    if live.any():
        h = relaxed_values(tables, bs.facts[live], bs.timers[live], H_MAX)
        out[live] = np.isinf(h)
    return out


def relaxed_plan(tables: RelaxedTables, facts: np.ndarray, timers: np.ndarray) -> list[int]:
    """h_FF's relaxed plan from one state: operator indices (into the determinisation's
    ``operators``) in an order in which each one's preconditions hold when it is applied
    (deletes ignored). Empty if the goal holds; ``None`` is never returned: an unreachable
    goal raises ``ValueError``."""
    s = new_scratch(tables)
    f = np.ascontiguousarray(facts, dtype=np.bool_)
    tm = np.ascontiguousarray(timers, dtype=np.float64)
    set_state(tables, s, f, tm)
    h = explore(tables, s, tm, True)
    if not np.isfinite(h):
        raise ValueError("the goal is unreachable from this state, even in the relaxation")
    extract_plan(tables, s, tm)
    ops = np.flatnonzero(s.mark_o)
    return [int(o) for o in ops[np.argsort(s.order[ops], kind="stable")]]


# -- compiling ahead of use ----------------------------------------------------------------

# A task with every kind of relaxed operator (a decision with two outcomes, a not-fact, an
# activity started and ended, a world rule reacting to it) and a time cost: the compiled
# code depends on the argument types only, so compiling it here compiles it for every task.
_WARMUP_RULES = """
domain relaxwarmup
types { coin }
objects { C1, C2 : coin }
predicates { (heads coin) (lost coin) }
activities { (flipping coin) }
options { wait = on horizon = 12 }
rewards { goal = 10 step_cost = 1 time_cost = 0.5 dead_end = 10 }
DecisionRule flip { X: coin { (flipping X)! (heads X)! (lost X)! } { (flipping X)=1.0 } }
Rule landed {
  X: coin
  { (Terminate flipping X) }
  { (Terminate flipping X)! (flipping X)! (heads X) }
  { (Terminate flipping X)! (flipping X)! (lost X) }
  p=[.6 .4]
}
start { (flipping C2)=0.5 }
goal { (heads C1) (heads C2) }
"""


def warmup() -> float:
    """Compile the relaxation heuristics and their value conversion (or load them from
    numba's cache) on a small task; returns the seconds it took (0.0 without numba)."""
    if not HAVE_NUMBA:
        return 0.0
    import time

    from relplan.ground import ground
    from relplan.lang.load import load_text
    from relplan.plan.relaxed_heuristic import RelaxedHeuristic, check_applies
    from relplan.sim.batch import BatchState

    start = time.perf_counter()
    result = load_text(_WARMUP_RULES, name="<relaxation warmup>")
    assert result.domain is not None, [d.headline() for d in result.diagnostics]
    task = ground(result.domain)
    bs = BatchState.empty(2, task.n_facts)
    bs.facts[:, list(task.init)] = True
    for f, left in task.init_timers:
        bs.timers[:, f] = left
    for kind in KIND_CODES:
        heuristic = RelaxedHeuristic(task, kind)
        heuristic.state_values(bs, np.ones((2, task.n_decisions), bool))
    check_applies(task, "warmup", heuristic)  # the start check, one state from Python
    relaxed_plan(compile_relaxed(task), bs.facts[0], bs.timers[0])
    return time.perf_counter() - start
