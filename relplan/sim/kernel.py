"""The compiled engine: random episodes and rollouts, row by row on all cores (numba).

Every command that simulates runs here when numba is importable (``relplan simulate``'s
episodes, the rollouts of ``mc`` and ``uct``); the numpy :class:`FastEngine` is the
fallback, the reference interpreter the semantics. Both loops are built on the per-state
step of :mod:`relplan.sim.step` (bit-word states, one decision at a time) and draw from the
counter-based streams of :mod:`relplan.sim.streams`: a row's draws depend only on its key
and its step counter, so the rows are independent, run under ``numba.prange`` on all
cores, and give the same results whatever the batch, the thread count or the engine
(the numpy engine and the reference follow the same streams; ``tests/sim/test_kernel.py``,
``tests/plan/test_mc_kernel.py``).

* :func:`random_episodes`: ``relplan simulate``'s random-policy episodes from the start
  state, one key per episode.
* :class:`RolloutKernel`: ``mc``'s and ``uct``'s rollouts from the rows of a
  :class:`~relplan.sim.batch.BatchState` (first decisions given or random, then the random
  policy, to the end or to depth k), leaving every row in its final state. Heuristic
  values are not computed here: the planner evaluates them on the final states.

World rules that do not reach a fixpoint are reported as the engine's
:class:`~relplan.sim.reference.ChainingError`, naming the rules that fired in the failing
row's last rounds (the row is replayed alone to find them: its draws are its own).

The first call in an installation compiles the loops (numba caches the machine code next
to the module; :func:`warmup` does it ahead, ``relplan warmup``); a one-line notice goes
to the ``relplan`` logger when the cache is missing. Without numba the module imports
(:data:`HAVE_NUMBA` False) and the planners use the numpy loop.
"""

from __future__ import annotations

import logging
import math
import os
import time
import weakref
from dataclasses import dataclass

import numpy as np

from relplan.sim import step as S
from relplan.sim.batch import BatchState
from relplan.sim.engine import FastEngine
from relplan.sim.reference import ChainingError
from relplan.sim.step import HAVE_NUMBA, StepTask, njit
from relplan.sim.streams import SLOT_POLICY

try:
    from numba import get_num_threads, prange, set_num_threads
except ImportError:  # without numba: plain loops
    prange = range

    def get_num_threads() -> int:
        return 1

    def set_num_threads(n: int) -> None:
        pass


log = logging.getLogger("relplan")

STUCK = 5  # play(): no decision was applicable (the row is marked truncated)
# The numpy engine names the rules that fired in the current and the last 8 chaining rounds.
_RECENT_ROUNDS = 8
# A batch is a candidate for the parallel region only when its expected work (rows times
# the decisions each may take: the depth limit, else the horizon left) reaches this many
# decisions and it has at least two rows per thread. A decision costs ~0.17 us of CPU
# (toolbox-horizon), so this is ~0.35 ms of serial work: below it the region's fixed cost
# outweighs the split, even on a quiet machine (benchmarks/bench_threads.py). Whether a
# candidate does run there is measured as it runs (RegionChoice, below).
PARALLEL_MIN_WORK = 2000
# What the notice says a part's first compile into an empty cache costs, in CPU seconds
# (user + sys; wall time is longer on a loaded machine): the rollout kernel (the loop a
# first `relplan simulate` or mc run needs, with the step it inlines), and the first
# planning run of the default planner (the tree search with the step and the relaxation
# heuristics it calls), measured with /usr/bin/time and a fresh NUMBA_CACHE_DIR on the
# 2-core machine of docs/planners.md ("Compile time, second pass").
# 2026-12-21, AMD EPYC, 2 cores, load 5-7: a first `relplan simulate` 28.6 s, a first
# `relplan run --planner mc` 22.5 s (24.2 s at load 7 at night). The default planner's
# first `relplan run`, night of 2026-12-21 (refs, docs/planners.md "Compile time, fourth
# pass"): 80.5 s at load 8-10, 0.41x of main before in the same minutes (197.4 s); main
# before took 102-131 s at load 1-4, so 42-54 s on a quieter machine: ~60 s said.
COMPILE_SECONDS = {"rollout kernel": 30, "tree search": 60}


