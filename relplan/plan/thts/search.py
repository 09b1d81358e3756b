"""The trial loop (numba ``njit``): descend from the root, evaluate the leaf, back up.

One **trial** (the budget unit, as one rollout in ``mc`` or one simulation in ``uct``):

1. From the root, in each decision node not yet solved: expand it if needed (one chance
   node per applicable decision), select a decision (:mod:`.select`), simulate it on the
   node's state (:mod:`.step`, the engine's semantics) and follow the child of the
   resulting state (outcome selection by sampling: each outcome is reached in
   proportion to its probability), creating it if it is new.
2. The trial stops at the first new decision node, or at a solved one. A new
   non-terminal leaf is evaluated by a random rollout to the end of the episode, or by
   ``depth`` random decisions plus ``γ^depth · V̂`` (``depth = 0``: ``V̂`` of the leaf
   itself), or, with heuristic initialisation (:mod:`.init`), by the best of its
   decisions' initial values.
3. The return is backed up along the path (:mod:`.backup`).

Trials run in **waves** of ``w``: a wave's trials descend one after the other, a virtual
visit per selection spreading them, and are backed up together once the heuristic values
they asked for are known (one batched call of a Python heuristic per wave, between
:func:`descend_wave` and :func:`finish_wave`). Without a Python heuristic nothing waits,
:func:`run_trials` runs the whole budget in one call and ``w = 1`` is sequential THTS.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from relplan.plan.thts.backup import backup_trial, loop_value
from relplan.plan.thts.compiled_h import learned_terms, queue_terms, relaxed_value, wait_risk
from relplan.plan.thts.init import CHAINING, INIT_HEURISTIC, KIND_LEAF, OK, init_node, push_entry
from relplan.plan.thts.select import MAXUCT, ucb1
from relplan.plan.thts.step import RUNNING, STUCK, copy_into, rollout, step_node
from relplan.plan.thts.tree import add_chance_nodes, add_node, find_child, key_hash, same_key
from relplan.sim.jit import njit
from relplan.sim.ref import ref_class
from relplan.sim.step import applicable_list, stream_key

FULL = 1  # status: the pools (or the entry queue) are full; grow and call again

# indices into the float parameter vector ``par``
(
    P_BACKUP,
    P_EXPLORATION,
    P_DEPTH,
    P_INIT,
    P_INIT_VISITS,
    P_HAS_H,
    P_SOLVE,
    P_LOOPS,
    P_INIT_SAMPLES,
    P_INIT_ENDS,
    P_GRID,
    P_MIX,
    P_PRIOR,
) = range(13)
N_PAR = 13


class Wave(NamedTuple):
    """Per-wave work arrays: the trials' paths and leaves, the heuristic's queue."""

    path_dn: np.ndarray  # (W, L) int64 decision nodes of each trial's path
    path_cn: np.ndarray  # (W, L) int64 the chance nodes taken
    path_len: np.ndarray  # (W,) int64
    leaf: np.ndarray  # (W,) int64 the decision node the trial stopped at
    val: np.ndarray  # (W,) float64 the leaf's value from the trial's own evaluation
    use_node: np.ndarray  # (W,) bool: take the leaf node's value instead
    e_words: np.ndarray  # (E, W) uint64 states queued for the heuristic
    e_timers: np.ndarray  # (E, T)
    e_time: np.ndarray  # (E,)
    e_steps: np.ndarray  # (E,) int64
    e_last: np.ndarray  # (E,) int64
    e_kind: np.ndarray  # (E,) int64 init.KIND_LEAF (ref: trial) or KIND_INIT (ref: chance node)
    e_ref: np.ndarray  # (E,) int64
    e_base: np.ndarray  # (E,) value = base + mult * V̂
    e_mult: np.ndarray  # (E,)
    n_e: np.ndarray  # (1,) int64 entries queued
    pend: np.ndarray  # (W + 1,) int64 nodes initialised in this wave
    n_pend: np.ndarray  # (1,) int64
    row_w: np.ndarray  # (2, W) uint64 scratch states
    row_t: np.ndarray  # (2, T)
    f_row: np.ndarray  # (F,) bool a state unpacked for the relaxation
    f_timers: np.ndarray  # (F,)
    idx: np.ndarray  # (D,) int64 applicable decisions
    trial: np.ndarray  # (1,) int64 trials started in this search (the next stream key)
    no_values: np.ndarray  # (1,) float64 finish_wave's values when nothing was queued
    seen_h: np.ndarray  # (K,) uint64 init_node: the states its samples ended in
    seen_v: np.ndarray  # (K,) float64 and their values
    seen_steps: np.ndarray  # (K,) int64


ref_class(Wave)


def make_wave(st, width: int, entries: int, samples: int = 1) -> Wave:
    """The work arrays for waves of ``width`` trials, ``entries`` heuristic queries and
    ``samples`` initialisation samples per decision on the
    :class:`~relplan.sim.step.StepTask` ``st``."""
    w, e = width, max(entries, 1)
    nw, nt, f, h = st.n_words, st.n_timers, st.n_facts, st.horizon
    return Wave(
        path_dn=np.zeros((w, h + 1), dtype=np.int64),
        path_cn=np.zeros((w, h + 1), dtype=np.int64),
        path_len=np.zeros(w, dtype=np.int64),
        leaf=np.zeros(w, dtype=np.int64),
        val=np.zeros(w),
        use_node=np.zeros(w, dtype=np.bool_),
        e_words=np.zeros((e, nw), dtype=np.uint64),
        e_timers=np.zeros((e, nt)),
        e_time=np.zeros(e),
        e_steps=np.zeros(e, dtype=np.int64),
        e_last=np.zeros(e, dtype=np.int64),
        e_kind=np.zeros(e, dtype=np.int64),
        e_ref=np.zeros(e, dtype=np.int64),
        e_base=np.zeros(e),
        e_mult=np.zeros(e),
        n_e=np.zeros(1, dtype=np.int64),
        pend=np.zeros(w + 1, dtype=np.int64),
        n_pend=np.zeros(1, dtype=np.int64),
        row_w=np.zeros((2, nw), dtype=np.uint64),
        row_t=np.zeros((2, nt)),
        f_row=np.zeros(max(f, 1), dtype=np.bool_),
        f_timers=np.zeros(max(f, 1)),
        idx=np.zeros(max(st.n_decisions, 1), dtype=np.int64),
        trial=np.zeros(1, dtype=np.int64),
        no_values=np.zeros(1),
        seen_h=np.zeros(max(samples, 1), dtype=np.uint64),
        seen_v=np.zeros(max(samples, 1)),
        seen_steps=np.full(max(samples, 1), -1, dtype=np.int64),
    )


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def descend(tree, st, root, i, wv, par, base, sc, rx, roll):  # pragma: no cover
    """Trial ``i`` of the wave, down to its leaf (the leaf is evaluated or queued), on
    stream key ``wv.trial`` of the family ``base``. ``roll`` is None when the search
    initialises new nodes from the heuristic and so never rolls out (numba then leaves the
    rollout out of the compiled code), else any integer."""
    D = st.n_decisions
    init = int(par[P_INIT]) == INIT_HEURISTIC
    if tree.size[0] + 1 > tree.n.size or tree.size[1] + 2 * D > tree.c_n.size:
        return FULL
    ks = int(par[P_INIT_SAMPLES])
    ends = par[P_INIT_ENDS] > 0
    if wv.n_e[0] + D * ks > wv.e_kind.size or wv.n_pend[0] + 1 > wv.pend.size:
        return FULL
    key = stream_key(base, wv.trial[0])
    wv.trial[0] += 1
    backup = int(par[P_BACKUP])
    iv = int(par[P_INIT_VISITS])
    loops = par[P_LOOPS] > 0
    grid = par[P_GRID]
    # a Python heuristic's weight beside a compiled relaxation (compiled_h.queue_terms);
    # negative: no Python heuristic, the relaxation's values are the search's own
    mix = par[P_MIX] if par[P_HAS_H] > 0 else -1.0
    # the trial's own state, carried down the path: with a timer grid (continuous
    # durations) a child stands for a cell of states and the trial goes on from the one it
    # drew, as uct's simulations do; with exact keys it is the child's state
    rw, rt = wv.row_w[0], wv.row_t[0]
    copy_into(rw, tree.words[root])
    copy_into(rt, tree.timers[root])
    now = tree.time[root]
    node = root
    length = 0
    wv.use_node[i] = True
    wv.val[i] = 0.0
    while True:
        if tree.solved[node] or tree.pending[node]:
            break
        if tree.cn0[node] < 0:
            if init:
                status = init_node(tree, st, node, wv, iv, ks, ends, key, sc, rx, mix)
                if status != OK:
                    return status
                break
            k = applicable_list(st, tree.words[node], wv.idx)
            if k == 0:
                tree.flag[node] = STUCK
                tree.solved[node] = True
                tree.v[node] = 0.0
                break
            add_chance_nodes(tree, node, wv.idx, k)
        t = tree.steps[node] + 1
        j = ucb1(tree, node, par[P_EXPLORATION], backup, backup == MAXUCT, key, t)
        tree.c_virtual[j] += 1
        a = tree.c_action[j]
        if a == 0 and st.has_wait and np.isnan(tree.c_dead[j]):
            # (from the trial's own state, which the node stands for)
            q, vd, _ = wait_risk(
                rx, st, rw, rt, wv.f_row, wv.f_timers, tree.steps[node], np.bool_(True)
            )
            tree.c_dead[j] = q
            tree.c_dead_v[j] = vd
        r, flag, dur, rnd = step_node(st, rw, rt, tree.steps[node], a, key, sc)
        if flag < 0:
            return CHAINING
        now += dur
        if tree.c_det[j] < 0:
            tree.c_det[j] = 0 if rnd else 1
        h = key_hash(rw, rt, grid)
        child = find_child(tree, j, h, rw, rt, grid)
        wv.path_dn[i, length] = node
        wv.path_cn[i, length] = j
        length += 1
        if child >= 0:
            tree.count[child] += 1
            # the mean reward of the cell's transitions (with exact keys r is the child's
            # own reward: this adds 0.0)
            tree.reward[child] += (r - tree.reward[child]) / tree.count[child]
            if tree.loop[child]:  # back where it was: valued by the parent, not searched
                wv.use_node[i] = False
                wv.val[i] = loop_value(tree, node, backup)
                node = child
                break
            node = child
            continue
        steps = tree.steps[node] + 1
        child = add_node(tree, rw, rt, now, steps, a, flag, h)
        tree.reward[child] = r
        tree.count[child] = 1
        tree.sibling[child] = tree.c_child[j]
        tree.c_child[j] = child
        parent = node
        node = child
        if flag != RUNNING:
            break
        # (a loop that pays, r > 0, would be worth r more each time round if valued by its
        # parent, with no horizon to stop it: such a child is searched like any other)
        if loops and r <= 0.0 and h == tree.hash[parent] and same_key(tree, parent, rw, rt, grid):
            tree.loop[node] = True
            wv.use_node[i] = False
            wv.val[i] = loop_value(tree, parent, backup)
            break
        depth = int(par[P_DEPTH])
        hv = 0.0
        if rx.code[0] >= 0:  # the compiled relaxation: dead-end label, or the leaf's value
            hv, dead = relaxed_value(rx, st, rw, rt, wv.f_row, wv.f_timers, steps)
            if dead:
                tree.solved[node] = True
                tree.v[node] = hv
                break
            if depth == 0 and not init and mix < 0.0:
                wv.use_node[i] = False
                wv.val[i] = hv
                break
        elif rx.risk.proven[0]:  # a Python heuristic's values: h_max's dead-end label
            dead, hv, _ = learned_terms(rx, st, rw, rt, wv.f_row, wv.f_timers, steps)
            if dead:
                tree.solved[node] = True
                tree.v[node] = hv
                break
        if init:
            status = init_node(tree, st, node, wv, iv, ks, ends, key, sc, rx, mix)
            if status != OK:
                return status
            break
        if roll is None:  # not reached: None comes with init (pruned when numba types it)
            break
        g, disc, rflag, taken, elapsed, last = rollout(st, rw, rt, steps, depth, key, sc, wv.idx)
        if rflag < 0:
            return CHAINING
        if rflag == RUNNING and rx.code[0] >= 0 and mix < 0.0:
            tail, _ = relaxed_value(rx, st, rw, rt, wv.f_row, wv.f_timers, steps + taken)
            g += disc * tail
        wv.use_node[i] = False
        wv.val[i] = g
        if rflag == RUNNING and par[P_HAS_H] > 0:
            # V̂ where the rollout stopped, its running activities' risk weighed (or the
            # dead-end value h_max proves there: nothing to ask), mixed with a relaxation's
            dead, hb, hm = queue_terms(rx, st, rw, rt, wv.f_row, wv.f_timers, steps + taken, mix)
            if dead:
                wv.val[i] = g + disc * hb
            else:
                push_entry(
                    wv,
                    rw,
                    rt,
                    now + elapsed,
                    steps + taken,
                    a if last < 0 else last,
                    KIND_LEAF,
                    i,
                    g + disc * hb,
                    disc * hm,
                )
        break
    wv.leaf[i] = node
    wv.path_len[i] = length
    return OK


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def descend_wave(tree, st, root, w, wv, par, base, sc, rx, roll):  # pragma: no cover
    """Up to ``w`` trials down to their leaves; returns (trials descended, status)."""
    wv.n_e[0] = 0
    wv.n_pend[0] = 0
    for i in range(w):
        status = descend(tree, st, root, i, wv, par, base, sc, rx, roll)
        if status != OK:
            return i, status
        if tree.solved[root]:
            return i + 1, OK
    return w, OK


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def finish_wave(tree, st, k, wv, values, par):  # pragma: no cover - compiled
    """Fill in the heuristic's ``values`` for the queued entries, then back up ``k`` trials."""
    gamma = st.gamma
    backup = int(par[P_BACKUP])
    solve = par[P_SOLVE] > 0
    for e in range(wv.n_e[0]):
        v = wv.e_base[e] + wv.e_mult[e] * values[e]
        if wv.e_kind[e] == KIND_LEAF:
            wv.val[wv.e_ref[e]] = v
        else:  # one of the decision's samples, weighted by 1 / samples (init_node)
            tree.c_init[wv.e_ref[e]] += v
    for p in range(wv.n_pend[0]):
        node = wv.pend[p]
        best = -np.inf
        for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
            if tree.c_init[j] > best:
                best = tree.c_init[j]
        tree.v[node] = best if best > -np.inf else 0.0
        tree.pending[node] = False
    for i in range(k):
        leaf = wv.leaf[i]
        if wv.use_node[i]:
            g = tree.v[leaf]
        else:
            g = wv.val[i]
            if tree.n[leaf] == 0:
                tree.v[leaf] = g
        tree.n[leaf] += 1
        backup_trial(
            tree,
            wv.path_dn[i],
            wv.path_cn[i],
            wv.path_len[i],
            leaf,
            g,
            backup,
            solve,
            gamma,
            int(par[P_PRIOR]),
        )


