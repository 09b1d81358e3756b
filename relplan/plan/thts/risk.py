"""The risk of the activities running in a state: the chance that their ends are dead ends.

The relaxation behind the search's heuristic values (the all-outcomes determinisation)
takes the best outcome of every rule for granted. For a decision's own outcome that is
harmless, since the tree samples it at once; but the outcome of a *durative* activity is
drawn by the world rule its ``Terminate`` fires, at the activity's end, several decisions
(other agents' moves, WAITs) after the decision that started it. Until then every state
of the tree has the activity running, every leaf there is valued as if it will end well,
and the trials rarely get to the chance node that would tell. Sampling the ends instead
(:mod:`.init`'s ``init_ends``) sees a risk of 0.2 once in five per sample, and the max
over a node's decisions then picks the one whose samples missed it.

:func:`risk_value` computes that part of the expectation exactly, and cheaply: for each
activity running in the state, the world rules its ``Terminate`` triggers (those whose
other preconditions hold), each of their outcomes applied to the state with its
probability, and whether the state it gives is a declared dead end (``deadend``) or one
h_max proves (goal unreachable even ignoring deletes, on the heuristic's dead-end tables).
With ``q_i`` the chance that activity ``i`` ends in a dead end (its rules taken as
independent) and the ends independent of each other::

    P_ok = Π_i (1 - q_i)
    V(s) = P_ok · V̂(s) + mass_declared · V_dead + mass_proven · V_∞

``V_dead = -step_cost - dead_end`` is what the step that reveals a declared dead end pays
(the episode ends there); ``V_∞`` is the heuristic's value of a proven dead end (every
decision to the horizon and the dead-end cost); the masses split ``1 - P_ok`` in
proportion to the two kinds of ``q_i``. The outcome's own chaining (rules reacting to
it) is not followed, and an activity's own length and the discount before its end are
ignored: this values the risk, not the time.

**Deadlines.** An end is a risk the planner runs only if it comes before the goal can:
a deadline (an activity running from the start whose end makes the task late, a dead
end) is certain to end badly from every state short of the goal, but the goal reached
first ends the episode before it. So an end later than the goal's earliest time (h_max on
the time relaxation, ``RiskTables.clock``: a lower bound, so an end that counts is one
not even the relaxation beats) is left out of ``P_ok`` at a leaf; a WAIT's own ends
(``next_only``) always count, since it ends them now. Without that, every leaf under a
deadline was valued as the dead end, and the search was blind wherever its trials did
not reach the goal.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from relplan.plan.relaxation import H_MAX, RelaxedTables, Scratch, evaluate_in, new_scratch
from relplan.plan.thts.step import unpack
from relplan.sim.jit import njit
from relplan.sim.reference import EPS
from relplan.sim.step import StepTask, holds, is_dead_end, is_goal


class RiskTables(NamedTuple):
    """For each timer slot, the world rules its ``Terminate`` fact triggers (CSR), and the
    time relaxation that tells which ends the goal may come before."""

    on: np.ndarray  # (1,) bool: value the risk at all
    proven: np.ndarray  # (1,) bool: also test the outcomes with h_max (undeclared dead ends)
    ptr: np.ndarray  # (T + 1,) int64
    rules: np.ndarray  # (M,) int64
    words: np.ndarray  # (2, W) uint64 scratch: the ended state, one outcome applied
    timers: np.ndarray  # (T,) float64 scratch
    save_w: np.ndarray  # (W,) uint64 scratch: a state before a WAIT (init's resampling)
    save_t: np.ndarray  # (T,) float64
    q: np.ndarray  # (2, T) float64 scratch: each end's declared / proven dead-end chance
    clock_on: np.ndarray  # (1,) bool: ends after the goal's earliest time do not count
    clock: RelaxedTables  # the relaxation on the "time" metric (h_max: that earliest time)
    clock_scratch: Scratch


def risk_tables(
    st: StepTask,
    stand_in: RelaxedTables,
    on: bool = True,
    proven: bool = True,
    clock: RelaxedTables | None = None,
) -> RiskTables:
    """The rules each activity's end fires, from the step task's trigger tables (a rule
    triggered by a ``Terminate`` fact has that fact as its trigger bit). ``clock``: the
    task's relaxation on the "time" metric (None: no goal time is known and every end
    counts, whenever it comes; ``stand_in``, tables of the same type, then fills the slot)."""
    ptr = np.zeros(st.n_timers + 1, dtype=np.int64)
    rules: list[int] = []
    for s in range(st.n_timers):
        w, b = int(st.term_word[s]), st.term_bit[s]
        for r in range(st.n_world):
            if int(st.trig_word[r]) == w and st.trig_bit[r] == b:
                rules.append(r)
        ptr[s + 1] = len(rules)
    tables = clock if clock is not None else stand_in
    return RiskTables(
        on=np.array([on and len(rules) > 0]),
        proven=np.array([proven]),
        ptr=ptr,
        rules=np.array(rules, dtype=np.int64),
        words=np.zeros((2, st.n_words), dtype=np.uint64),
        timers=np.zeros(max(st.n_timers, 1)),
        save_w=np.zeros(st.n_words, dtype=np.uint64),
        save_t=np.zeros(max(st.n_timers, 1)),
        q=np.zeros((2, max(st.n_timers, 1))),
        clock_on=np.array([clock is not None]),
        clock=tables,
        clock_scratch=new_scratch(tables),
    )


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _outcome_p(thr, r, k):  # pragma: no cover - compiled
    """Probability of outcome ``k`` of world rule ``r`` (cumulative thresholds, +inf
    padded: outcome k is drawn for thr[k-1] <= u < thr[k])."""
    lo = 0.0 if k == 0 else thr[r, k - 1]
    hi = 1.0 if k >= thr.shape[1] or np.isinf(thr[r, k]) else thr[r, k]
    return hi - lo


@njit(cache=True, nogil=True, _nrt=False)
def dead_masses(
    rk, st, dead_tables, dead_scratch, words, timers, facts, ftimers, next_only, proven
):  # pragma: no cover - compiled
    """(P_ok, mass_declared, mass_proven, wait) of the state ``words``/``timers`` (see the
    module docstring); ``facts``/``ftimers`` are (F,) work rows for the h_max test. With
    ``next_only`` only the activities the next WAIT ends count (those with the least time
    left); ``wait`` is that time (inf: nothing runs). ``proven`` False: declared dead ends
    only (no h_max test, which costs a relaxation per outcome). Otherwise, with the clock
    tables, an end later than the goal's earliest time does not count (the module
    docstring's deadlines); that costs one h_max, only where some end is a dead end."""
    wait = np.inf
    for s in range(st.n_timers):
        if timers[s] > 0.0 and (words[st.timer_word[s]] & st.timer_bit[s]) != np.uint64(0):
            wait = min(wait, timers[s])
    w1, w2 = rk.words[0], rk.words[1]
    t2 = rk.timers
    T = st.n_timers
    any_q = False
    for s in range(T):
        rk.q[0, s] = 0.0
        rk.q[1, s] = 0.0
        if timers[s] <= 0.0 or (words[st.timer_word[s]] & st.timer_bit[s]) == np.uint64(0):
            continue
        if next_only and timers[s] - wait > EPS:
            continue
        if rk.ptr[s + 1] == rk.ptr[s]:
            continue
        for w in range(st.n_words):
            w1[w] = words[w]
        w1[st.term_word[s]] |= st.term_bit[s]
        keep_dec = 1.0  # chance that no rule of this end gives a declared / proven dead end
        keep_pro = 1.0
        for j in range(rk.ptr[s], rk.ptr[s + 1]):
            r = rk.rules[j]
            if not holds(st.world_pos, st.world_neg, r, w1):
                continue
            n = 1
            if st.world_random[r]:
                while n <= st.world_thr.shape[1] and np.isfinite(st.world_thr[r, n - 1]):
                    n += 1
            q_dec = 0.0
            q_pro = 0.0
            for k in range(n):
                e = st.world_eff0[r] + k
                for w in range(st.n_words):
                    w2[w] = (w1[w] & ~st.eff_del[e, w]) | st.eff_add[e, w]
                if is_goal(st, w2):
                    continue
                p = _outcome_p(st.world_thr, r, k) if n > 1 else 1.0
                if is_dead_end(st, w2):
                    q_dec += p
                    continue
                if not (proven and rk.proven[0]):
                    continue
                for x in range(T):
                    t2[x] = timers[x]
                t2[s] = 0.0
                for x in range(st.tdel_ptr[e], st.tdel_ptr[e + 1]):
                    t2[st.tdel[x]] = 0.0
                for x in range(st.st_ptr[e], st.st_ptr[e + 1]):
                    t2[st.st_slot[x]] = st.st_dur[x]
                unpack(st, w2, t2, facts, ftimers)
                if np.isinf(evaluate_in(dead_tables, dead_scratch, facts, ftimers, H_MAX)):
                    q_pro += p
            keep_dec *= 1.0 - q_dec
            keep_pro *= 1.0 - q_pro
        rk.q[0, s] = 1.0 - keep_dec
        rk.q[1, s] = 1.0 - keep_pro
        any_q = any_q or keep_dec * keep_pro < 1.0
    if not any_q:
        return 1.0, 0.0, 0.0, wait
    # an end the goal may come before (it ends later than the goal's earliest time in the
    # time relaxation, h_max: a lower bound) is a deadline the planner can beat, not a
    # risk it runs; the next WAIT's own ends always come first
    soonest = np.inf
    if not next_only and rk.clock_on[0]:
        unpack(st, words, timers, facts, ftimers)
        soonest = evaluate_in(rk.clock, rk.clock_scratch, facts, ftimers, H_MAX)
    ok = 1.0
    q_dec_all = 0.0
    q_pro_all = 0.0
    for s in range(T):
        q_dec_s = rk.q[0, s]
        q_pro_s = rk.q[1, s]
        q = 1.0 - (1.0 - q_dec_s) * (1.0 - q_pro_s)
        if q <= 0.0 or timers[s] > soonest + EPS:
            continue
        ok *= 1.0 - q
        q_dec_all += q_dec_s
        q_pro_all += q_pro_s
    lost = 1.0 - ok
    if lost <= 0.0:
        return 1.0, 0.0, 0.0, wait
    share = q_dec_all / (q_dec_all + q_pro_all)
    return ok, lost * share, lost * (1.0 - share), wait
