"""Initialisation of a new decision node's decisions (PROST's heuristic initialisation).

With ``init="heuristic"`` a new decision node is expanded at once and each applicable
decision ``a`` is simulated once from it: ``Q₀(s, a) = r + γ V̂(s')`` (just ``r`` when ``s'``
ends the episode), counted as ``init_visits`` virtual visits in UCB1 and in the mean
backup, until real trials outweigh it (partial Bellman: until the decision has children
of its own). The leaf's value is ``max_a Q₀(s, a)``: no rollout. ``V̂`` comes from the
planner's heuristic in one batched call per wave, so the successor states are queued
(:class:`~relplan.plan.thts.search.Wave` entries) and the values filled in before the
wave's backups. With ``init="none"`` decisions start untried (uniform initialisation:
every decision is tried once before UCB1 compares them, as in ``uct``).

**Activities' ends** (``init_ends``, on by default): a decision that starts an activity
decides nothing yet, its outcome is drawn when the activity ends, by the world rules a
later WAIT fires; the relaxation behind ``V̂`` (the all-outcomes determinisation) takes
the best outcome for granted, so ``r + γ V̂(s')`` rates a start whose activity may break
something for good as high as a safe one, and the trials seldom get to the WAIT that
would tell (other decisions can always come first). The same holds for an activity
started earlier, whatever decision is valued: ``V̂`` is as blind to its risk. So the
sample goes on with WAITs (at most one per activity slot) until the activities it
started have ended, and those that were running and end before the goal can come (no
later than its earliest time from the node, h_max on the time relaxation; every one
without that relaxation), and ``Q₀`` is the return of the whole sample plus ``V̂`` of
where it ended: the first step of a durative decision is its start *and* its end, as the
first step of an instant one is its outcome. An activity already running that ends after
the goal's earliest time is a deadline (dinner at 8, say): the decisions after this one
may beat it, so the sample does not wait for it. Waiting until *no* activity ran, as it
did at first, valued every decision under a deadline as the dead end at the deadline's
end (an unseen kitchen: 0.40 of 30 episodes, 1.00 now; docs/planners.md).

**Risk** (``risk``, :mod:`.risk`): sampled ends see a risk of 0.2 once in five per
sample, and the max over a node's decisions then picks the decision whose samples missed
it. With the risk valued, the part of each WAIT's outcome that is known is counted
exactly instead: before a WAIT of the sample, ``q`` (the chance that the activities it
ends end in a declared dead end, or in an outcome known fatal: :mod:`relplan.plan.fatal`)
and their value ``V_dead`` come from the rules' probabilities; the sample adds
``q · V_dead``, goes on with weight ``1 - q``, and an end drawn as such a dead end is
redrawn (up to :data:`RETRIES` times), so the sample follows the rest of the
distribution. A WAIT valued as the decision itself does the same through its samples
that did not end in a dead end (and keeps ``q`` for :func:`.backup.chance_value`).

**Samples** (``init_samples`` K): a decision whose sample drew a random choice (its own
outcome, or a world rule's while its activities ended) is sampled K times and ``Q₀`` is
the mean; a deterministic one once. One sample sees a risk of 0.2 once in five; K = 8
miss it one time in six. Samples that end in the same state (by its hash) share one
evaluation of the compiled heuristic, so K costs simulated steps, not heuristic calls,
where a decision has few outcomes.
"""

from __future__ import annotations

import numpy as np

from relplan.plan.relaxation import H_MAX, evaluate_in
from relplan.plan.thts.compiled_h import queue_terms, relaxed_value, wait_risk
from relplan.plan.thts.step import DEAD_END, RUNNING, STUCK, copy_into, step_node, unpack
from relplan.plan.thts.tree import add_chance_nodes, state_hash
from relplan.sim.jit import njit
from relplan.sim.reference import EPS
from relplan.sim.step import applicable_list, stream_key

