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
    V(s) = P_ok · V̂(s) + (1 - P_ok) · V_dead

``V_dead`` is what the WAIT that reveals the dead end pays (its step and time), then the
value of a dead end h_max proves (``value_of`` at h = inf: every decision to the horizon
and the dead-end cost), for declared dead ends as for proven ones. A declared dead end's
own reward (the episode ends: one step and the dead-end cost) would be worth about as
much as carrying on wherever the estimate of carrying on is near the step costs to the
horizon, a long instance (:func:`.compiled_h._dead_value`). The masses of the two kinds
are still told apart (a WAIT whose dead ends are all declared needs no h_max test).
The outcome's own chaining (rules reacting to it) is not followed, and an activity's own
length and the discount before its end are ignored: this values the risk, not the time.

**Avoidable ends.** An end that is a dead end *in the state as it is* may be harmless by
the time it comes: a storm (an activity running from the start) that wrecks every box
still on the ship, a dinner that ends the episode unless the dishes are done. Counting
such an end as if it came now would value every state as lost. So, away from the next
WAIT (where the end does come now and the mass is exact), an outcome counts only if it
is still fatal after everything else the relaxation can do before it: the closure of the
state without the activity (deletes ignored, the activity's own end excluded), with the
outcome applied on top, must leave the goal unreachable (h_max = inf; for a declared dead
end, the goal must not be in it). A van that breaks down with a parcel on board is
fatal however the others move; the storm is not, as long as the boxes can be lifted
first. The relaxation is optimistic here as everywhere: the time left before the end is
not weighed, and the WAIT that reaches it values the rest exactly.

**Ends at the same time.** Activities whose timers run out together end in the same WAIT,
and the world rules their ``Terminate`` facts trigger fire in the same round, their effects
merged (all deletes, then all adds: docs/semantics.md). A fire that collapses just as the
spray that puts it out ends is a dead end only if the spray fails: valued one end at a
time, the collapse looks certain. So where the next WAIT ends two or more activities with
rules, its mass is taken over their joint outcomes (each combination of the firing rules'
outcomes, merged as the engine merges them, with the product of their probabilities), up
to :data:`MAX_JOINT` combinations; past that, one end at a time as above.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from relplan.plan.relaxation import (
    H_MAX,
    RelaxedTables,
    Scratch,
    evaluate_in,
    explore,
    new_scratch,
    set_state,
)
from relplan.plan.thts.step import unpack
from relplan.sim.jit import njit
from relplan.sim.ref import ref_class
from relplan.sim.reference import EPS
from relplan.sim.step import StepTask, holds, is_dead_end, is_goal


class RiskTables(NamedTuple):
    """For each timer slot, the world rules its ``Terminate`` fact triggers (CSR)."""

    on: np.ndarray  # (1,) bool: value the risk at all
    proven: np.ndarray  # (1,) bool: also test the outcomes with h_max (undeclared dead ends)
    ptr: np.ndarray  # (T + 1,) int64
    rules: np.ndarray  # (M,) int64
    # (4, W) uint64 scratch: the ended state, one outcome applied, merged adds and deletes
    words: np.ndarray
    timers: np.ndarray  # (T,) float64 scratch
    save_w: np.ndarray  # (W,) uint64 scratch: a state before a WAIT (init's resampling)
    save_t: np.ndarray  # (T,) float64
    # the avoidable-end test (module docstring), on the dead-end relaxation's extended facts
    neg_of: np.ndarray  # (F,) int64: the not-fact of each task fact, -1: none
    run_of: np.ndarray  # (F,) int64: the running fact of each activity fact, -1: none
    joint: np.ndarray  # (3, R) int64 scratch: the rules ends at the same time fire, each
    # one's number of outcomes, and the effect row a combination chose for each
    # (E,) bool: the world-rule effect rows whose outcome random play showed fatal
    # (relplan.plan.fatal), valued as declared dead ends where no h_max test is made
    fatal: np.ndarray
    any_fatal: np.ndarray  # (1,) bool
    reach: np.ndarray  # (F_ext,) bool scratch: the closure
    queue: np.ndarray  # (F_ext,) int64 scratch
    unsat: np.ndarray  # (O,) int64 scratch
    # the goal's earliest time from a state, h_max on the "time" metric (init.py's samples
    # do not wait for a running activity that ends later: a deadline to beat)
    clock_on: np.ndarray  # (1,) bool
    clock: RelaxedTables
    clock_scratch: Scratch


ref_class(RiskTables)


def risk_tables(
    st: StepTask,
    dead: RelaxedTables | None = None,
    on: bool = True,
    proven: bool = True,
    clock: RelaxedTables | None = None,
) -> RiskTables:
    """The rules each activity's end fires, from the step task's trigger tables (a rule
    triggered by a ``Terminate`` fact has that fact as its trigger bit); ``dead``: the
    dead-end relaxation the avoidable-end test closes states on (None: risk off);
    ``clock``: the time relaxation (None: no goal time known; ``dead`` fills the slot).
    No outcome is known fatal (:func:`with_fatal` adds them)."""
    slot = clock if clock is not None else dead
    if slot is None:
        raise ValueError("risk_tables needs the dead-end or the clock relaxation")
    ptr = np.zeros(st.n_timers + 1, dtype=np.int64)
    rules: list[int] = []
    for s in range(st.n_timers):
        w, b = int(st.term_word[s]), st.term_bit[s]
        for r in range(st.n_world):
            if int(st.trig_word[r]) == w and st.trig_bit[r] == b:
                rules.append(r)
        ptr[s + 1] = len(rules)
    neg_of = np.full(max(st.n_facts, 1), -1, dtype=np.int64)
    run_of = np.full(max(st.n_facts, 1), -1, dtype=np.int64)
    n_ext, n_ops = 1, 1
    if dead is not None:
        n_ext, n_ops = dead.n_ext, max(dead.op_npre.shape[0], 1)
        nn = dead.neg_src.shape[0]
        neg_of[dead.neg_src] = dead.n_facts + np.arange(nn)
        run_of[dead.run_src] = dead.n_facts + nn + np.arange(dead.run_src.shape[0])
    return RiskTables(
        on=np.array([on and dead is not None and len(rules) > 0]),
        proven=np.array([proven]),
        ptr=ptr,
        rules=np.array(rules, dtype=np.int64),
        words=np.zeros((4, st.n_words), dtype=np.uint64),
        joint=np.zeros((3, max(st.n_world, 1)), dtype=np.int64),
        fatal=np.zeros(max(st.eff_add.shape[0], 1), dtype=np.bool_),
        any_fatal=np.array([False]),
        timers=np.zeros(max(st.n_timers, 1)),
        save_w=np.zeros(st.n_words, dtype=np.uint64),
        save_t=np.zeros(max(st.n_timers, 1)),
        neg_of=neg_of,
        run_of=run_of,
        reach=np.zeros(n_ext, dtype=np.bool_),
        queue=np.zeros(n_ext, dtype=np.int64),
        unsat=np.zeros(n_ops, dtype=np.int64),
        clock_on=np.array([clock is not None]),
        clock=slot,
        clock_scratch=new_scratch(slot),
    )


def with_fatal(rk: RiskTables, st: StepTask, fatal: frozenset[tuple[str, int, int]]) -> RiskTables:
    """``rk`` with the outcomes in ``fatal`` known fatal (:func:`relplan.plan.fatal.
    fatal_outcomes`): its world-rule ones are valued as declared dead ends where no h_max
    test is made."""
    rows = np.zeros_like(rk.fatal)
    for kind, r, k in fatal:
        if kind == "world":
            rows[st.world_eff0[r] + k] = True
    return rk._replace(fatal=rows, any_fatal=np.array([bool(rows.any())]))


def risk_off(slot: RelaxedTables) -> RiskTables:
    """Tables that value no risk (``on`` False), of the smallest shapes, for a search with
    no relaxation; ``slot`` fills the relaxation fields the compiled code is typed on."""
    return RiskTables(
        on=np.array([False]),
        proven=np.array([False]),
        ptr=np.zeros(1, dtype=np.int64),
        rules=np.zeros(0, dtype=np.int64),
        words=np.zeros((4, 1), dtype=np.uint64),
        joint=np.zeros((3, 1), dtype=np.int64),
        fatal=np.zeros(1, dtype=np.bool_),
        any_fatal=np.array([False]),
        timers=np.zeros(1),
        save_w=np.zeros(1, dtype=np.uint64),
        save_t=np.zeros(1),
        neg_of=np.full(1, -1, dtype=np.int64),
        run_of=np.full(1, -1, dtype=np.int64),
        reach=np.zeros(1, dtype=np.bool_),
        queue=np.zeros(1, dtype=np.int64),
        unsat=np.zeros(1, dtype=np.int64),
        clock_on=np.array([False]),
        clock=slot,
        clock_scratch=new_scratch(slot),
    )


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _n_outcomes(st, r):  # pragma: no cover - compiled
    """How many outcomes world rule ``r`` has (1 when it is not random)."""
    n = 1
    if st.world_random[r]:
        while n <= st.world_thr.shape[1] and np.isfinite(st.world_thr[r, n - 1]):
            n += 1
    return n


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _outcome_p(thr, r, k):  # pragma: no cover - compiled
    """Probability of outcome ``k`` of world rule ``r`` (cumulative thresholds, +inf
    padded: outcome k is drawn for thr[k-1] <= u < thr[k])."""
    lo = 0.0 if k == 0 else thr[r, k - 1]
    hi = 1.0 if k >= thr.shape[1] or np.isinf(thr[r, k]) else thr[r, k]
    return hi - lo


@njit(cache=True, nogil=True, _nrt=False)
def _close(t, reach, queue, unsat):  # pragma: no cover - compiled
    """``reach`` (extended facts) closed under the relaxation's operators, deletes ignored."""
    n = 0
    for f in range(t.n_ext):
        if reach[f]:
            queue[n] = f
            n += 1
    npre, add_ptr, add = t.op_npre, t.op_add_ptr, t.op_add
    use_ptr, use = t.fact_op_ptr, t.fact_op
    for o in range(npre.shape[0]):
        unsat[o] = npre[o]
    free = t.free_ops
    for i in range(free.shape[0]):
        o = free[i]
        for j in range(add_ptr[o], add_ptr[o + 1]):
            if not reach[add[j]]:
                reach[add[j]] = True
                queue[n] = add[j]
                n += 1
    head = 0
    while head < n:  # every fact is queued once
        f = queue[head]
        head += 1
        for k in range(use_ptr[f], use_ptr[f + 1]):
            o = use[k]
            unsat[o] -= 1
            if unsat[o] == 0:
                for j in range(add_ptr[o], add_ptr[o + 1]):
                    if not reach[add[j]]:
                        reach[add[j]] = True
                        queue[n] = add[j]
                        n += 1


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def _close_without(rk, st, dt, ds, words, timers, slot, facts, ftimers):  # pragma: no cover
    """``rk.reach``: what the relaxation ``dt`` reaches from the state without the
    activity of timer ``slot`` (its end excluded: only the outcome under test ends it)."""
    unpack(st, words, timers, facts, ftimers)
    a = st.timer_fact[slot]
    facts[a] = False
    ftimers[a] = 0.0
    set_state(dt, ds, facts, ftimers)
    for f in range(dt.n_ext):
        rk.reach[f] = ds.true0[f]
    _close(dt, rk.reach, rk.queue, rk.unsat)


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def _still_fatal(
    rk, st, dt, ds, words, timers, slot, facts, ftimers, e, declared, closed
):  # pragma: no cover - compiled
    """Whether outcome ``e`` (an effect row) of the end of timer ``slot``, applied on top
    of the closure without that activity (built into ``rk.reach`` unless ``closed`` says
    it is there already), still leaves the goal out of reach: h_max = inf, or for a
    declared dead end (which ends the episode there) the goal not already in the closure."""
    if not closed:
        _close_without(rk, st, dt, ds, words, timers, slot, facts, ftimers)
    true0 = ds.true0
    for f in range(dt.n_ext):
        true0[f] = rk.reach[f]
    for f in range(st.n_facts):
        w, b = f >> 6, np.uint64(1) << np.uint64(f & 63)
        if st.eff_add[e, w] & b:
            true0[f] = True
            if rk.neg_of[f] >= 0:
                true0[rk.neg_of[f]] = False
        elif st.eff_del[e, w] & b:
            true0[f] = False
            if rk.neg_of[f] >= 0:
                true0[rk.neg_of[f]] = True
            if rk.run_of[f] >= 0:
                true0[rk.run_of[f]] = False
    for x in range(st.st_ptr[e], st.st_ptr[e + 1]):
        a = st.timer_fact[st.st_slot[x]]
        if rk.run_of[a] >= 0:
            true0[rk.run_of[a]] = True
    if declared:
        for i in range(dt.goal.shape[0]):
            if not true0[dt.goal[i]]:
                return True
        return False
    return np.isinf(explore(dt, ds, ftimers, np.bool_(False)))


MAX_JOINT = 256  # joint outcomes of the ends of one WAIT valued exactly (module docstring)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _ends_next(st, words, timers, s, wait):  # pragma: no cover - compiled
    """Whether timer ``s`` runs and ends in the next WAIT (``wait``: its length)."""
    return (
        timers[s] > 0.0
        and (words[st.timer_word[s]] & st.timer_bit[s]) != np.uint64(0)
        and timers[s] - wait <= EPS
    )


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def _joint_masses(
    rk, st, dead_tables, dead_scratch, words, timers, facts, ftimers, wait, proven
):  # pragma: no cover - compiled
    """(P_ok, mass_declared, mass_proven) of the next WAIT from joint outcomes: the ends of
    every activity it ends together, the rules they fire merged as one round of chaining
    merges them (module docstring, "Ends at the same time"). P_ok < 0: more than
    :data:`MAX_JOINT` combinations, not valued here."""
    T = st.n_timers
    w1, w2, add_w, del_w = rk.words[0], rk.words[1], rk.words[2], rk.words[3]
    fire, nout, chose = rk.joint[0], rk.joint[1], rk.joint[2]
    t2 = rk.timers
    for w in range(st.n_words):
        w1[w] = words[w]
    for s in range(T):
        if _ends_next(st, words, timers, s, wait):
            w1[st.term_word[s]] |= st.term_bit[s]
    m = 0
    combos = 1
    for s in range(T):
        if not _ends_next(st, words, timers, s, wait):
            continue
        for j in range(rk.ptr[s], rk.ptr[s + 1]):
            r = rk.rules[j]
            if not holds(st.world_pos, st.world_neg, r, w1):
                continue
            n = _n_outcomes(st, r)
            fire[m] = r
            nout[m] = n
            m += 1
            combos *= n
            if combos > MAX_JOINT:
                return -1.0, 0.0, 0.0
    tested = proven and rk.proven[0]  # undeclared dead ends get an h_max test
    q_dec = 0.0
    q_pro = 0.0
    for c in range(combos):
        p = 1.0
        for w in range(st.n_words):
            add_w[w] = np.uint64(0)
            del_w[w] = np.uint64(0)
        x = c
        known = False  # some outcome of the combination is known fatal (used untested only)
        for i in range(m):  # combination c: one outcome of each firing rule (an odometer)
            k = x % nout[i]
            x //= nout[i]
            e = st.world_eff0[fire[i]] + k
            chose[i] = e
            known = known or (rk.fatal[e] and not tested)
            if nout[i] > 1:
                p *= _outcome_p(st.world_thr, fire[i], k)
            for w in range(st.n_words):
                add_w[w] |= st.eff_add[e, w]
                del_w[w] |= st.eff_del[e, w]
        for w in range(st.n_words):
            w2[w] = (w1[w] & ~del_w[w]) | add_w[w]
        if p <= 0.0 or is_goal(st, w2):
            continue
        declared = known or is_dead_end(st, w2)
        if not declared:
            if not tested:
                continue
            # the timers after the round: the ended ones and the deleted ones gone, the
            # started ones at their length (the longest, where two rules start one)
            for s in range(T):
                t2[s] = 0.0 if _ends_next(st, words, timers, s, wait) else timers[s]
            for i in range(m):
                e = chose[i]
                for y in range(st.tdel_ptr[e], st.tdel_ptr[e + 1]):
                    t2[st.tdel[y]] = 0.0
                for y in range(st.st_ptr[e], st.st_ptr[e + 1]):
                    t2[st.st_slot[y]] = 0.0
            for i in range(m):
                e = chose[i]
                for y in range(st.st_ptr[e], st.st_ptr[e + 1]):
                    t2[st.st_slot[y]] = max(t2[st.st_slot[y]], st.st_dur[y])
            unpack(st, w2, t2, facts, ftimers)
            if not np.isinf(evaluate_in(dead_tables, dead_scratch, facts, ftimers, H_MAX)):
                continue
        if declared:
            q_dec += p
        else:
            q_pro += p
    return max(1.0 - q_dec - q_pro, 0.0), q_dec, q_pro


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def dead_masses(
    rk, st, dead_tables, dead_scratch, words, timers, facts, ftimers, next_only, proven
):  # pragma: no cover - compiled
    """(P_ok, mass_declared, mass_proven, wait) of the state ``words``/``timers`` (see the
    module docstring); ``facts``/``ftimers`` are (F,) work rows for the h_max test. With
    ``next_only`` only the activities the next WAIT ends count (those with the least time
    left), and as they are; otherwise an end counts only if it is not avoidable (module
    docstring); ``wait`` is that time (inf: nothing runs). ``proven`` False: declared dead ends
    only (no h_max test, which costs a relaxation per outcome)."""
    wait = np.inf
    for s in range(st.n_timers):
        if timers[s] > 0.0 and (words[st.timer_word[s]] & st.timer_bit[s]) != np.uint64(0):
            wait = min(wait, timers[s])
    if next_only and np.isfinite(wait):
        ending = 0  # activities with rules that the next WAIT ends
        for s in range(st.n_timers):
            if rk.ptr[s + 1] > rk.ptr[s] and _ends_next(st, words, timers, s, wait):
                ending += 1
        if ending > 1:
            ok, q_dec, q_pro = _joint_masses(
                rk, st, dead_tables, dead_scratch, words, timers, facts, ftimers, wait, proven
            )
            if ok >= 0.0:
                return min(ok, 1.0), q_dec, q_pro, wait
    tested = proven and rk.proven[0]  # undeclared dead ends get an h_max test
    ok = 1.0
    q_dec_all = 0.0
    q_pro_all = 0.0
    w1, w2 = rk.words[0], rk.words[1]
    t2 = rk.timers
    T = st.n_timers
    for s in range(T):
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
        closed = np.bool_(False)  # the closure without this activity is built (avoidable ends)
        for j in range(rk.ptr[s], rk.ptr[s + 1]):
            r = rk.rules[j]
            if not holds(st.world_pos, st.world_neg, r, w1):
                continue
            n = _n_outcomes(st, r)
            q_dec = 0.0
            q_pro = 0.0
            for k in range(n):
                e = st.world_eff0[r] + k
                for w in range(st.n_words):
                    w2[w] = (w1[w] & ~st.eff_del[e, w]) | st.eff_add[e, w]
                if is_goal(st, w2):
                    continue
                p = _outcome_p(st.world_thr, r, k) if n > 1 else 1.0
                # an outcome known fatal (relplan.plan.fatal) stands in for the h_max test
                # where there is none; where there is, the state itself decides
                declared = (rk.fatal[e] and not tested) or is_dead_end(st, w2)
                if not declared:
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
                    if not np.isinf(evaluate_in(dead_tables, dead_scratch, facts, ftimers, H_MAX)):
                        continue
                # a dead end of the state as it is: at the next WAIT it comes now; elsewhere
                # it counts only if nothing done before it avoids it (module docstring)
                fatal = next_only or _still_fatal(
                    rk,
                    st,
                    dead_tables,
                    dead_scratch,
                    words,
                    timers,
                    s,
                    facts,
                    ftimers,
                    e,
                    declared,
                    closed,
                )
                closed = True  # (unused with next_only: no closure is wanted)
                if fatal and declared:
                    q_dec += p
                elif fatal:
                    q_pro += p
            keep_dec *= 1.0 - q_dec
            keep_pro *= 1.0 - q_pro
        q = 1.0 - keep_dec * keep_pro
        if q <= 0.0:
            continue
        q_dec_s = 1.0 - keep_dec
        q_pro_s = 1.0 - keep_pro
        ok *= 1.0 - q
        q_dec_all += q_dec_s
        q_pro_all += q_pro_s
    lost = 1.0 - ok
    if lost <= 0.0:
        return 1.0, 0.0, 0.0, wait
    share = q_dec_all / (q_dec_all + q_pro_all)
    return ok, lost * share, lost * (1.0 - share), wait