@njit(cache=True, nogil=True, _nrt=False)
def play(st, w, tm, key, steps0, time0, first_d, limit, sc, idx):  # pragma: no cover
    """Random-policy decisions on one state in place (``w``, ``tm``) from step counter
    ``steps0``: the first decision is ``first_d`` (when >= 0) or random, then random ones,
    at most ``limit`` of them (-1: until the episode ends). Returns
    ``(ret, disc, code, n, time, last, end_disc)``: the discounted return, the discount
    after the last decision, the end code (:data:`relplan.sim.step.LIVE` when the limit
    was reached, else SUCCESS, DEAD_END, HORIZON, CHAINING or :data:`STUCK`), the
    decisions taken, the row's time, the last decision, the discount of the ending one."""
    ret = 0.0
    disc = 1.0
    n = 0
    tim = time0
    last = -1
    end_disc = 0.0
    code = S.LIVE
    while limit < 0 or n < limit:
        k = S._applicable_list(st, w, idx)
        if k == 0:
            code = STUCK
            break
        t = steps0 + n + 1
        if n == 0 and first_d >= 0:
            d = first_d
        else:
            d = idx[int(S.draw(key, t, SLOT_POLICY) * k)]
        r, dur, s = S._step(st, w, tm, d, key, t, sc)
        if s == S.CHAINING:
            code = S.CHAINING
            break
        ret += disc * r
        tim += dur
        last = d
        n += 1
        if s != S.LIVE:
            code = s
            end_disc = disc
            disc *= st.gamma
            break
        disc *= st.gamma
    return ret, disc, code, n, tim, last, end_disc


def _rollouts_impl(st, words, timers, steps, times, keys, first, limit):  # pragma: no cover
    n = words.shape[0]
    ret = np.zeros(n)
    disc = np.ones(n)
    code = np.zeros(n, dtype=np.int64)
    taken = np.zeros(n, dtype=np.int64)
    last = np.full(n, -1, dtype=np.int64)
    end_disc = np.zeros(n)
    for b in prange(n):
        sc = S.scratch(st)
        idx = np.empty(max(st.n_decisions, 1), dtype=np.int64)
        r, dc, c, k, tm, ld, ed = play(
            st, words[b], timers[b], keys[b], steps[b], times[b], first[b], limit, sc, idx
        )
        ret[b] = r
        disc[b] = dc
        code[b] = c
        taken[b] = k
        times[b] = tm
        last[b] = ld
        end_disc[b] = ed
    return ret, disc, code, taken, last, end_disc


def _episodes_impl(st, keys, words, timers):  # pragma: no cover
    n = keys.size
    ret = np.zeros(n)
    code = np.zeros(n, dtype=np.int64)
    taken = np.zeros(n, dtype=np.int64)
    times = np.zeros(n)
    for e in prange(n):
        sc = S.scratch(st)
        idx = np.empty(max(st.n_decisions, 1), dtype=np.int64)
        w = words[e]
        tm = timers[e]
        if S.start(st, w, tm, keys[e], sc) == S.CHAINING:
            code[e] = S.CHAINING
            continue
        r, _, c, k, t, _, _ = play(st, w, tm, keys[e], 0, 0.0, -1, -1, sc, idx)
        ret[e] = r
        code[e] = c
        taken[e] = k
        times[e] = t
    return ret, code, taken, times


# One compiled version of each loop, the parallel one: a batch not worth the threads runs
# it on one (numba.set_num_threads(1) around the call, as fast as a serial version within
# the noise at 1 to 1,000 rows), so a user who runs both small and large batches compiles
# each loop once, not twice.
_rollouts = njit(cache=True, nogil=True, parallel=True)(_rollouts_impl)
_episodes = njit(cache=True, nogil=True, parallel=True)(_episodes_impl)


def _call(fn, parallel: bool, *args):
    """``fn(*args)`` on all threads, or on one when not ``parallel``."""
    threads = get_num_threads() if HAVE_NUMBA else 1
    if parallel or threads == 1:
        return fn(*args)
    set_num_threads(1)
    try:
        return fn(*args)
    finally:
        set_num_threads(threads)


@njit(cache=True, nogil=True)
def _failure(st, w, tm, key, steps0, first_d, limit, from_start):  # pragma: no cover
    """Replay one row that failed to chain: (round it stopped at, last round per rule)."""
    sc = S.scratch(st)
    idx = np.empty(max(st.n_decisions, 1), dtype=np.int64)
    if from_start and S.start(st, w, tm, key, sc) == S.CHAINING:
        return sc.rounds[0], sc.last_round
    play(st, w, tm, key, steps0, 0.0, first_d, limit, sc, idx)
    return sc.rounds[0], sc.last_round


# -- the Python side --------------------------------------------------------------------------

_TASKS: weakref.WeakKeyDictionary[FastEngine, StepTask] = weakref.WeakKeyDictionary()


