"""One simulated decision on one state, for the compiled tree search (numba ``njit``).

The search keeps its states in node pools as the compiled engine's bit words and timer
slots (:mod:`relplan.sim.step`) and simulates them with the engine's own per-state API:
:func:`relplan.sim.step.step` for a decision, :func:`relplan.sim.kernel.play` for a
random rollout. Both are compiled once, as separate functions shared with the rollout
kernel (and its cache), not inlined here: the search's own code stays small, so it
compiles in seconds (docs/planners.md).

**Draws** follow the engine's counter-based streams (:mod:`relplan.sim.streams`): trial
``i`` of a search has stream key ``i`` of a family drawn from the planner's generator
(one 64-bit draw per search), and a decision taken from a node at ``steps`` uses step
counter ``t = steps + 1`` on it: slot 0 for the choice of the decision (UCB1's random
untried pick or tie break here, the random policy's choice in the rollout that follows
the tree), slot 1 for its outcome, the round slots for chaining. Along a trial the step
counter only grows, so no draw is used twice; the results do not depend on how trials are
chunked or waved, only on the seed.
"""

from __future__ import annotations

import numpy as np

from relplan.sim import step as S
from relplan.sim.jit import njit
from relplan.sim.kernel import STUCK as KERNEL_STUCK
from relplan.sim.kernel import play

# End flags of a state (a node's ``flags``); 0 = running. The first four are the engine's
# step statuses (relplan.sim.step.LIVE, SUCCESS, DEAD_END, HORIZON).
RUNNING = S.LIVE
SUCCESS = S.SUCCESS
DEAD_END = S.DEAD_END
TRUNCATED = S.HORIZON
STUCK = 4  # nothing applicable (WAIT off): the episode ends, worth nothing more
CHAINING = -1  # chaining did not converge (the planner raises ChainingError)


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def step_node(st, words, timers, steps, d, key, sc):  # pragma: no cover - compiled
    """Decision ``d`` on the state ``words``/``timers`` (in place; ``steps`` decisions
    taken before it) on stream ``key``.

    Returns (reward, flag, duration, random): the decision's reward, the end flag of the
    resulting state (RUNNING, SUCCESS, DEAD_END, TRUNCATED, or CHAINING), the time it
    took, and whether any random choice decided the outcome (a stochastic decision, a
    world rule with several outcomes that fired, or a random-length activity started by
    either: its drawn length is part of the resulting state)."""
    for r in range(sc.last_round.size):
        sc.last_round[r] = -1
    # np.int64(d): a caller's literal (WAIT is decision 0) would type a second version of
    # the step, which compiled for 8 s
    rew, duration, status = S.step(st, words, timers, np.int64(d), key, steps + 1, sc)
    if status == S.CHAINING:
        return 0.0, CHAINING, duration, False
    random = False
    decision = not (st.has_wait and d == 0)
    if decision and st.dec_thr.shape[1] > 0:
        random = np.isfinite(st.dec_thr[d, 0])
    if not random and decision and st.has_random:
        # one outcome (dec_thr's first threshold is +inf): its effect row is dec_eff0[d]
        random = starts_random(st, st.dec_eff0[d])
    if not random:
        for r in range(st.n_world):
            if sc.last_round[r] >= 0:
                if st.world_random[r] or (st.has_random and starts_random(st, st.world_eff0[r])):
                    random = True
                    break
    return rew, status, duration, random


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def starts_random(st, e):  # pragma: no cover - compiled
    """Effect row ``e`` starts an activity whose length is drawn (a distribution)."""
    for j in range(st.st_ptr[e], st.st_ptr[e + 1]):
        if st.st_dist[j] >= 0:
            return True
    return False


@njit(cache=True, nogil=True, inline="always")
def rollout(st, words, timers, steps, depth, key, sc, idx):  # pragma: no cover - compiled
    """Random-policy decisions from the state (modified in place) until the episode ends
    or ``depth`` decisions were taken (``depth < 0``: no limit), on stream ``key`` from
    step counter ``steps``: the engine's own rollout (:func:`relplan.sim.kernel.play`).

    Returns (return, disc, flag, taken, elapsed, last): the discounted return, the discount
    reached (for a tail value), the end flag (RUNNING when stopped by ``depth``, STUCK,
    CHAINING), the decisions taken, the time they took and the last of them (-1: none)."""
    # np.int64(-1), not the literal: a literal argument types a second version of play
    g, disc, code, taken, elapsed, last, _ = play(
        st, words, timers, key, steps, 0.0, np.int64(-1), depth, sc, idx
    )
    if code == S.CHAINING:
        return g, disc, CHAINING, taken, elapsed, last
    if code == KERNEL_STUCK:
        return g, disc, STUCK, taken, elapsed, last
    return g, disc, code, taken, elapsed, last


@njit(cache=True, nogil=True, inline="always")
def unpack(st, words, timers, facts, ftimers):  # pragma: no cover - compiled
    """One state's words / timer slots into (F,) bool facts and (F,) timers (the layout
    of :class:`~relplan.sim.batch.BatchState` rows, which the relaxation reads)."""
    for f in range(st.n_facts):
        facts[f] = (words[f >> 6] >> np.uint64(f & 63)) & np.uint64(1) != np.uint64(0)
        ftimers[f] = 0.0
    for s in range(st.n_timers):
        ftimers[st.timer_fact[s]] = timers[s]


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def copy_into(dst, src):  # pragma: no cover - compiled
    """``dst[:] = src`` for 1-d arrays without numba's runtime (slice assignment needs it)."""
    for i in range(src.size):
        dst[i] = src[i]
