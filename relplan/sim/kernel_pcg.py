"""The previous rollout kernel (PCG64 draw order), kept for the compiled tree search.

**Legacy**: the commands run :mod:`relplan.sim.kernel` (counter-based streams, bit-word
states, :mod:`relplan.sim.step`'s per-state API). This module is the kernel as it was before
that change (commit 361c578), kept because :mod:`relplan.plan.thts` is built on its per-row
functions (``_apply_decision``, ``_wait``, ``_chain``, ``_cond``, ``_draw``) and its
:class:`KernelTask`; new compiled code should use :mod:`relplan.sim.step` instead, and this
module goes once the tree search has moved. Its text below is unchanged.

The rollout kernel: the random-rollout loop of ``mc`` compiled with numba (optional).

A batched numpy engine step costs 150-300 us of mostly fixed call overhead whatever the
batch size, and an ``mc`` decision costs as many steps as its longest rollout (~67 on
toolbox, 100 on toolbox-horizon). :func:`run_rollouts` instead runs the whole rollout
part of a planning step (from the rollouts' start rows to their end, or to depth k) as
compiled loops over index arrays built once per task from the :class:`FastEngine`'s own
compiled tables (:class:`KernelTask`).

**Exact**: for the same ``numpy.random.Generator`` the kernel produces bit for bit what
:meth:`relplan.plan.mc.Rollouts.run` on the :class:`FastEngine` produces: numba's
``Generator.random()`` consumes the bit generator as numpy's ``random(n)`` does, and the
kernel asks for the same draws in the same order (per step: one uniform per row of the
working batch for the random decision, except on the first step; one per row for the
decision's outcome; per chaining round, while any row still chains, one per row and world
rule, row-major), with the same working-batch compaction (which decides how many rows the
batch has, hence how many draws a step takes) and the same floating-point operations in
the same order. ``tests/sim/test_kernel.py`` and ``tests/plan/test_mc_kernel.py`` check it
on every domain.

Most of a chaining round's (rows x world rules) uniforms are never used (only firing rules
with more than one outcome read theirs). For numpy's default bit generator, PCG64, the
kernel therefore runs the generator itself on a copy of its 128-bit state, produces only
the draws that are used and jumps over the others (an LCG advances by k steps in
O(log k) multiplications), then writes the state back: the generator ends exactly where
drawing every number would have left it. Other bit generators are drawn one by one
through numba's ``Generator.random()``.

Heuristic values are not computed here: the kernel leaves every row at the state where its
rollout stopped and reports the discount reached (and, for the thesis's terminal rule, the
step and discount at which each rollout ended), and :mod:`relplan.plan.mc` evaluates the
heuristic on those states in the same batches as its numpy loop does.

Without numba the module still imports (:data:`HAVE_NUMBA` is False) and the functions run
as plain, slow Python with the same results; :func:`relplan.plan.mc` then uses its numpy
loop unless the kernel is asked for explicitly.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from relplan.ground.task import GroundTask
from relplan.sim.batch import BatchState
from relplan.sim.engine import FastEngine
from relplan.sim.reference import EPS, IDLE_WAIT, ChainingError

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # the optional extra `relplan[fast]` is not installed
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        """Without numba: the undecorated function (plain Python, same results)."""
        if args and callable(args[0]):
            return args[0]
        return lambda f: f


# Status codes returned by the kernel.
_OK = 0
_CHAINING = 1
# The numpy engine names the rules that fired in the current and the last 8 chaining rounds.
_RECENT_ROUNDS = 8

# numpy's PCG64 (the bit generator of ``np.random.default_rng``): a 128-bit LCG with the
# XSL-RR output, ``random()`` = (next64 >> 11) / 2**53. The kernel runs it itself, on the
# generator's state, so that it can *skip* the draws nobody uses (most of a chaining round's
# (rows x world rules) uniforms) in O(log n) instead of producing them one by one.
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_MASK64 = (1 << 64) - 1
_MULT_HI = np.uint64(_PCG_MULT >> 64)
_MULT_LO = np.uint64(_PCG_MULT & _MASK64)
_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_JUMP_BITS = 48  # skips up to 2**48 draws at once (a round draws rows x rules)


class KernelTask(NamedTuple):
    """A grounded task as flat arrays for the kernel (built once per engine).

    Conjunctions are CSR lists: the positive literals of conjunction ``c`` are
    ``*_pos[*_pos_ptr[c]:*_pos_ptr[c + 1]]``, the negative ones likewise. Effects reuse the
    engine's padded effect table (deletes, timer deletes, adds and starts, timer starts)."""

    n_facts: int
    n_decisions: int
    n_world: int
    has_wait: bool
    max_chaining: int
    horizon: int
    step_cost: float
    time_cost: float
    goal_reward: float
    dead_end_cost: float
    gamma: float
    dec_pos_ptr: np.ndarray
    dec_pos: np.ndarray
    dec_neg_ptr: np.ndarray
    dec_neg: np.ndarray
    world_pos_ptr: np.ndarray
    world_pos: np.ndarray
    world_neg_ptr: np.ndarray
    world_neg: np.ndarray
    # conditions in the engine's order: goal (when reachable), dead ends, reward terms
    cond_pos_ptr: np.ndarray
    cond_pos: np.ndarray
    cond_neg_ptr: np.ndarray
    cond_neg: np.ndarray
    goal_col: int  # -1: the goal is unreachable
    dead_lo: int
    dead_hi: int
    term_lo: np.ndarray  # per reward term, its conditions' range
    term_hi: np.ndarray
    term_value: np.ndarray
    eff_idx: np.ndarray  # (E, W) int64 fact ids, padded
    eff_ok: np.ndarray  # (E, W) bool, which entries are real
    seg: np.ndarray  # (5,) bounds of the four segments of a row of eff_idx
    st_dur: np.ndarray  # (E, S) durations of the timer starts
    dec_eff0: np.ndarray  # first effect row of each decision
    world_eff0: np.ndarray
    dec_thr: np.ndarray  # (D, k) cumulative outcome probabilities, +inf padded
    world_thr: np.ndarray
    world_random: np.ndarray  # (R,) bool: the rule's outcome depends on its draw
    timer_cols: np.ndarray  # facts that can carry a timer
    term_of: np.ndarray  # their Terminate facts