INIT_NONE = 0
INIT_HEURISTIC = 1
KIND_LEAF = 0  # entry kinds: a trial's truncated rollout tail, or an initialisation
KIND_INIT = 1
OK = 0
CHAINING = 2
RETRIES = 8  # redraws of an activity's end that came out a dead end (its known part)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def push_entry(wv, words, timers, time, steps, last, kind, ref, base, mult):  # pragma: no cover
    """Queue the state for the heuristic: value = base + mult · V̂(state)."""
    e = wv.n_e[0]
    wv.n_e[0] = e + 1
    copy_into(wv.e_words[e], words)
    copy_into(wv.e_timers[e], timers)
    wv.e_time[e] = time
    wv.e_steps[e] = steps
    wv.e_last[e] = last
    wv.e_kind[e] = kind
    wv.e_ref[e] = ref
    wv.e_base[e] = base
    wv.e_mult[e] = mult


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def any_running(timers):  # pragma: no cover - compiled
    """An activity runs in the state (a timer slot is set)."""
    for s in range(timers.size):
        if timers[s] > 0.0:
            return True
    return False


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def waits_for(timers, before, elapsed, soonest):  # pragma: no cover - compiled
    """An activity the sample waits for still runs: one the sample started (a timer slot
    that is set and was not running in the node's state ``before``, or ran out and was set
    again: more time left than it had then, less the ``elapsed`` time), or one that was
    running and ends no later than ``soonest``, the goal's earliest time from the node."""
    for s in range(timers.size):
        if timers[s] > 0.0 and (
            timers[s] > before[s] - elapsed + EPS or before[s] <= soonest + EPS
        ):
            return True
    return False


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def init_node(tree, st, node, wv, init_visits, samples, ends, key, sc, rx, mix):  # pragma: no cover
    """Expand ``node`` and value sampled successors of each decision (``samples`` of a
    random one; with ``ends`` each runs on until the activities it waits for have ended,
    :func:`waits_for`): with the compiled
    relaxation heuristic ``rx`` at once (``mix < 0``: no Python heuristic), else queued
    for the Python heuristic, mixed with ``rx``'s value when it has one (``mix`` the
    Python value's weight; :func:`.compiled_h.queue_terms`). Sample
    ``k`` draws from key ``k`` of the family ``key`` (the trial's key), from the node's step
    counter on: the samples differ, the decisions share them (common random numbers)."""
    c = applicable_list(st, tree.words[node], wv.idx)
    if c == 0:
        tree.flag[node] = STUCK
        tree.solved[node] = True
        tree.v[node] = 0.0
        return OK
    add_chance_nodes(tree, node, wv.idx, c)
    rw, rt = wv.row_w[1], wv.row_t[1]
    gamma = st.gamma
    cap = st.n_timers + 1  # WAITs of one sample: every activity slot can end once
    seen_h, seen_v, seen_steps = wv.seen_h, wv.seen_v, wv.seen_steps  # (samples,) each
    # the goal's earliest time from the node (h_max on the time relaxation; inf without
    # it): an activity already running that ends later is a deadline the decisions below
    # may beat, not an outcome to wait for
    soonest = np.inf
    if ends and st.has_wait and rx.risk.clock_on[0] and any_running(tree.timers[node]):
        unpack(st, tree.words[node], tree.timers[node], wv.f_row, wv.f_timers)
        soonest = evaluate_in(rx.risk.clock, rx.risk.clock_scratch, wv.f_row, wv.f_timers, H_MAX)
    for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        a = tree.c_action[j]
        e0 = wv.n_e[0]
        total = 0.0
        k = 0
        q = 0.0  # a WAIT's known dead-end mass (backup.chance_value), its samples' rest
        if a == 0 and st.has_wait and (rx.code[0] >= 0 or rx.risk.on[0]):
            q, vd, _ = wait_risk(
                rx,
                st,
                tree.words[node],
                tree.timers[node],
                wv.f_row,
                wv.f_timers,
                tree.steps[node],
                np.bool_(True),
            )
            tree.c_dead[j] = q
            tree.c_dead_v[j] = vd
        rest = 0.0
        k_rest = 0
        k_queued = 0  # samples queued for the Python heuristic (none of them dead ends)
        for m in range(samples):
            seen_steps[m] = -1
        while k < samples:
            copy_into(rw, tree.words[node])
            copy_into(rt, tree.timers[node])
            steps = tree.steps[node]
            sk = stream_key(key, k)
            r, flag, dur, rnd = step_node(st, rw, rt, steps, a, sk, sc)
            if flag < 0:
                return CHAINING
            if k == 0:
                tree.c_det[j] = 0 if rnd else 1
            g, disc, elapsed, last, drawn = r, gamma, dur, a, rnd
            steps += 1
            if ends and st.has_wait:
                waits = 0
                while (
                    flag == RUNNING
                    and waits < cap
                    and waits_for(rt, tree.timers[node], elapsed, soonest)
                ):
                    waits += 1
                    # declared dead ends and outcomes known fatal only: an h_max test per
                    # outcome in every sample is too dear; other undeclared ones are valued
                    # at the sample's end
                    qw, vw, _ = wait_risk(
                        rx, st, rw, rt, wv.f_row, wv.f_timers, steps, np.bool_(False)
                    )
                    if qw > 0.0:
                        copy_into(rx.risk.save_w, rw)
                        copy_into(rx.risk.save_t, rt)
                    r, flag, dur, rnd = step_node(st, rw, rt, steps, np.int64(0), sk, sc)
                    if flag < 0:
                        return CHAINING
                    if 0.0 < qw < 1.0:
                        # the dead-end part of this end is known: count it exactly, and go
                        # on with a draw of the rest (redrawn while it is a dead end)
                        tries = 0
                        while tries < RETRIES and _counted_dead(rx, st, rw, rt, flag, wv):
                            tries += 1
                            copy_into(rw, rx.risk.save_w)
                            copy_into(rt, rx.risk.save_t)
                            r, flag, dur, rnd = step_node(
                                st, rw, rt, steps, np.int64(0), stream_key(sk, tries), sc
                            )
                            if flag < 0:
                                return CHAINING
                        g += disc * qw * vw
                        disc *= 1.0 - qw
                    g += disc * r
                    disc *= gamma
                    elapsed += dur
                    last = 0
                    drawn = drawn or rnd
                    steps += 1
            if flag == RUNNING and rx.code[0] >= 0 and mix < 0.0:
                h = state_hash(rw, rt)
                hv = np.nan
                for m in range(k):  # samples that ended in the same state share V̂
                    if seen_h[m] == h and seen_steps[m] == steps:
                        hv = seen_v[m]
                        break
                dead = False
                if np.isnan(hv):
                    hv, dead = relaxed_value(rx, st, rw, rt, wv.f_row, wv.f_timers, steps)
                seen_h[k], seen_v[k], seen_steps[k] = h, hv, steps
                total += g + disc * hv
                if not dead:
                    rest += g + disc * hv
                    k_rest += 1
            elif flag == RUNNING:
                dead, hb, hm = queue_terms(rx, st, rw, rt, wv.f_row, wv.f_timers, steps, mix)
                if dead:  # h_max proves it: the dead-end value, V̂ not asked
                    total += g + disc * hb
                else:
                    t = tree.time[node] + elapsed
                    push_entry(wv, rw, rt, t, steps, last, KIND_INIT, j, g + disc * hb, disc * hm)
                    k_queued += 1
            else:
                total += g
                if flag != DEAD_END:
                    rest += g
                    k_rest += 1
            k += 1
            if not drawn:
                break
        tree.c_init_n[j] = init_visits
        tree.c_init[j] = total / k  # the queued samples add their share in finish_wave
        if q > 0.0 and k_queued > 0:
            # the WAIT's known part, and its live samples' mean, the queued ones included
            share = (1.0 - q) / (k_rest + k_queued)
            tree.c_init[j] = q * tree.c_dead_v[j] + share * rest
            for e in range(e0, wv.n_e[0]):
                wv.e_base[e] *= share
                wv.e_mult[e] *= share
        else:
            if q > 0.0:
                tree.c_init[j] = q * tree.c_dead_v[j] + (1.0 - q) * (
                    rest / k_rest if k_rest > 0 else tree.c_init[j]
                )
            for e in range(e0, wv.n_e[0]):
                wv.e_base[e] /= k
                wv.e_mult[e] /= k
    if rx.code[0] >= 0 and mix < 0.0:  # valued already: the node's value is its best decision's
        best = -np.inf
        for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
            best = max(best, tree.c_init[j])
        tree.v[node] = best
        return OK
    tree.pending[node] = True
    p = wv.n_pend[0]
    wv.pend[p] = node
    wv.n_pend[0] = p + 1
    return OK


@njit(cache=True, nogil=True, _nrt=False)
def _counted_dead(rx, st, rw, rt, flag, wv):  # pragma: no cover - compiled
    """Whether a sample's draw at a WAIT is a dead end whose mass the risk counted already:
    a declared one (the engine says so), or, where outcomes are known fatal
    (:mod:`relplan.plan.fatal`), a state h_max proves dead (only tested then)."""
    if flag == DEAD_END:
        return True
    if flag != RUNNING or not rx.risk.any_fatal[0]:
        return False
    unpack(st, rw, rt, wv.f_row, wv.f_timers)
    return np.isinf(evaluate_in(rx.dead_tables, rx.dead_scratch, wv.f_row, wv.f_timers, H_MAX))