def task_for(engine: FastEngine) -> StepTask:
    """The engine's :class:`~relplan.sim.step.StepTask`, built once per engine."""
    st = _TASKS.get(engine)
    if st is None:
        st = S.step_task(engine)
        _TASKS[engine] = st
    return st


def use_parallel(rows: int, per_row: int, parallel: bool | None) -> bool:
    """Whether a batch of ``rows`` rows, each taking at most ``per_row`` decisions, runs on
    all threads: ``parallel`` when given, else when the work is worth a parallel region
    (:data:`PARALLEL_MIN_WORK`). The choice never changes results (rows draw from their
    own streams), only where the time goes."""
    if parallel is not None:
        return parallel
    threads = get_num_threads() if HAVE_NUMBA else 1
    return threads > 1 and rows >= 2 * threads and rows * per_row >= PARALLEL_MIN_WORK


# Whether a batch worth the parallel region (use_parallel) actually runs there is measured,
# not fixed: on a quiet machine the region gains ~25 % (mc at N = 100), but with the other
# core taken it waits at its barrier for the thread that core's scheduler holds back, and
# one decision then costs 2-2.5x the serial one (benchmarks/bench_threads.py). So each kind
# of batch keeps the wall time per decision of both ways, runs the faster, and re-times the
# other now and then: PROBE_FIRST batches after a change of mind, twice as many after every
# probe that confirms it, at most PROBE_LAST (so a probe that loses costs under 1 % when the
# load holds, and a change of load is noticed within PROBE_LAST batches). It changes its
# mind when two probes in a row beat the running way: one batch can be lucky. The choice never
# changes results: rows draw from their own streams.
PROBE_FIRST = 8
PROBE_LAST = 128
_SMOOTH = 0.25  # weight of the newest batch in the running way's estimate


class RegionChoice:
    """Serial or parallel for one kind of batch, by measured wall seconds per decision."""

    def __init__(self) -> None:
        self.cost = [math.nan, math.nan]  # [serial, parallel]: seconds per decision
        self.best = 1  # the way that runs (parallel until measured otherwise)
        self.batches = 0
        self.gap = PROBE_FIRST
        self.next_probe = 0
        self.switches = 0
        self.won = False  # the last probe beat the running way (one more must, to switch)

    def pick(self) -> bool:
        """Whether the next batch runs in the parallel region."""
        for way in (1, 0):  # time both ways first
            if math.isnan(self.cost[way]):
                return bool(way)
        if self.batches >= self.next_probe:
            return not self.best  # a probe of the other way
        return bool(self.best)

    def record(self, parallel: bool, seconds: float, decisions: int) -> None:
        """A batch that ran ``parallel`` (or not) took ``seconds`` for ``decisions``."""
        self.batches += 1
        if decisions <= 0:
            return
        way, c = int(parallel), seconds / decisions
        if way == self.best:
            old = self.cost[way]
            self.cost[way] = c if math.isnan(old) else old + _SMOOTH * (c - old)
            return
        # a probe (or the first batch of that way): its one timing against the running
        # way's estimate; an old estimate of it says nothing about the load now
        self.cost[way] = c
        if c < self.cost[self.best] or math.isnan(self.cost[self.best]):
            if self.won or math.isnan(self.cost[self.best]):
                self.best = way
                self.switches += 1
                self.gap = PROBE_FIRST
                self.won = False
            else:  # one batch can be lucky on a loaded machine: a second probe at once
                self.won = True
                self.next_probe = self.batches
                return
        else:
            self.won = False
            self.gap = min(2 * self.gap, PROBE_LAST)
        self.next_probe = self.batches + self.gap


def _chaining_error(engine: FastEngine, st: StepTask, rounds: int, last_round) -> ChainingError:
    looping = np.flatnonzero(np.asarray(last_round)[: st.n_world] >= rounds - _RECENT_ROUNDS)
    return ChainingError([engine.world_names[i] for i in looping], st.max_chaining)


_NOTICED: set[str] = set()


def silence_compile_notices() -> None:
    """No per-part compile notices in this process (``relplan warmup`` says it once for
    all, and must not tell its user to run ``relplan warmup``)."""
    _NOTICED.update(COMPILE_SECONDS)


def _notice_compile(part: str, *dispatchers) -> None:
    """One line on the ``relplan`` logger when ``part`` (a key of :data:`COMPILE_SECONDS`)
    is about to be compiled: once per part and process, when a dispatcher's cache index is
    missing."""
    if part in _NOTICED or not HAVE_NUMBA:
        return
    _NOTICED.add(part)
    for d in dispatchers:
        try:
            index = d._cache._cache_file._index_path
        except AttributeError:  # pragma: no cover - another numba's internals
            return
        if not os.path.exists(index):
            log.warning(
                "compiling the %s, once per installation, ~%d s of CPU "
                "(run `relplan warmup` to do it ahead)",
                part,
                COMPILE_SECONDS[part],
            )
            return