def _csr(conjunctions: list[tuple[tuple[int, ...], tuple[int, ...]]], which: int):
    ptr = np.zeros(len(conjunctions) + 1, dtype=np.int64)
    items: list[int] = []
    for c, conj in enumerate(conjunctions):
        lits = sorted(set(conj[which]))
        items.extend(lits)
        ptr[c + 1] = len(items)
    return ptr, np.array(items, dtype=np.int64)


def _conj_arrays(conjunctions) -> tuple[np.ndarray, ...]:
    return (*_csr(conjunctions, 0), *_csr(conjunctions, 1))


def compile_task(engine: FastEngine) -> KernelTask:
    """The kernel's arrays for the engine's task, from the engine's own tables."""
    task: GroundTask = engine.task
    o = task.options
    decisions = [(d.pre_pos, d.pre_neg) for d in task.decisions]
    world = [(r.pre_pos, r.pre_neg) for r in task.world_rules]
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
    # the engine's columns must be the ones computed here (same order, same meaning)
    assert engine.goal_col == (0 if task.goal_reachable else -1)
    assert engine.dead_cols == slice(dead_lo, dead_hi)
    eff = engine.effects
    seg = np.array([eff.segments[0].start] + [s.stop for s in eff.segments], dtype=np.int64)
    return KernelTask(
        n_facts=int(task.n_facts),
        n_decisions=int(task.n_decisions),
        n_world=len(task.world_rules),
        has_wait=bool(engine.has_wait),
        max_chaining=int(o.max_chaining),
        horizon=int(o.horizon),
        step_cost=float(o.step_cost),
        time_cost=float(o.time_cost),
        goal_reward=float(o.goal_reward),
        dead_end_cost=float(o.dead_end_cost),
        gamma=float(o.discount),
        **dict(
            zip(
                ("dec_pos_ptr", "dec_pos", "dec_neg_ptr", "dec_neg"),
                _conj_arrays(decisions),
                strict=True,
            )
        ),
        **dict(
            zip(
                ("world_pos_ptr", "world_pos", "world_neg_ptr", "world_neg"),
                _conj_arrays(world),
                strict=True,
            )
        ),
        **dict(
            zip(
                ("cond_pos_ptr", "cond_pos", "cond_neg_ptr", "cond_neg"),
                _conj_arrays(conds),
                strict=True,
            )
        ),
        goal_col=0 if task.goal_reachable else -1,
        dead_lo=dead_lo,
        dead_hi=dead_hi,
        term_lo=np.array(term_lo, dtype=np.int64),
        term_hi=np.array(term_hi, dtype=np.int64),
        term_value=np.array(term_value, dtype=np.float64),
        eff_idx=np.ascontiguousarray(eff.idx, dtype=np.int64),
        eff_ok=np.ascontiguousarray(eff.ok, dtype=np.bool_),
        seg=seg,
        st_dur=np.ascontiguousarray(eff.st_dur, dtype=np.float64),
        dec_eff0=np.ascontiguousarray(engine.dec_eff0, dtype=np.int64),
        world_eff0=np.ascontiguousarray(engine.world_eff0, dtype=np.int64),
        dec_thr=np.ascontiguousarray(engine.dec_thr, dtype=np.float64),
        world_thr=np.ascontiguousarray(engine.world_thr, dtype=np.float64),
        world_random=np.array(
            [
                engine.world_thr.shape[1] > 0 and np.isfinite(engine.world_thr[r, 0])
                for r in range(len(task.world_rules))
            ],
            dtype=np.bool_,
        ),
        timer_cols=np.ascontiguousarray(engine.timer_cols, dtype=np.int64),
        term_of=np.ascontiguousarray(engine.term_of, dtype=np.int64),
    )


