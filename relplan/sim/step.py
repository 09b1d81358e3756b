"""The compiled per-state step: one state as uint64 bit words, one decision at a time.

This is the core of the compiled engine (:mod:`relplan.sim.kernel` runs batches of
episodes and rollouts with it) and the API other compiled code builds on (the tree
search, :mod:`relplan.plan.thts`). Everything below ``# -- compiled`` is an ``@njit`` function that
other ``@njit`` code can call; without numba they are plain Python with the same results.

**The task**: :func:`step_task` turns a :class:`~relplan.sim.engine.FastEngine` (built
once per grounded task) into a :class:`StepTask`, a NamedTuple of flat arrays:

* facts are bits of ``W = ceil(F / 64)`` uint64 words (fact ``f``: word ``f >> 6``, bit
  ``f & 63``); every conjunction (decision and world-rule preconditions, goal, dead ends,
  reward terms) is a pair of (C, W) masks, and holds when ``words & pos == pos`` and
  ``words & neg == 0`` word by word;
* effects are (E, W) delete and add masks (starts included in the adds) plus CSR lists
  of the timer slots they clear and start;
* running activities have a timer **slot** each (``T`` = the facts that can carry a timer,
  ``StepTask.timer_fact``), so a state is ``words`` (W,) uint64 and ``timers`` (T,) float64.

**A state**: :func:`encode` / :func:`decode` convert between a
:class:`~relplan.sim.batch.BatchState`'s (B, F) bool facts and (B, F) timers and the
(B, W) words and (B, T) timers; :func:`initial` gives the start state before chaining.

**The step API** (compiled; ``st`` a StepTask, ``sc = scratch(st)`` one per thread):

* ``applicable_list(st, words, idx) -> n``: the applicable decisions in index order
  (WAIT included when enabled) written to ``idx[:n]`` (int64, length ``st.n_decisions``);
* ``holds(pos, neg, c, words)``, ``is_goal(st, words)``, ``is_dead_end(st, words)``;
* ``step(st, words, timers, d, key, t, sc) -> (reward, duration, status)``: take decision
  ``d`` in place (the caller makes sure it is applicable), chain the world rules, score;
  ``key`` is the row's stream key and ``t`` its step counter *after* the decision
  (``steps + 1``); ``status`` is :data:`LIVE`, :data:`SUCCESS`, :data:`DEAD_END`,
  :data:`HORIZON` (``t`` reached the horizon) or :data:`CHAINING` (world rules did not
  reach a fixpoint within ``max_chaining`` rounds; ``sc.last_round[r]`` is the round rule
  ``r`` last fired in, ``sc.rounds[0]`` the round it stopped at; the state is then
  undefined);
* ``start(st, words, timers, key, sc) -> status``: the start state (``initial`` plus its
  chaining, with ``t = 0``);
* ``draw(key, t, slot)``: the stream's uniform (:mod:`relplan.sim.streams`);
  ``stream_key(base, i)``: key ``i`` of the family ``base``;
  ``policy_choice(st, words, idx, key, t) -> d``: the random policy's decision (slot 0),
  -1 when nothing is applicable.

The semantics are docs/semantics.md's, step for step as :mod:`relplan.sim.engine` does them
(same outcome thresholds, same order of deletes, timer clears, adds and starts, same
floating-point operations), so with the same streams the three simulators agree bit for
bit (``tests/sim/test_step.py``, ``tests/sim/test_kernel.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from relplan.ground.durations import DISCRETE, UNIFORM
from relplan.ground.durations import encode as encode_durations
from relplan.sim.engine import FastEngine
from relplan.sim.jit import HAVE_NUMBA as HAVE_NUMBA
from relplan.sim.jit import njit
from relplan.sim.reference import EPS, IDLE_WAIT
from relplan.sim.streams import (
    GOLDEN,
    MIX1,
    MIX2,
    PHASE_SHIFT,
    SLOT_LENGTH0,
    SLOT_OUTCOME,
    SLOT_POLICY,
    SLOT_ROUND0,
)

LIVE = 0
SUCCESS = 1
DEAD_END = 2
HORIZON = 3
CHAINING = 4


class StepTask(NamedTuple):
    """A grounded task as bit masks and flat arrays (see the module docstring)."""

    n_facts: int
    n_words: int
    n_decisions: int
    n_world: int
    n_timers: int
    has_wait: bool
    max_chaining: int
    horizon: int
    step_cost: float
    time_cost: float
    goal_reward: float
    dead_end_cost: float
    gamma: float
    dec_pos: np.ndarray  # (D, W) uint64
    dec_neg: np.ndarray
    world_pos: np.ndarray  # (R, W)
    world_neg: np.ndarray
    cond_pos: np.ndarray  # (C, W): goal (when reachable), dead ends, reward terms
    cond_neg: np.ndarray
    goal_col: int  # -1: the goal is unreachable
    dead_lo: int
    dead_hi: int
    term_lo: np.ndarray  # per reward term, the range of its conditions
    term_hi: np.ndarray
    term_value: np.ndarray
    eff_del: np.ndarray  # (E, W) facts deleted
    eff_add: np.ndarray  # (E, W) facts added or started
    tdel_ptr: np.ndarray  # (E + 1,) CSR: timer slots cleared (deleted timer facts)
    tdel: np.ndarray
    st_ptr: np.ndarray  # (E + 1,) CSR: timer slots started, with their durations
    st_slot: np.ndarray
    st_dur: np.ndarray
    dec_eff0: np.ndarray  # first effect row of each decision
    world_eff0: np.ndarray
    dec_thr: np.ndarray  # (D, k) cumulative outcome probabilities, +inf padded
    world_thr: np.ndarray
    world_random: np.ndarray  # (R,) bool: the rule has more than one outcome
    # a positive literal of each world rule (its trigger; bit 0: the rule has none): a rule
    # whose trigger is absent cannot fire, and a state with none of the triggers fires none
    trig_word: np.ndarray  # (R,) int64
    trig_bit: np.ndarray  # (R,) uint64
    trig_mask: np.ndarray  # (W,) uint64, every trigger
    untriggered: int  # world rules without a positive literal (checked every round)
    timer_word: np.ndarray  # (T,) word and bit of each slot's activity fact
    timer_bit: np.ndarray
    term_word: np.ndarray  # (T,) word and bit of each slot's Terminate fact
    term_bit: np.ndarray
    timer_fact: np.ndarray  # (T,) the fact of each slot
    init_words: np.ndarray  # (W,) the start facts (before chaining)
    init_timers: np.ndarray  # (T,)
    # random durations (relplan.ground.durations.encode): the distribution of each start
    # (-1: its st_dur is the fixed length) and of each start-state timer
    has_random: bool
    st_dist: np.ndarray  # (len(st_slot),) int64
    init_dist: np.ndarray  # (T,) int64
    dist_family: np.ndarray  # (K,) int64
    dist_a: np.ndarray  # (K,) float64
    dist_b: np.ndarray
    dist_values: np.ndarray  # (V,) float64
    dist_cum: np.ndarray


class Scratch(NamedTuple):
    """Per-thread work arrays of :func:`step` (make one with :func:`scratch`)."""

    fire: np.ndarray  # (R,) effect rows of the rules firing in a round
    last_round: np.ndarray  # (R,) the round each rule last fired in
    tbuf: np.ndarray  # (T,) timers before a round
    wbuf: np.ndarray  # (W,) words before a round
    rounds: np.ndarray  # (1,) the round chaining stopped at


def _masks(conjs, n_words: int) -> tuple[np.ndarray, np.ndarray]:
    pos = np.zeros((max(len(conjs), 0), n_words), dtype=np.uint64)
    neg = np.zeros_like(pos)
    for c, (p, n) in enumerate(conjs):
        for f in set(p):
            pos[c, f >> 6] |= np.uint64(1 << (f & 63))
        for f in set(n):
            neg[c, f >> 6] |= np.uint64(1 << (f & 63))
    return pos, neg


def _bits(facts, n_words: int) -> np.ndarray:
    out = np.zeros(n_words, dtype=np.uint64)
    for f in facts:
        out[f >> 6] |= np.uint64(1 << (int(f) & 63))
    return out


def step_task(engine: FastEngine) -> StepTask:
    """The :class:`StepTask` of the engine's task, from the engine's own tables."""
    task = engine.task
    o = task.options
    F = int(task.n_facts)
    W = max(1, (F + 63) // 64)
    conds: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
    if task.goal_reachable:
        conds.append((task.goal.pos, task.goal.neg))
    dead_lo = len(conds)
    conds += [(c.pos, c.neg) for c in task.deadends]
    dead_hi = len(conds)
    term_lo, term_hi, term_value = [], [], []
    for term in task.reward_terms:
        term_lo.append(len(conds))
        conds += [(c.pos, c.neg) for c in term.conjunctions]
        term_hi.append(len(conds))
        term_value.append(float(term.value))
    assert engine.goal_col == (0 if task.goal_reachable else -1)
    assert engine.dead_cols == slice(dead_lo, dead_hi)
    dec_pos, dec_neg = _masks([(d.pre_pos, d.pre_neg) for d in task.decisions], W)
    world_pos, world_neg = _masks([(r.pre_pos, r.pre_neg) for r in task.world_rules], W)
    cond_pos, cond_neg = _masks(conds, W)

    timer_cols = [int(f) for f in engine.timer_cols]
    slot_of = {f: i for i, f in enumerate(timer_cols)}
    eff = engine.effects
    seg_d, seg_t, seg_a, seg_s = eff.segments
    n_eff = eff.idx.shape[0]
    eff_del = np.zeros((n_eff, W), dtype=np.uint64)
    eff_add = np.zeros((n_eff, W), dtype=np.uint64)
    tdel_ptr = np.zeros(n_eff + 1, dtype=np.int64)
    st_ptr = np.zeros(n_eff + 1, dtype=np.int64)
    tdel: list[int] = []
    st_slot: list[int] = []
    st_dur: list[float] = []
    st_dist: list[int] = []
    for e in range(n_eff):
        ok, idx = eff.ok[e], eff.idx[e]
        eff_del[e] = _bits(idx[seg_d][ok[seg_d]], W)
        eff_add[e] = _bits(idx[seg_a][ok[seg_a]], W)
        tdel.extend(slot_of[int(f)] for f in idx[seg_t][ok[seg_t]])
        tdel_ptr[e + 1] = len(tdel)
        starts = idx[seg_s][ok[seg_s]]
        durs = eff.st_dur[e][ok[seg_s]]
        st_slot.extend(slot_of[int(f)] for f in starts)
        st_dur.extend(float(d) for d in durs)
        st_dist.extend(int(k) for k in eff.st_dist[e][ok[seg_s]])
        st_ptr[e + 1] = len(st_slot)
    tf = np.array(timer_cols, dtype=np.int64)
    term = np.asarray(engine.term_of, dtype=np.int64)
    init_timers = np.asarray(engine.init_timers, dtype=np.float64)[tf] if tf.size else np.zeros(0)
    # one distribution table for the effects' starts and the start state's timers
    dists = list(eff.dists)
    number = {d: k for k, d in enumerate(dists)}
    init_dist = np.full(len(timer_cols), -1, dtype=np.int64)
    for f, d in task.init_random:
        init_dist[slot_of[f]] = number.setdefault(d, len(dists))
        if len(number) > len(dists):
            dists.append(d)
    enc = encode_durations(dists)
    R = len(task.world_rules)
    # triggers: a Terminate fact when the rule has one (true for one step only), else its
    # first positive literal
    ends = set(task.terminates.values())
    trig_word = np.zeros(R, dtype=np.int64)
    trig_bit = np.zeros(R, dtype=np.uint64)
    trig_mask = np.zeros(W, dtype=np.uint64)
    untriggered = 0
    for r in task.world_rules:
        pos = sorted(set(r.pre_pos) - set(r.pre_neg))
        if not pos or set(r.pre_pos) & set(r.pre_neg):
            untriggered += 1  # (a contradictory rule never fires; it is checked anyway)
            continue
        f = next((x for x in pos if x in ends), pos[0])
        trig_word[r.index] = f >> 6
        trig_bit[r.index] = np.uint64(1 << (f & 63))
        trig_mask[f >> 6] |= np.uint64(1 << (f & 63))
    return StepTask(
        n_facts=F,
        n_words=W,
        n_decisions=int(task.n_decisions),
        n_world=R,
        n_timers=len(timer_cols),
        has_wait=bool(engine.has_wait),
        max_chaining=int(o.max_chaining),
        horizon=int(o.horizon),
        step_cost=float(o.step_cost),
        time_cost=float(o.time_cost),
        goal_reward=float(o.goal_reward),
        dead_end_cost=float(o.dead_end_cost),
        gamma=float(o.discount),
        dec_pos=dec_pos,
        dec_neg=dec_neg,
        world_pos=world_pos,
        world_neg=world_neg,
        cond_pos=cond_pos,
        cond_neg=cond_neg,
        goal_col=0 if task.goal_reachable else -1,
        dead_lo=dead_lo,
        dead_hi=dead_hi,
        term_lo=np.array(term_lo, dtype=np.int64),
        term_hi=np.array(term_hi, dtype=np.int64),
        term_value=np.array(term_value, dtype=np.float64),
        eff_del=eff_del,
        eff_add=eff_add,
        tdel_ptr=tdel_ptr,
        tdel=np.array(tdel, dtype=np.int64),
        st_ptr=st_ptr,
        st_slot=np.array(st_slot, dtype=np.int64),
        st_dur=np.array(st_dur, dtype=np.float64),
        dec_eff0=np.ascontiguousarray(engine.dec_eff0, dtype=np.int64),
        world_eff0=np.ascontiguousarray(engine.world_eff0, dtype=np.int64),
        dec_thr=np.ascontiguousarray(engine.dec_thr, dtype=np.float64),
        world_thr=np.ascontiguousarray(engine.world_thr, dtype=np.float64),
        world_random=np.array(
            [
                engine.world_thr.shape[1] > 0 and np.isfinite(engine.world_thr[r, 0])
                for r in range(R)
            ],
            dtype=np.bool_,
        ),
        trig_word=trig_word,
        trig_bit=trig_bit,
        trig_mask=trig_mask,
        untriggered=untriggered,
        timer_word=(tf >> 6).astype(np.int64),
        timer_bit=np.array([1 << (f & 63) for f in timer_cols], dtype=np.uint64),
        term_word=(term >> 6).astype(np.int64),
        term_bit=np.array([1 << (int(f) & 63) for f in term], dtype=np.uint64),
        timer_fact=tf,
        init_words=_bits(np.flatnonzero(engine.init_facts), W),
        init_timers=np.ascontiguousarray(init_timers, dtype=np.float64),
        has_random=bool(dists),
        st_dist=np.array(st_dist, dtype=np.int64),
        init_dist=init_dist,
        dist_family=enc.family,
        dist_a=enc.a,
        dist_b=enc.b,
        dist_values=enc.values,
        dist_cum=enc.cum,
    )


def encode(st: StepTask, facts: np.ndarray, timers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, F) bool facts and (B, F) timers -> (B, W) uint64 words and (B, T) timers."""
    b = facts.shape[0]
    packed = np.packbits(np.asarray(facts, dtype=np.bool_), axis=1, bitorder="little")
    buf = np.zeros((b, st.n_words * 8), dtype=np.uint8)
    buf[:, : packed.shape[1]] = packed
    words = buf.view("<u8").astype(np.uint64, copy=False)
    tim = np.ascontiguousarray(np.asarray(timers, dtype=np.float64)[:, st.timer_fact])
    return np.ascontiguousarray(words), tim