@dataclass
class KernelResult:
    returns: np.ndarray  # (B,) discounted returns of the decisions taken here
    disc: np.ndarray  # (B,) the discount after each row's last decision (for the tail value)
    simulated: int  # decisions simulated
    end_t: np.ndarray  # (B,) depth counter at which a row reached success / a dead end, else -1
    end_disc: np.ndarray  # (B,) the discount at that step


class RolloutKernel:
    """The compiled rollouts bound to one fast engine (its tables are built once)."""

    def __init__(self, engine: FastEngine, parallel: bool | None = None):
        self.engine = engine
        self.st = task_for(engine)
        self.parallel = parallel  # None: decided per batch (use_parallel, RegionChoice)
        # per kind of batch (rows to the power of two, depth-limited or not)
        self.choices: dict[tuple[int, bool], RegionChoice] = {}

    def run(
        self,
        batch: BatchState,
        keys: np.ndarray,
        first: np.ndarray | None,
        depth: int | None,
        depth_done: int,
    ) -> KernelResult:
        """Play ``batch``'s rows out in place: row ``b`` with stream key ``keys[b]``, first
        decision ``first[b]`` (random when None), then random ones, to the end or until
        ``depth`` decisions count (``depth_done`` of them already do)."""
        st = self.st
        n = len(batch)
        keys = np.ascontiguousarray(keys, dtype=np.uint64)
        if keys.shape != (n,):
            raise ValueError(f"expected {n} stream keys, got {keys.shape}")
        if first is None:
            first_arr = np.full(n, -1, dtype=np.int64)
        else:
            first_arr = np.ascontiguousarray(first, dtype=np.int64)
            if first_arr.shape != (n,):
                raise ValueError(f"expected {n} first decisions, got {first_arr.shape}")
            if n and (first_arr.min() < 0 or first_arr.max() >= st.n_decisions):
                raise ValueError(f"decision index out of range 0..{st.n_decisions - 1}")
        limit = -1 if depth is None else max(int(depth) - int(depth_done), 0)
        live = np.flatnonzero(~batch.done)
        words, tim = S.encode(st, batch.facts[live], batch.timers[live])
        steps = np.ascontiguousarray(batch.steps[live], dtype=np.int64)
        times = np.ascontiguousarray(batch.time[live], dtype=np.float64)
        saved = (words.copy(), tim.copy())
        left = st.horizon - int(steps.min()) if steps.size else 0
        per_row = max(1, left if limit < 0 else min(limit, left))
        _notice_compile("rollout kernel", _rollouts)
        parallel = use_parallel(live.size, per_row, self.parallel)
        choice = None
        if parallel and self.parallel is None:
            kind = (int(live.size).bit_length(), limit >= 0)
            choice = self.choices.get(kind)
            if choice is None:
                choice = self.choices[kind] = RegionChoice()
            parallel = choice.pick()
        # the first call in a process loads (or compiles) the loop: not a timing
        warm = bool(getattr(_rollouts, "overloads", True))
        t0 = time.perf_counter()
        ret, disc, code, taken, last, end_disc = _call(
            _rollouts,
            parallel,
            st,
            words,
            tim,
            steps,
            times,
            keys[live],
            first_arr[live],
            limit,
        )
        if choice is not None and warm:
            choice.record(parallel, time.perf_counter() - t0, int(taken.sum()))
        failed = np.flatnonzero(code == S.CHAINING)
        if failed.size:
            i = int(failed[0])
            b = live[i]
            rounds, last_round = _failure(
                st, saved[0][i], saved[1][i], keys[b], steps[i], first_arr[b], limit, False
            )
            raise _chaining_error(self.engine, st, int(rounds), last_round)
        facts = np.empty((live.size, st.n_facts), dtype=np.bool_)
        timers = np.empty((live.size, st.n_facts), dtype=np.float64)
        S.decode(st, words, tim, facts, timers)
        batch.facts[live] = facts
        batch.timers[live] = timers
        moved = taken > 0
        batch.time[live] = times
        batch.steps[live] = steps + taken
        batch.last[live[moved]] = last[moved]
        batch.success[live] = code == S.SUCCESS
        batch.dead_end[live] = code == S.DEAD_END
        batch.truncated[live] = (code == S.HORIZON) | (code == STUCK)
        returns = np.zeros(n)
        returns[live] = ret
        disc_all = np.ones(n)
        disc_all[live] = disc
        end_t = np.full(n, -1, dtype=np.int64)
        ended = (code == S.SUCCESS) | (code == S.DEAD_END)
        end_t[live[ended]] = int(depth_done) + taken[ended] - 1
        end_disc_all = np.zeros(n)
        end_disc_all[live] = end_disc
        return KernelResult(returns, disc_all, int(taken.sum()), end_t, end_disc_all)