# -- the compiled loops -----------------------------------------------------------------------


@njit(cache=True, nogil=True, inline="always")
def _holds(facts, b, pos_ptr, pos, neg_ptr, neg, c):  # pragma: no cover - compiled
    for j in range(pos_ptr[c], pos_ptr[c + 1]):
        if not facts[b, pos[j]]:
            return False
    for j in range(neg_ptr[c], neg_ptr[c + 1]):
        if facts[b, neg[j]]:
            return False
    return True


@njit(cache=True, nogil=True, inline="always")
def _cond(kt, facts, b, c):  # pragma: no cover - compiled
    return _holds(facts, b, kt.cond_pos_ptr, kt.cond_pos, kt.cond_neg_ptr, kt.cond_neg, c)


@njit(cache=True, nogil=True, inline="always")
def _mulhi(a, b):  # pragma: no cover - compiled
    """The high 64 bits of the 128-bit product of two uint64."""
    a_lo, a_hi, b_lo, b_hi = a & _M32, a >> _S32, b & _M32, b >> _S32
    ll, hl, lh, hh = a_lo * b_lo, a_hi * b_lo, a_lo * b_hi, a_hi * b_hi
    cross = (ll >> _S32) + (hl & _M32) + lh
    return (hl >> _S32) + (cross >> _S32) + hh


@njit(cache=True, nogil=True, inline="always")
def _affine(mh, ml, ph, pl, sh, sl):  # pragma: no cover - compiled
    """m * s + p modulo 2**128, on (high, low) uint64 halves."""
    lo = ml * sl
    hi = _mulhi(ml, sl) + mh * sl + ml * sh
    out_lo = lo + pl
    hi = hi + ph + (_ONE if out_lo < lo else _ZERO)
    return hi, out_lo


@njit(cache=True, nogil=True, inline="always")
def _pcg_double(pcg):  # pragma: no cover - compiled
    """numpy's PCG64 ``random()``; ``pcg`` = [state hi, state lo, inc hi, inc lo]."""
    hi, lo = _affine(_MULT_HI, _MULT_LO, pcg[2], pcg[3], pcg[0], pcg[1])
    pcg[0] = hi
    pcg[1] = lo
    rot = hi >> np.uint64(58)
    v = hi ^ lo
    out = (v >> rot) | (v << ((np.uint64(64) - rot) & np.uint64(63)))
    return np.float64(out >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True)
def _pcg_jumps(pcg):  # pragma: no cover - compiled
    """(bits, 4) uint64: the affine map of 2**j LCG steps (multiplier, increment) per j."""
    tab = np.empty((_JUMP_BITS, 4), dtype=np.uint64)
    mh, ml, ph, pl = _MULT_HI, _MULT_LO, pcg[2], pcg[3]
    for j in range(_JUMP_BITS):
        tab[j, 0] = mh
        tab[j, 1] = ml
        tab[j, 2] = ph
        tab[j, 3] = pl
        # f(f(s)) for f(s) = m s + p is m^2 s + (m + 1) p
        m1h, m1l = _affine(_ZERO, _ONE, _ZERO, _ONE, mh, ml)  # m + 1
        ph, pl = _affine(m1h, m1l, _ZERO, _ZERO, ph, pl)
        mh, ml = _affine(mh, ml, _ZERO, _ZERO, mh, ml)
    return tab