def decode(
    st: StepTask, words: np.ndarray, tim: np.ndarray, facts: np.ndarray, timers: np.ndarray
) -> None:
    """Write (B, W) words and (B, T) timers back into (B, F) facts and timers."""
    raw = np.ascontiguousarray(words, dtype="<u8").view(np.uint8)
    facts[:] = np.unpackbits(raw, axis=1, count=st.n_facts, bitorder="little").astype(np.bool_)
    timers[:] = 0.0
    timers[:, st.timer_fact] = tim


def initial(st: StepTask, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` copies of the start facts and timers (before the start state's chaining)."""
    return np.tile(st.init_words, (n, 1)), np.tile(st.init_timers, (n, 1))


def scratch_for(st: StepTask) -> Scratch:
    """A :class:`Scratch` for ``st`` (from Python; compiled code calls :func:`scratch`)."""
    return scratch(st)


# -- compiled --------------------------------------------------------------------------------

_GOLDEN = np.uint64(GOLDEN)
_MIX1 = np.uint64(MIX1)
_MIX2 = np.uint64(MIX2)
_U1 = np.uint64(1)
_U0 = np.uint64(0)
_SH11 = np.uint64(11)
_SH27 = np.uint64(27)
_SH30 = np.uint64(30)
_SH31 = np.uint64(31)
_SH32 = np.uint64(32)
_INV53 = 1.0 / 9007199254740992.0


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def draw(key, t, slot):  # pragma: no cover - compiled
    """u(key, t << 32 | slot): SplitMix64 at that counter, as a float64 in [0, 1)."""
    c = (np.uint64(t) << _SH32) | np.uint64(slot)
    x = np.uint64(key) + (c + _U1) * _GOLDEN
    x = (x ^ (x >> _SH30)) * _MIX1
    x = (x ^ (x >> _SH27)) * _MIX2
    x = x ^ (x >> _SH31)
    return np.float64(x >> _SH11) * _INV53


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def stream_key(base, i):  # pragma: no cover - compiled
    """Key ``i`` of the family ``base`` (:func:`relplan.sim.streams.stream_keys`' twin)."""
    x = np.uint64(base) + (np.uint64(i) + _U1) * _GOLDEN
    x = (x ^ (x >> _SH30)) * _MIX1
    x = (x ^ (x >> _SH27)) * _MIX2
    return x ^ (x >> _SH31)


@njit(cache=True, nogil=True)
def scratch(st):  # pragma: no cover - compiled
    """The work arrays :func:`step` needs (one per thread)."""
    r = max(st.n_world, 1)
    return Scratch(
        np.empty(r, dtype=np.int64),
        np.zeros(r, dtype=np.int64),
        np.empty(max(st.n_timers, 1), dtype=np.float64),
        np.empty(st.n_words, dtype=np.uint64),
        np.zeros(1, dtype=np.int64),
    )


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def holds(pos, neg, c, words):  # pragma: no cover - compiled
    """Conjunction ``c`` of the masks ``pos``/``neg`` holds in ``words``."""
    for w in range(words.size):
        x = words[w]
        p = pos[c, w]
        if (x & p) != p or (x & neg[c, w]) != _U0:
            return False
    return True


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _applicable_list(st, words, idx):  # pragma: no cover - compiled
    """The applicable decisions in index order into ``idx[:n]``; returns ``n``."""
    n = 0
    for d in range(st.n_decisions):
        if holds(st.dec_pos, st.dec_neg, d, words):
            idx[n] = d
            n += 1
    return n


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _policy_choice(st, words, idx, key, t):  # pragma: no cover - compiled
    """The random policy's decision at step counter ``t`` (slot 0); -1 if none."""
    n = _applicable_list(st, words, idx)
    if n == 0:
        return -1
    return idx[int(draw(key, t, SLOT_POLICY) * n)]


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def is_goal(st, words):  # pragma: no cover - compiled
    return st.goal_col >= 0 and holds(st.cond_pos, st.cond_neg, st.goal_col, words)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def is_dead_end(st, words):  # pragma: no cover - compiled
    for c in range(st.dead_lo, st.dead_hi):
        if holds(st.cond_pos, st.cond_neg, c, words):
            return True
    return False


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _outcome(thr, rule, u):  # pragma: no cover - compiled
    """How many cumulative thresholds are <= u (the engine's outcome choice)."""
    k = 0
    for j in range(thr.shape[1]):
        if u >= thr[rule, j]:
            k += 1
    return k


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _wait(st, words, timers):  # pragma: no cover - compiled
    """WAIT: advance to the next activity end; returns the time that passed."""
    tw, tb = st.timer_word, st.timer_bit
    w = np.inf
    for s in range(tw.size):
        if (words[tw[s]] & tb[s]) != _U0 and timers[s] > 0:
            if timers[s] < w:
                w = timers[s]
    if np.isinf(w):
        return IDLE_WAIT
    ew, eb = st.term_word, st.term_bit
    for s in range(tw.size):
        if (words[tw[s]] & tb[s]) != _U0 and timers[s] > 0:
            left = timers[s] - w
            if left <= EPS:
                timers[s] = 0.0
                words[ew[s]] |= eb[s]
            else:
                timers[s] = left
    return w


# Not inlined: the fixed-duration hot loops then carry only a flag test (measured by
# benchmarks/bench_durations.py against the commit before random durations).
@njit(cache=True, nogil=True, _nrt=False)
def _length(st, k, key, t, phase, fact):  # pragma: no cover - compiled
    """The random length of ``fact`` started in ``phase`` of step ``t`` with distribution
    ``k``: its inverse CDF at the stream's uniform (relplan.ground.durations, same ops)."""
    u = draw(key, t, SLOT_LENGTH0 + (phase << PHASE_SHIFT) + fact)
    fam = st.dist_family[k]
    if fam == UNIFORM:
        return st.dist_a[k] + u * (st.dist_b[k] - st.dist_a[k])
    if fam == DISCRETE:
        lo = int(st.dist_a[k])
        hi = int(st.dist_b[k])
        for j in range(lo, hi - 1):
            if u < st.dist_cum[j]:
                return st.dist_values[j]
        return st.dist_values[hi - 1]
    return -st.dist_a[k] * math.log1p(-u)


@njit(cache=True, nogil=True, _nrt=False)
def _decision_lengths(st, timers, d, u, key, t):  # pragma: no cover - compiled
    """Draw the random lengths of the starts of decision ``d``'s outcome (phase 0), over
    the lengths :func:`_apply_decision` set (their means)."""
    e = st.dec_eff0[d]
    if st.dec_thr.shape[1] > 0:
        e += _outcome(st.dec_thr, d, u)
    for j in range(st.st_ptr[e], st.st_ptr[e + 1]):
        k = st.st_dist[j]
        if k >= 0:
            s = st.st_slot[j]
            # np.int64, not the literal 0: each literal argument types (and compiles) a
            # version of its own of a called function
            timers[s] = _length(st, k, key, t, np.int64(0), st.timer_fact[s])


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _apply_decision(st, words, timers, d, u):  # pragma: no cover - compiled
    """Decision ``d``'s effect (outcome chosen by ``u``) or WAIT; returns the duration."""
    if st.has_wait and d == 0:
        return _wait(st, words, timers)
    e = st.dec_eff0[d]
    if st.dec_thr.shape[1] > 0:
        e += _outcome(st.dec_thr, d, u)
    for w in range(st.n_words):
        words[w] = (words[w] & ~st.eff_del[e, w]) | st.eff_add[e, w]
    for j in range(st.tdel_ptr[e], st.tdel_ptr[e + 1]):
        timers[st.tdel[j]] = 0.0
    for j in range(st.st_ptr[e], st.st_ptr[e + 1]):
        timers[st.st_slot[j]] = st.st_dur[j]
    return 0.0


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _chain(st, words, timers, key, t, sc):  # pragma: no cover - compiled
    """Forward-chain world rules until a round changes nothing. Returns LIVE, or CHAINING
    when a round past ``max_chaining`` still had firing rules (see :class:`Scratch`)."""
    R = st.n_world
    W = st.n_words
    fire = sc.fire
    rounds = 0
    while True:
        if st.untriggered == 0:
            any_trigger = False
            for w in range(W):
                if (words[w] & st.trig_mask[w]) != _U0:
                    any_trigger = True
                    break
            if not any_trigger:
                return LIVE
        nf = 0
        for r in range(R):
            b = st.trig_bit[r]
            if b != _U0 and (words[st.trig_word[r]] & b) == _U0:
                continue
            if holds(st.world_pos, st.world_neg, r, words):
                fire[nf] = r
                nf += 1
        if nf == 0:
            return LIVE
        if rounds == 0:
            for r in range(R):
                sc.last_round[r] = -(1 << 30)
        for k in range(nf):
            sc.last_round[fire[k]] = rounds
        if rounds > st.max_chaining:
            sc.rounds[0] = rounds
            return CHAINING
        timed = False
        base = SLOT_ROUND0 + rounds * R
        for k in range(nf):
            r = fire[k]
            e = st.world_eff0[r]
            if st.world_random[r]:
                e += _outcome(st.world_thr, r, draw(key, t, base + r))
            fire[k] = e
            if st.tdel_ptr[e + 1] > st.tdel_ptr[e] or st.st_ptr[e + 1] > st.st_ptr[e]:
                timed = True
        changed = False
        for w in range(W):
            dm = _U0
            am = _U0
            for k in range(nf):
                dm |= st.eff_del[fire[k], w]
                am |= st.eff_add[fire[k], w]
            nw = (words[w] & ~dm) | am
            if nw != words[w]:
                changed = True
                words[w] = nw
        if timed:
            T = st.n_timers
            for s in range(T):
                sc.tbuf[s] = timers[s]
            # all timer clears, then the starts from 0; the longest start wins
            for k in range(nf):
                e = fire[k]
                for j in range(st.tdel_ptr[e], st.tdel_ptr[e + 1]):
                    timers[st.tdel[j]] = 0.0
            for k in range(nf):
                e = fire[k]
                for j in range(st.st_ptr[e], st.st_ptr[e + 1]):
                    timers[st.st_slot[j]] = 0.0
            for k in range(nf):
                e = fire[k]
                for j in range(st.st_ptr[e], st.st_ptr[e + 1]):
                    s = st.st_slot[j]
                    dur = st.st_dur[j]
                    if st.has_random and st.st_dist[j] >= 0:
                        dur = _length(st, st.st_dist[j], key, t, rounds + 1, st.timer_fact[s])
                    if dur > timers[s] or np.isnan(dur):  # np.maximum propagates NaN
                        timers[s] = dur
            if not changed:
                for s in range(T):
                    if timers[s] != sc.tbuf[s]:
                        changed = True
                        break
        if not changed:
            return LIVE
        rounds += 1


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _reward_of(st, words, duration, success, dead):  # pragma: no cover - compiled
    """The reward of reaching ``words`` after a decision that took ``duration``."""
    r = -st.step_cost - st.time_cost * duration
    for j in range(st.term_lo.size):
        for c in range(st.term_lo[j], st.term_hi[j]):
            if holds(st.cond_pos, st.cond_neg, c, words):
                r = r + st.term_value[j]
                break
    if success:
        r = r + st.goal_reward
    if dead:
        r = r - st.dead_end_cost
    return r


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _step(st, words, timers, d, key, t, sc):  # pragma: no cover - compiled
    """Take decision ``d`` at step counter ``t`` (= steps + 1): (reward, duration, status)."""
    u = draw(key, t, SLOT_OUTCOME)
    duration = _apply_decision(st, words, timers, d, u)
    if st.has_random and not (st.has_wait and d == 0):
        _decision_lengths(st, timers, d, u, key, t)
    if _chain(st, words, timers, key, t, sc) == CHAINING:
        return 0.0, duration, CHAINING
    ok = is_goal(st, words)
    dead = (not ok) and is_dead_end(st, words)
    r = _reward_of(st, words, duration, ok, dead)
    if ok:
        return r, duration, SUCCESS
    if dead:
        return r, duration, DEAD_END
    if t >= st.horizon:
        return r, duration, HORIZON
    return r, duration, LIVE


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _start(st, words, timers, key, sc):  # pragma: no cover - compiled
    """The start state into ``words``/``timers``: the start facts, chained at ``t = 0``."""
    for w in range(st.n_words):
        words[w] = st.init_words[w]
    for s in range(st.n_timers):
        timers[s] = st.init_timers[s]
        if st.has_random and st.init_dist[s] >= 0:
            zero = np.int64(0)  # t and phase 0, not literals (see _decision_lengths)
            timers[s] = _length(st, st.init_dist[s], key, zero, zero, st.timer_fact[s])
    # t = 0 as np.int64: the literal, inlined, reached _length as a version of its own
    return _chain(st, words, timers, key, np.int64(0), sc)


# The API: each function called from other compiled code (the ``_`` versions above are
# inlined into the kernel's loops; a call passes ``st`` by value, which costs ~40 ns).


@njit(cache=True, nogil=True, _nrt=False)
def applicable_list(st, words, idx):  # pragma: no cover - compiled
    """The applicable decisions in index order into ``idx[:n]``; returns ``n``."""
    return _applicable_list(st, words, idx)


@njit(cache=True, nogil=True, _nrt=False)
def policy_choice(st, words, idx, key, t):  # pragma: no cover - compiled
    """The random policy's decision at step counter ``t`` (slot 0); -1 if none."""
    return _policy_choice(st, words, idx, key, t)


@njit(cache=True, nogil=True, _nrt=False)
def wait(st, words, timers):  # pragma: no cover - compiled
    """WAIT: advance to the next activity end; returns the time that passed."""
    return _wait(st, words, timers)


@njit(cache=True, nogil=True, _nrt=False)
def apply_decision(st, words, timers, d, u):  # pragma: no cover - compiled
    """Decision ``d``'s effect (outcome chosen by ``u``) or WAIT; returns the duration.
    A random length is left at its mean: :func:`step` draws it (``key``, ``t`` needed)."""
    return _apply_decision(st, words, timers, d, u)


@njit(cache=True, nogil=True, _nrt=False)
def chain(st, words, timers, key, t, sc):  # pragma: no cover - compiled
    """Forward-chain world rules until a round changes nothing. Returns LIVE, or CHAINING
    when a round past ``max_chaining`` still had firing rules (see :class:`Scratch`)."""
    return _chain(st, words, timers, key, t, sc)


@njit(cache=True, nogil=True, _nrt=False)
def reward_of(st, words, duration, success, dead):  # pragma: no cover - compiled
    """The reward of reaching ``words`` after a decision that took ``duration``."""
    return _reward_of(st, words, duration, success, dead)


@njit(cache=True, nogil=True, _nrt=False)
def step(st, words, timers, d, key, t, sc):  # pragma: no cover - compiled
    """Take decision ``d`` at step counter ``t`` (= steps + 1): (reward, duration, status)."""
    return _step(st, words, timers, d, key, t, sc)


@njit(cache=True, nogil=True, _nrt=False)
def start(st, words, timers, key, sc):  # pragma: no cover - compiled
    """The start state into ``words``/``timers``: the start facts, chained at ``t = 0``."""
    return _start(st, words, timers, key, sc)
