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
would tell (other decisions can always come first). The same holds for
every state with an activity running, whatever decision is valued there: ``V̂`` is as
blind to the risk of an activity started earlier. So the sample goes on with WAITs until
no activity runs (at most one WAIT per activity slot), and ``Q₀`` is the return of the
whole sample plus ``V̂`` of where it ended: the first step of a durative decision is its
start *and* its end, as the first step of an instant one is its outcome.

**Samples** (``init_samples`` K): a decision whose sample drew a random choice (its own
outcome, or a world rule's while its activities ended) is sampled K times and ``Q₀`` is
the mean; a deterministic one once. One sample sees a risk of 0.2 once in five; K = 8
miss it one time in six. Samples that end in the same state (by its hash) share one
evaluation of the compiled heuristic, so K costs simulated steps, not heuristic calls,
where a decision has few outcomes.
"""

from __future__ import annotations

import numpy as np

from relplan.plan.thts.compiled_h import relaxed_value
from relplan.plan.thts.step import RUNNING, STUCK, copy_into, step_node
from relplan.plan.thts.tree import add_chance_nodes, state_hash
from relplan.sim.jit import njit
from relplan.sim.step import applicable_list, stream_key

INIT_NONE = 0
INIT_HEURISTIC = 1
KIND_LEAF = 0  # entry kinds: a trial's truncated rollout tail, or an initialisation
KIND_INIT = 1
OK = 0
CHAINING = 2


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


@njit(cache=True, nogil=True, _nrt=False)
def init_node(tree, st, node, wv, init_visits, samples, ends, key, sc, rx):  # pragma: no cover
    """Expand ``node`` and value sampled successors of each decision (``samples`` of a
    random one; with ``ends`` each runs on until no activity runs): with the compiled
    relaxation heuristic ``rx`` at once, else queued for the Python heuristic. Sample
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
    for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        a = tree.c_action[j]
        e0 = wv.n_e[0]
        total = 0.0
        k = 0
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
                while flag == RUNNING and waits < cap and any_running(rt):
                    waits += 1
                    r, flag, dur, rnd = step_node(st, rw, rt, steps, 0, sk, sc)
                    if flag < 0:
                        return CHAINING
                    g += disc * r
                    disc *= gamma
                    elapsed += dur
                    last = 0
                    drawn = drawn or rnd
                    steps += 1
            if flag == RUNNING and rx.code[0] >= 0:
                h = state_hash(rw, rt)
                hv = np.nan
                for m in range(k):  # samples that ended in the same state share V̂
                    if seen_h[m] == h and seen_steps[m] == steps:
                        hv = seen_v[m]
                        break
                if np.isnan(hv):
                    hv, _ = relaxed_value(rx, st, rw, rt, wv.f_row, wv.f_timers, steps)
                seen_h[k], seen_v[k], seen_steps[k] = h, hv, steps
                total += g + disc * hv
            elif flag == RUNNING:
                t = tree.time[node] + elapsed
                push_entry(wv, rw, rt, t, steps, last, KIND_INIT, j, g, disc)
            else:
                total += g
            k += 1
            if not drawn:
                break
        tree.c_init_n[j] = init_visits
        tree.c_init[j] = total / k  # the queued samples add their share in finish_wave
        for e in range(e0, wv.n_e[0]):
            wv.e_base[e] /= k
            wv.e_mult[e] /= k
    if rx.code[0] >= 0:  # valued already: the node's value is its best decision's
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
