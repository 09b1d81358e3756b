"""One simulated decision on one state, for the compiled tree search (numba ``njit``).

The search keeps its states in node pools and simulates one state at a time. These
functions run a decision on row ``b`` of a ``(rows, F)`` facts / timers pair with the
kernel's own per-row functions (:func:`relplan.sim.kernel_pcg._apply_decision`, ``_wait``,
``_chain``, ``_cond``): the semantics are the engine's (docs/semantics.md), nothing here
re-implements them. Draws come from the kernel's PCG64 stream (``pcg`` non-empty) or from
``rng``; the order is this module's own (one uniform for the decision's outcome, then the
kernel's chaining draws for a one-row batch), so results agree with ``uct`` statistically,
not draw for draw.

``Scratch`` holds the work arrays ``_chain`` needs (made once per search call).
"""

from __future__ import annotations

import numpy as np

from relplan.sim import kernel_pcg as K
from relplan.sim.kernel_pcg import _cond, _draw, _holds, _outcome, njit

# The kernel's own per-row functions, compiled *inline* into the search: a call of a
# compiled function that takes the task's tuple of ~45 arrays costs a reference count per
# array and call, which doubled the cost of a simulated step. Same code, same semantics.
_chain = njit(nogil=True, inline="always")(getattr(K._chain, "py_func", K._chain))
_apply_decision = njit(nogil=True, inline="always")(
    getattr(K._apply_decision, "py_func", K._apply_decision)
)
_wait = njit(nogil=True, inline="always")(getattr(K._wait, "py_func", K._wait))

# End flags of a state (a node's ``flags``); 0 = running
RUNNING = 0
SUCCESS = 1
DEAD_END = 2
TRUNCATED = 3
STUCK = 4  # nothing applicable (WAIT off): the episode ends, worth nothing more
CHAINING = -1  # chaining did not converge (the planner raises ChainingError)


@njit(cache=True, nogil=True)
def make_scratch(kt):  # pragma: no cover - compiled
    """The work arrays of :func:`step_row` for task ``kt``."""
    r = max(kt.n_world, 1)
    width = kt.seg[4] - kt.seg[3] + kt.seg[3] - kt.seg[2] + kt.seg[1] - kt.seg[0]
    work = np.zeros(1, dtype=np.int64)
    live = np.zeros(1, dtype=np.int64)
    fire_e = np.empty((1, r), dtype=np.int64)
    fire_n = np.zeros(1, dtype=np.int64)
    bpos = np.empty(r * max(width, 1), dtype=np.int64)
    bf = np.empty(bpos.size, dtype=np.bool_)
    bt = np.empty(bpos.size)
    last_round = np.zeros(r, dtype=np.int64)
    hits = np.empty(max(kt.timer_cols.size, 1), dtype=np.int64)
    return work, live, fire_e, fire_n, bpos, bf, bt, last_round, hits


@njit(cache=True, nogil=True, inline="always")
def applicable_row(kt, facts, b, out):  # pragma: no cover - compiled
    """Fill ``out`` (D,) with the decisions applicable in row ``b``; return how many."""
    c = 0
    for d in range(kt.n_decisions):
        h = _holds(facts, b, kt.dec_pos_ptr, kt.dec_pos, kt.dec_neg_ptr, kt.dec_neg, d)
        out[d] = h
        if h:
            c += 1
    return c


@njit(cache=True, nogil=True, inline="always")
def step_row(kt, facts, timers, b, steps, d, rng, pcg, jumps, scratch):  # pragma: no cover
    """Decision ``d`` on row ``b`` (``steps`` decisions taken before it), then chaining.

    Returns (reward, flag, duration, random): the decision's reward, the end flag of the
    resulting state (RUNNING, SUCCESS, DEAD_END, TRUNCATED, or CHAINING when chaining did
    not converge), the time it took, and whether any random choice decided the outcome (a
    stochastic decision, or a world rule with several outcomes that fired)."""
    work, live, fire_e, fire_n, bpos, bf, bt, last_round, hits = scratch
    work[0] = b
    live[0] = 0
    u = _draw(rng, pcg)
    duration = 0.0
    random = False
    if kt.has_wait and d == 0:
        duration = _wait(kt, facts, timers, b, hits)
    else:
        e = kt.dec_eff0[d]
        if kt.dec_thr.shape[1] > 0:
            e += _outcome(kt.dec_thr, d, u)
            random = np.isfinite(kt.dec_thr[d, 0])
        _apply_decision(kt, facts, timers, b, e)
    status = _chain(
        kt, facts, timers, work, 1, live, rng, pcg, jumps, fire_e, fire_n, bf, bt, bpos, last_round
    )
    if status >= 0:
        return 0.0, CHAINING, duration, random
    if not random:
        for r in range(kt.n_world):
            if last_round[r] >= 0 and kt.world_random[r]:
                random = True
                break
    ok = kt.goal_col >= 0 and _cond(kt, facts, b, kt.goal_col)
    dead = False
    if not ok:
        for c in range(kt.dead_lo, kt.dead_hi):
            if _cond(kt, facts, b, c):
                dead = True
                break
    rew = -kt.step_cost - kt.time_cost * duration
    for j in range(kt.term_lo.size):
        for c in range(kt.term_lo[j], kt.term_hi[j]):
            if _cond(kt, facts, b, c):
                rew = rew + kt.term_value[j]
                break
    flag = RUNNING
    if ok:
        rew = rew + kt.goal_reward
        flag = SUCCESS
    elif dead:
        rew = rew - kt.dead_end_cost
        flag = DEAD_END
    elif steps + 1 >= kt.horizon:
        flag = TRUNCATED
    return rew, flag, duration, random


@njit(cache=True, nogil=True, inline="always")
def random_rollout(
    kt, facts, timers, b, steps, depth, rng, pcg, jumps, scratch, app
):  # pragma: no cover - compiled
    """Uniformly random decisions from row ``b`` (modified in place) until the episode
    ends or ``depth`` decisions were taken (``depth < 0``: no limit).

    Returns (return, disc, flag, taken, elapsed, last): the discounted return, the discount
    reached (for a tail value), the end flag (RUNNING when stopped by ``depth``), the
    decisions taken, the time they took and the last of them (-1: none)."""
    g = 0.0
    disc = 1.0
    t = 0
    elapsed = 0.0
    last = -1
    flag = RUNNING
    while depth < 0 or t < depth:
        c = applicable_row(kt, facts, b, app)
        if c == 0:
            flag = STUCK
            break
        k = int(_draw(rng, pcg) * c)
        d = 0
        seen = 0
        for a in range(kt.n_decisions):
            if app[a]:
                if seen == k:
                    d = a
                    break
                seen += 1
        r, flag, dur, _ = step_row(kt, facts, timers, b, steps + t, d, rng, pcg, jumps, scratch)
        if flag == CHAINING:
            return g, disc, flag, t, elapsed, last
        elapsed += dur
        last = d
        g += disc * r
        disc *= kt.gamma
        t += 1
        if flag != RUNNING:
            break
    return g, disc, flag, t, elapsed, last