@njit(cache=True, nogil=True, inline="always")
def _pcg_skip(pcg, tab, k):  # pragma: no cover - compiled
    """Advance the generator by ``k`` draws (the powers of two of ``k`` commute)."""
    j = 0
    while k > 0:
        if k & 1:
            hi, lo = _affine(tab[j, 0], tab[j, 1], tab[j, 2], tab[j, 3], pcg[0], pcg[1])
            pcg[0] = hi
            pcg[1] = lo
        k >>= 1
        j += 1


@njit(cache=True, nogil=True, inline="always")
def _draw(rng, pcg):  # pragma: no cover - compiled
    """One uniform: from the PCG64 state when the kernel runs it, else from ``rng``."""
    if pcg.size:
        return _pcg_double(pcg)
    return rng.random()


@njit(cache=True, nogil=True, inline="always")
def _outcome(thr, rule, u):  # pragma: no cover - compiled
    """How many cumulative thresholds are <= u (the engine's outcome choice)."""
    k = 0
    for j in range(thr.shape[1]):
        if u >= thr[rule, j]:
            k += 1
    return k


@njit(cache=True, nogil=True)
def _wait(kt, facts, timers, b, hits):  # pragma: no cover - compiled
    """The engine's WAIT on row ``b``: advance to the next activity end, return the time."""
    cols = kt.timer_cols
    m = 0
    w = np.inf
    for ci in range(cols.size):  # the running timers, found before anything changes
        f = cols[ci]
        if facts[b, f] and timers[b, f] > 0:
            hits[m] = ci
            m += 1
            if timers[b, f] < w:
                w = timers[b, f]
    for i in range(m):
        ci = hits[i]
        f = cols[ci]
        left = timers[b, f] - w
        if left <= EPS:
            timers[b, f] = 0.0
            facts[b, kt.term_of[ci]] = True
        else:
            timers[b, f] = left
    if np.isinf(w):
        w = IDLE_WAIT
    return w


@njit(cache=True, nogil=True)
def _apply_decision(kt, facts, timers, b, e):  # pragma: no cover - compiled
    """One decision effect on row ``b``: deletes, timer deletes, adds and starts, timers."""
    seg = kt.seg
    idx, ok = kt.eff_idx, kt.eff_ok
    for j in range(seg[0], seg[1]):
        if ok[e, j]:
            facts[b, idx[e, j]] = False
    for j in range(seg[1], seg[2]):
        if ok[e, j]:
            timers[b, idx[e, j]] = 0.0
    for j in range(seg[2], seg[3]):
        if ok[e, j]:
            facts[b, idx[e, j]] = True
    for j in range(seg[3], seg[4]):
        if ok[e, j]:
            timers[b, idx[e, j]] = kt.st_dur[e, j - seg[3]]