RUN = 0  # search()'s modes: the whole budget with no heuristic to wait for,
DESCEND = 1  # one wave down to its leaves (a Python heuristic then values the queue),
FINISH = 2  # that wave's backups once the values are in


# Compile structure (measured, docs/planners.md "Compile time"): every compiled function a
# Python caller enters is a module of its own into which numba links, re-optimises and
# generates machine code for everything it calls, and a function's cost grows with its
# arguments (the tree, the task, the wave and the relaxation are ~180 arrays). So the search
# has one entry point: descend (inlined into descend_wave) and finish_wave are inlined into
# search() once each, and the mode picks the default path's whole budget or a Python
# heuristic's half-waves. The step, the rollout, init_node and backup_trial are calls:
# compiled once and shared. (With run_trials, descend_wave and finish_wave as three
# entry points, a first default run compiled 83.2 s of CPU; see docs/planners.md.)
@njit(cache=True, nogil=True, _nrt=False)
def search(tree, st, root, n, w, wv, values, par, base, sc, rx, roll, mode):  # pragma: no cover
    """RUN: ``n`` trials in waves of ``w`` (``V̂ = 0`` at the end of truncated rollouts:
    nothing is queued without a heuristic); stops early once the root is solved. DESCEND:
    one wave of ``min(w, n)`` trials down to their leaves. FINISH: fill in the heuristic's
    ``values`` for the queued entries and back up the ``n`` trials of the wave just
    descended. ``roll``: None with heuristic initialisation (no rollout leaves; the
    rollout is then not compiled, as a first default run need not wait for it), else an
    integer. Returns (trials done, status)."""
    done = 0
    k = n
    status = OK
    while mode != RUN or (done < n and not tree.solved[root]):
        if mode != FINISH:
            m = min(w, n - done)
            k, status = descend_wave(tree, st, root, m, wv, par, base, sc, rx, roll)
        if mode != DESCEND:
            finish_wave(tree, st, k, wv, values, par)
        done += k
        if mode != RUN or status != OK:
            break
    return done, status
