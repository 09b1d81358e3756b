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
"""

from __future__ import annotations

import numpy as np

from relplan.plan.thts.compiled_h import relaxed_value
from relplan.plan.thts.step import RUNNING, STUCK, copy_into, step_node
from relplan.plan.thts.tree import add_chance_nodes
from relplan.sim.jit import njit
from relplan.sim.step import applicable_list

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


@njit(cache=True, nogil=True, _nrt=False)
def init_node(tree, st, node, wv, init_visits, key, sc, rx):  # pragma: no cover
    """Expand ``node`` and value one sampled successor per decision (all on the trial's
    stream ``key`` at the node's step counter: common random numbers across decisions):
    with the compiled relaxation heuristic ``rx`` at once, else queued for the Python
    heuristic."""
    c = applicable_list(st, tree.words[node], wv.idx)
    if c == 0:
        tree.flag[node] = STUCK
        tree.solved[node] = True
        tree.v[node] = 0.0
        return OK
    add_chance_nodes(tree, node, wv.idx, c)
    rw, rt = wv.row_w[1], wv.row_t[1]
    for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        copy_into(rw, tree.words[node])
        copy_into(rt, tree.timers[node])
        a = tree.c_action[j]
        r, flag, dur, rnd = step_node(st, rw, rt, tree.steps[node], a, key, sc)
        if flag < 0:
            return CHAINING
        tree.c_det[j] = 0 if rnd else 1
        tree.c_init_n[j] = init_visits
        tree.c_init[j] = r
        if flag == RUNNING and rx.code[0] >= 0:
            hv, _ = relaxed_value(rx, st, rw, rt, wv.f_row, wv.f_timers, tree.steps[node] + 1)
            tree.c_init[j] = r + st.gamma * hv
        elif flag == RUNNING:
            push_entry(
                wv,
                rw,
                rt,
                tree.time[node] + dur,
                tree.steps[node] + 1,
                a,
                KIND_INIT,
                j,
                r,
                st.gamma,
            )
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