@njit(cache=True, nogil=True)
def _chain(
    kt, facts, timers, work, n_work, live, rng, pcg, jumps, fire_e, fire_n, bf, bt, bpos, last_round
):  # pragma: no cover - compiled
    """Forward-chain the live rows of ``work`` in global rounds, as the engine does:
    a round draws (n_work, R) uniforms when any of its rows has a firing rule. Returns
    -1, or the round at which chaining exceeded max_chaining (``last_round`` then holds
    the round each rule last fired in)."""
    R = kt.n_world
    seg, idx, ok = kt.seg, kt.eff_idx, kt.eff_ok
    active = live.copy()  # positions in work
    n_active = active.size
    rounds = 0
    last_round[:] = -(1 << 30)
    while n_active > 0:
        total = 0
        for a in range(n_active):
            b = work[active[a]]
            k = 0
            for r in range(R):
                if _holds(
                    facts, b, kt.world_pos_ptr, kt.world_pos, kt.world_neg_ptr, kt.world_neg, r
                ):
                    fire_e[a, k] = r
                    k += 1
            fire_n[a] = k
            total += k
        if total == 0:
            break
        for a in range(n_active):
            for k in range(fire_n[a]):
                last_round[fire_e[a, k]] = rounds
        if rounds > kt.max_chaining:
            return rounds
        # one uniform per (row of the working batch, world rule), row-major; each firing
        # rule is replaced by its sampled effect row
        if pcg.size:  # PCG64: produce the draws that are used, skip the others
            used = 0
            for a in range(n_active):
                p = active[a]
                for k in range(fire_n[a]):
                    r = fire_e[a, k]
                    u = 0.0  # a rule with one outcome ignores its draw
                    if kt.world_random[r]:
                        pos = p * R + r  # increasing: rows, then rules, in order
                        _pcg_skip(pcg, jumps, pos - used)
                        u = _pcg_double(pcg)
                        used = pos + 1
                    fire_e[a, k] = kt.world_eff0[r] + _outcome(kt.world_thr, r, u)
            _pcg_skip(pcg, jumps, n_work * R - used)
        else:
            u_all = np.empty(n_work * R)
            for i in range(n_work * R):
                u_all[i] = rng.random()
            for a in range(n_active):
                p = active[a]
                for k in range(fire_n[a]):
                    r = fire_e[a, k]
                    fire_e[a, k] = kt.world_eff0[r] + _outcome(kt.world_thr, r, u_all[p * R + r])
        n_next = 0
        for a in range(n_active):
            nf = fire_n[a]
            if nf == 0:
                continue
            p = active[a]
            b = work[p]
            m = 0  # the touched positions (deletes, adds and starts) as they were before
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[0], seg[1]):
                    if ok[e, j]:
                        bpos[m] = idx[e, j]
                        m += 1
                for j in range(seg[2], seg[3]):
                    if ok[e, j]:
                        bpos[m] = idx[e, j]
                        m += 1
            for i in range(m):
                bf[i] = facts[b, bpos[i]]
                bt[i] = timers[b, bpos[i]]
            # all deletes, then timer deletes, then adds and starts; the longest start wins
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[0], seg[1]):
                    if ok[e, j]:
                        facts[b, idx[e, j]] = False
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[1], seg[2]):
                    if ok[e, j]:
                        timers[b, idx[e, j]] = 0.0
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[2], seg[3]):
                    if ok[e, j]:
                        facts[b, idx[e, j]] = True
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[3], seg[4]):
                    if ok[e, j]:
                        timers[b, idx[e, j]] = 0.0
            for k in range(nf):
                e = fire_e[a, k]
                for j in range(seg[3], seg[4]):
                    if ok[e, j]:
                        f = idx[e, j]
                        d = kt.st_dur[e, j - seg[3]]
                        if d > timers[b, f] or np.isnan(d):  # np.maximum propagates NaN
                            timers[b, f] = d
            changed = False
            for i in range(m):
                if facts[b, bpos[i]] != bf[i] or timers[b, bpos[i]] != bt[i]:
                    changed = True
                    break
            if changed:
                active[n_next] = p
                n_next += 1
        n_active = n_next
        active = active[:n_next]
        rounds += 1
    return -1