@dataclass
class EpisodeArrays:
    """The outcome of :func:`random_episodes`, one entry per episode."""

    returns: np.ndarray
    code: np.ndarray  # SUCCESS, DEAD_END, HORIZON or STUCK
    decisions: np.ndarray
    time: np.ndarray


def random_episodes(
    engine: FastEngine, keys: np.ndarray, parallel: bool | None = None
) -> EpisodeArrays:
    """Random-policy episodes from the start state, episode ``e`` on stream ``keys[e]``."""
    st = task_for(engine)
    keys = np.ascontiguousarray(keys, dtype=np.uint64)
    words, tim = S.initial(st, keys.size)
    _notice_compile("rollout kernel", _episodes)
    parallel = use_parallel(keys.size, st.horizon, parallel)
    ret, code, taken, times = _call(_episodes, parallel, st, keys, words, tim)
    failed = np.flatnonzero(code == S.CHAINING)
    if failed.size:
        w, t = S.initial(st, 1)
        rounds, last_round = _failure(st, w[0], t[0], keys[failed[0]], 0, -1, -1, True)
        raise _chaining_error(engine, st, int(rounds), last_round)
    return EpisodeArrays(ret, code, taken, times)


def kernel_for(engine: object, parallel: bool | None = None) -> RolloutKernel | None:
    """A kernel for ``engine`` when it is the fast engine and numba is installed."""
    if HAVE_NUMBA and isinstance(engine, FastEngine):
        return RolloutKernel(engine, parallel)
    return None


# -- compiling ahead of use ------------------------------------------------------------------

# A two-coin task that exercises every part of the kernel (decisions, WAIT, an activity with
# two outcomes, chaining, goal, dead end, horizon): the kernel's machine code depends on the
# argument types only, so compiling it on this task compiles it for every task.
_WARMUP_RULES = """
domain warmup
types { coin }
objects { C1, C2 : coin }
predicates { (heads coin) (lost coin) }
activities { (flipping coin) }
options { wait = on  discount = 0.9  horizon = 12 }
rewards { goal = 10  step_cost = 1  time_cost = 0  dead_end = 10 }
DecisionRule flip {
  X: coin
  { (flipping X)! (heads X)! }
  { (flipping X)=1.0 }
}
Rule landed {
  X: coin
  { (Terminate flipping X) }
  { (Terminate flipping X)! (flipping X)! (heads X) }
  { (Terminate flipping X)! (flipping X)! (lost X) }
  p=[.6 .4]
}
start { }
goal { (heads C1) (heads C2) }
deadend lost { X: coin { (lost X) } }
"""


def warmup() -> float:
    """Compile (or load from numba's cache) every loop of the compiled engine; returns the
    seconds it took. ``relplan warmup`` calls it once after installation."""
    t0 = time.perf_counter()
    if not HAVE_NUMBA:
        return 0.0
    from relplan.ground import ground
    from relplan.lang.load import load_text

    result = load_text(_WARMUP_RULES, name="<warmup>")
    assert result.domain is not None, [d.headline() for d in result.diagnostics]
    engine = FastEngine(ground(result.domain))
    keys = np.arange(1, 9, dtype=np.uint64)
    for parallel in (False, True):
        random_episodes(engine, keys, parallel)
        kernel = RolloutKernel(engine, parallel)
        batch = engine.reset(8, np.random.default_rng(0))
        kernel.run(batch, keys, None, None, 0)
        kernel.run(engine.reset(8, np.random.default_rng(0)), keys, np.zeros(8, np.int64), 2, 0)
    st = task_for(engine)
    w, tm = S.initial(st, 1)
    sc = S.scratch(st)
    S.start(st, w[0], tm[0], keys[0], sc)
    idx = np.empty(st.n_decisions, dtype=np.int64)
    S.applicable_list(st, w[0], idx)
    d = S.policy_choice(st, w[0], idx, keys[0], 1)
    S.step(st, w[0], tm[0], d, keys[0], 1, sc)
    _failure(st, w[0], tm[0], keys[0], 0, -1, 1, True)
    return time.perf_counter() - t0