@njit(cache=True, nogil=True)
def run_rollouts(
    kt,
    facts,
    timers,
    time,
    steps,
    last,
    success,
    dead_end,
    truncated,
    first,
    has_first,
    depth,
    depth_done,
    compact_below,
    rng,
    pcg,
):  # pragma: no cover - compiled
    """Play the rows out in place (see the module docstring). ``pcg`` is the state of
    ``rng``'s PCG64 bit generator, [state hi, state lo, inc hi, inc lo], which the kernel
    then advances instead of ``rng`` (the caller writes it back); empty: draw from ``rng``.

    Returns (returns, disc, simulated, status, end_t, end_disc, after_end, last_round):
    the (B,) returns; the discount reached (for the heuristic's tail value); decisions
    simulated; status (0 ok, 1 chaining did not converge: ``last_round`` says which rules
    fired in which round, the round in ``simulated``); per row the step at which it reached
    success or a dead end (-1: it did not), the discount at that step, and whether the
    working batch still held it afterwards (it then received ``+= disc * 0.0``)."""
    n = facts.shape[0]
    D = kt.n_decisions
    R = kt.n_world
    returns = np.zeros(n)
    end_t = np.full(n, -1, dtype=np.int64)
    end_disc = np.zeros(n)
    after_end = np.zeros(n, dtype=np.bool_)
    last_round = np.zeros(max(R, 1), dtype=np.int64)
    work = np.arange(n)
    n_work = n
    alive = np.empty(n, dtype=np.bool_)
    n_alive = 0
    for b in range(n):
        alive[b] = not (success[b] or dead_end[b] or truncated[b])
        if alive[b]:
            n_alive += 1
    counts = np.zeros(n, dtype=np.int64)
    app = np.zeros((n, D), dtype=np.bool_)
    dec = np.zeros(n, dtype=np.int64)
    u_dec = np.empty(n)
    duration = np.zeros(n)
    live = np.empty(n, dtype=np.int64)
    # scratch for chaining: firing rules per live row, touched positions' old values
    width = kt.seg[4] - kt.seg[3] + kt.seg[3] - kt.seg[2] + kt.seg[1] - kt.seg[0]
    fire_e = np.empty((n, max(R, 1)), dtype=np.int64)
    fire_n = np.zeros(n, dtype=np.int64)
    bpos = np.empty(max(R, 1) * max(width, 1), dtype=np.int64)
    bf = np.empty(bpos.size, dtype=np.bool_)
    bt = np.empty(bpos.size)
    hits = np.empty(max(kt.timer_cols.size, 1), dtype=np.int64)
    if pcg.size:
        jumps = _pcg_jumps(pcg)
    else:
        jumps = np.empty((0, 4), dtype=np.uint64)
    disc = 1.0
    t = depth_done
    use_first = has_first
    simulated = 0
    while n_alive > 0 and (depth < 0 or t < depth):
        if n_alive < compact_below * n_work:  # the numpy loop's compaction: same batch sizes
            m = 0
            for i in range(n_work):
                if alive[work[i]]:
                    work[m] = work[i]
                    m += 1
            n_work = m
        n_live = 0
        for i in range(n_work):
            b = work[i]
            c = 0
            if alive[b]:
                for d in range(D):
                    h = _holds(facts, b, kt.dec_pos_ptr, kt.dec_pos, kt.dec_neg_ptr, kt.dec_neg, d)
                    app[b, d] = h
                    if h:
                        c += 1
                if c == 0:  # stuck: ends here, truncated so the simulator leaves it alone
                    truncated[b] = True
                    alive[b] = False
                    n_alive -= 1
                else:
                    live[n_live] = i
                    n_live += 1
            counts[b] = c
        if n_alive == 0:
            break
        if use_first:
            for i in range(n_work):
                dec[work[i]] = first[work[i]]
            use_first = False
        else:  # protocol.uniform_choice: one draw per row of the working batch
            for i in range(n_work):
                b = work[i]
                u = _draw(rng, pcg)
                c = counts[b]
                if c == 0:
                    dec[b] = 0
                    continue
                k = int(u * c)  # (u * counts).astype(int32): truncation
                seen = 0
                for d in range(D):
                    if app[b, d]:
                        if seen == k:
                            dec[b] = d
                            break
                        seen += 1
        # FastEngine.step: the decisions' outcome draws, for every row of the batch
        for i in range(n_work):
            u_dec[work[i]] = _draw(rng, pcg)
        for a in range(n_live):
            b = work[live[a]]
            d = dec[b]
            duration[b] = 0.0
            if kt.has_wait and d == 0:
                duration[b] = _wait(kt, facts, timers, b, hits)
            else:
                e = kt.dec_eff0[d]
                if kt.dec_thr.shape[1] > 0:
                    e += _outcome(kt.dec_thr, d, u_dec[b])
                _apply_decision(kt, facts, timers, b, e)
        status = _chain(
            kt,
            facts,
            timers,
            work,
            n_work,
            live[:n_live],
            rng,
            pcg,
            jumps,
            fire_e,
            fire_n,
            bf,
            bt,
            bpos,
            last_round,
        )
        if status >= 0:
            return returns, disc, status, _CHAINING, end_t, end_disc, after_end, last_round
        for i in range(n_work):  # rows finished earlier get += disc * 0.0, as in numpy
            b = work[i]
            if not alive[b]:
                returns[b] += disc * 0.0
                if end_t[b] >= 0:
                    after_end[b] = True
        for a in range(n_live):
            b = work[live[a]]
            ok = kt.goal_col >= 0 and _cond(kt, facts, b, kt.goal_col)
            dead = False
            if not ok:
                for c in range(kt.dead_lo, kt.dead_hi):
                    if _cond(kt, facts, b, c):
                        dead = True
                        break
            st = steps[b] + 1
            r = -kt.step_cost - kt.time_cost * duration[b]
            for j in range(kt.term_lo.size):
                for c in range(kt.term_lo[j], kt.term_hi[j]):
                    if _cond(kt, facts, b, c):
                        r = r + kt.term_value[j]
                        break
            if ok:
                r = r + kt.goal_reward
            if dead:
                r = r - kt.dead_end_cost
            returns[b] += disc * r
            time[b] += duration[b]
            steps[b] = st
            last[b] = dec[b]
            success[b] = ok
            dead_end[b] = dead
            truncated[b] = not (ok or dead) and st >= kt.horizon
            if ok or dead:
                end_t[b] = t
                end_disc[b] = disc
            if success[b] or dead_end[b] or truncated[b]:
                alive[b] = False
                n_alive -= 1
        simulated += n_live
        disc *= kt.gamma
        t += 1
    return returns, disc, simulated, _OK, end_t, end_disc, after_end, last_round


# -- the Python side --------------------------------------------------------------------------


@dataclass
class KernelResult:
    returns: np.ndarray  # (B,)
    disc: float  # the discount after the last step (multiplies the heuristic's tail value)
    simulated: int  # decisions simulated
    end_t: np.ndarray  # (B,) step at which a row reached success / a dead end, else -1
    end_disc: np.ndarray  # (B,) the discount at that step
    after_end: np.ndarray  # (B,) bool, the row stayed in the working batch after ending


_TASKS: weakref.WeakKeyDictionary[FastEngine, KernelTask] = weakref.WeakKeyDictionary()


class RolloutKernel:
    """The kernel bound to one fast engine (its arrays are built once per engine)."""

    def __init__(self, engine: FastEngine):
        self.engine = engine
        kt = _TASKS.get(engine)
        if kt is None:
            kt = compile_task(engine)
            _TASKS[engine] = kt
        self.kt = kt

    def run(
        self,
        batch: BatchState,
        rng: np.random.Generator,
        first: np.ndarray | None,
        depth: int | None,
        depth_done: int,
        compact_below: float,
    ) -> KernelResult:
        """Play ``batch``'s rows out in place (see :func:`run_rollouts`)."""
        n = len(batch)
        for name, dtype in (
            ("facts", np.bool_),
            ("timers", np.float64),
            ("time", np.float64),
            ("steps", np.int64),
            ("last", np.int64),
            ("success", np.bool_),
            ("dead_end", np.bool_),
            ("truncated", np.bool_),
        ):
            a = getattr(batch, name)
            if a.dtype != dtype or not a.flags.c_contiguous or not a.flags.writeable:
                setattr(batch, name, np.ascontiguousarray(a, dtype=dtype).copy())
        if first is None:
            first_arr = np.zeros(n, dtype=np.int64)
        else:
            first_arr = np.ascontiguousarray(first, dtype=np.int64)
            if first_arr.shape != (n,):
                raise ValueError(f"expected {n} first decisions, got {first_arr.shape}")
            if n and (first_arr.min() < 0 or first_arr.max() >= self.kt.n_decisions):
                raise ValueError(f"decision index out of range 0..{self.kt.n_decisions - 1}")
        bits = rng.bit_generator
        # numpy's default bit generator: the kernel runs it on a copy of its state, skipping
        # unused draws, and writes the state back (any other generator: drawn one by one)
        state = bits.state if type(bits) is np.random.PCG64 else None
        if state is not None:
            s, inc = int(state["state"]["state"]), int(state["state"]["inc"])
            pcg = np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)
        else:
            pcg = np.empty(0, dtype=np.uint64)
        returns, disc, simulated, status, end_t, end_disc, after_end, last_round = run_rollouts(
            self.kt,
            batch.facts,
            batch.timers,
            batch.time,
            batch.steps,
            batch.last,
            batch.success,
            batch.dead_end,
            batch.truncated,
            first_arr,
            first is not None,
            -1 if depth is None else int(depth),
            int(depth_done),
            float(compact_below),
            rng,
            pcg,
        )
        if state is not None:
            state["state"]["state"] = (int(pcg[0]) << 64) | int(pcg[1])
            bits.state = state
        if status == _CHAINING:
            rounds = int(simulated)
            looping = np.flatnonzero(last_round >= rounds - _RECENT_ROUNDS)
            raise ChainingError([self.engine.world_names[i] for i in looping], self.kt.max_chaining)
        return KernelResult(returns, float(disc), int(simulated), end_t, end_disc, after_end)


def kernel_for(engine: object) -> RolloutKernel | None:
    """A kernel for ``engine`` when it is the fast engine and numba is installed."""
    if HAVE_NUMBA and isinstance(engine, FastEngine):
        return RolloutKernel(engine)
    return None
