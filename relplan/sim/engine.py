"""The fast batched engine: the grounded task compiled into index and mask form.

:class:`FastEngine` implements the :class:`relplan.sim.batch.Simulator` protocol with the
semantics of :mod:`relplan.sim.reference` (see docs/semantics.md), vectorised across the
rows of a :class:`~relplan.sim.batch.BatchState` with numpy. It consumes random draws in
exactly the reference's order, so both engines driven by the same draws produce the same
states, rewards and end flags (``tests/sim/test_agreement.py``).

Representation, chosen by measurement (``benchmarks/bench_engine.py``; figures and the
reasoning in docs/semantics.md):

* **Conjunctions** (decision and world-rule preconditions, goal, dead ends, reward terms)
  are one product ``W x facts == target`` with ``W[c, f]`` = +1 for a positive literal and
  -1 for a negative one: the sum reaches the number of positive literals exactly when every
  positive fact is present and no negative one is. ``W`` is an int8 CSR matrix, the bool
  facts are read as int8, and scipy's CSR kernel is called directly: no BLAS, and the cost
  grows with the number of literals, not with facts x rules. A dense float32 BLAS product
  (``dense=True``) is no faster at toolbox size, slower beyond it, and erratic with
  multi-threaded OpenBLAS on a shared machine; uint64 bitsets (broadcast AND/compare over
  ``(B, rules, words)``) cost ~10x more.
* **One product per chaining round** gives the firing world rules, the conditions and the
  decisions' applicability of that round's rows; rows the round leaves unchanged are final,
  so the end checks need no extra pass and ``applicable()`` after ``step()`` is served from
  it (only while the batch's facts and done flags are unchanged: they are compared).
* **Effects** are padded index lists (deletes, timer deletes, adds/starts, timer starts)
  applied with flat fancy indexing: the work is proportional to the literals touched.
* **Chaining** works on the (row, rule) pairs that fire and detects change on the touched
  positions only; **WAIT** works on the running timers only.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

try:  # scipy's CSR x dense kernel without the operator's Python dispatch (~45 us a call)
    from scipy.sparse._sparsetools import csr_matvecs as _csr_matvecs
except ImportError:  # pragma: no cover - a scipy without the private module
    _csr_matvecs = None

from relplan.ground.durations import Distribution, encode, lengths
from relplan.ground.task import Effect, GroundRule, GroundTask
from relplan.sim.batch import BatchDraws, BatchState, as_draws
from relplan.sim.reference import EPS, IDLE_WAIT, ChainingError
from relplan.sim.streams import check_length_slots


class ConjunctionMatrix:
    """Evaluates ``C`` ground conjunctions over ``F`` facts for many rows at once.

    ``holds(facts)`` takes (k, F) bool rows and returns (C, k) bool, conjunction-major:
    scipy's CSR kernel wants the rows' facts fact-major, and handing back the product in
    its own layout saves a second transpose.
    """

    def __init__(
        self,
        n_facts: int,
        conjunctions: Sequence[tuple[Sequence[int], Sequence[int]]],
        dense: bool = False,
    ):
        self.n_facts = n_facts
        self.n = len(conjunctions)
        rows: list[int] = []
        cols: list[int] = []
        vals: list[int] = []
        target = np.zeros(self.n, dtype=np.int64)
        widest = 0
        for c, (pos, neg) in enumerate(conjunctions):
            pos_set, neg_set = set(pos), set(neg)
            target[c] = len(pos_set)
            widest = max(widest, len(pos_set), len(neg_set))
            for f in pos_set:
                rows.append(c)
                cols.append(f)
                vals.append(1)
            for f in neg_set:
                rows.append(c)
                cols.append(f)
                vals.append(-1)
        # Partial sums stay within [-len(neg), len(pos)], so int8 is exact up to 127
        # literals of a sign; the bool facts are then used as int8 without a conversion.
        self.dtype = np.int8 if widest <= 127 else np.int32
        # A fact both required and forbidden sums to 0 and the target cannot be reached:
        # such a conjunction never holds, as in the reference.
        wt = sp.coo_matrix(
            (
                np.array(vals, dtype=self.dtype),
                (np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)),
            ),
            shape=(self.n, n_facts),
        ).tocsr()
        wt.sum_duplicates()
        wt.indptr = wt.indptr.astype(np.int32)  # one index type for the kernel call
        wt.indices = wt.indices.astype(np.int32)
        self.wt = wt
        self.target = target.astype(self.dtype)[:, None]
        self.dense = dense
        if dense:
            self.w = np.asarray(wt.todense().T, dtype=np.float32)

    def holds(self, facts: np.ndarray) -> np.ndarray:
        """(k, F) bool -> (C, k) bool: which conjunctions hold in each row."""
        if self.n == 0:
            return np.zeros((0, facts.shape[0]), dtype=bool)
        if self.dense:
            return ((facts.astype(np.float32) @ self.w) == self.target.T).T
        if self.dtype == np.int8:
            x = np.ascontiguousarray(facts.T).view(np.int8)
        else:
            x = np.ascontiguousarray(facts.T, dtype=self.dtype)
        if _csr_matvecs is None:
            return (self.wt @ x) == self.target
        k = facts.shape[0]
        y = np.zeros((self.n, k), dtype=self.dtype)
        wt = self.wt
        _csr_matvecs(self.n, self.n_facts, k, wt.indptr, wt.indices, wt.data, x.ravel(), y.ravel())
        return y == self.target

    def __call__(self, facts: np.ndarray) -> np.ndarray:
        """(k, F) bool -> (k, C) bool."""
        return np.ascontiguousarray(self.holds(facts).T)


class _EffectTable:
    """Every outcome of every rule as padded index lists, one row per effect.

    The four lists (deletes, timer deletes, adds and starts, timer starts) sit side by side
    in one matrix so that picking the rows of many effects costs two ``np.take`` calls."""

    def __init__(self, effects: Sequence[Effect], timer_facts: set[int]):
        dels = [sorted(set(e.deletes)) for e in effects]
        lists = [
            dels,
            # Deleting a running activity also drops its timer (only timer facts need it).
            [[f for f in d if f in timer_facts] for d in dels],
            [sorted(set(e.adds) | {f for f, _ in e.starts}) for e in effects],
            [[f for f, _ in e.starts] for e in effects],
        ]
        widths = [max((len(x) for x in kind), default=0) for kind in lists]
        bounds = np.cumsum([0, *widths])
        self.segments = [
            slice(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        self.idx = np.zeros((len(effects), int(bounds[-1])), dtype=np.int64)
        self.ok = np.zeros((len(effects), int(bounds[-1])), dtype=bool)
        for seg, kind in zip(self.segments, lists, strict=True):
            for i, x in enumerate(kind):
                self.idx[i, seg.start : seg.start + len(x)] = x
                self.ok[i, seg.start : seg.start + len(x)] = True
        self.st_dur = np.zeros((len(effects), widths[3]), dtype=np.float64)
        for i, e in enumerate(effects):
            for j, (_, d) in enumerate(e.starts):
                self.st_dur[i, j] = d
        # Random lengths: the distribution of each start (-1: fixed), into ``dists``.
        self.dists: list[Distribution] = []
        number: dict[Distribution, int] = {}
        self.st_dist = np.full((len(effects), widths[3]), -1, dtype=np.int64)
        for i, e in enumerate(effects):
            drawn = dict(e.random_starts)
            for j, (f, _) in enumerate(e.starts):
                if f in drawn:
                    self.st_dist[i, j] = number.setdefault(drawn[f], len(number))
        self.dists = list(number)
        self.random = bool(self.dists)
        self.encoded = encode(self.dists)

    def positions(self, base: np.ndarray, e: np.ndarray):
        """Flat positions touched by effects ``e`` applied to rows starting at ``base``:
        (deletes, timer deletes, adds and starts, timer starts, their durations)."""
        idx = self.idx.take(e, axis=0) + base[:, None]
        ok = self.ok.take(e, axis=0)
        d, t, a, st = self.segments
        st_ok = ok[:, st]
        return (
            idx[:, d][ok[:, d]],
            idx[:, t][ok[:, t]],
            idx[:, a][ok[:, a]],
            idx[:, st][st_ok],
            self.st_dur.take(e, axis=0)[st_ok],
        )

    def draw(
        self, e: np.ndarray, starts: np.ndarray, durs: np.ndarray, n_facts: int, draws: BatchDraws
    ) -> None:
        """Replace, in ``durs``, the lengths of the random starts among ``starts`` (the flat
        positions :meth:`positions` gave for effects ``e``) by drawn ones: one uniform per
        (row, fact) pair, asked in flat (= row-then-fact) order."""
        st = self.segments[3]
        dist = self.st_dist.take(e, axis=0)[self.ok.take(e, axis=0)[:, st]]
        rand = dist >= 0
        if not rand.any():
            return
        pos = starts[rand]
        uniq, inv = np.unique(pos, return_inverse=True)
        u = np.asarray(draws.lengths(uniq // n_facts, uniq % n_facts))
        durs[rand] = lengths(self.encoded, dist[rand], u[inv])


def _thresholds(rules: Sequence[GroundRule]) -> np.ndarray:
    """Cumulative outcome probabilities per rule, summed in the reference's order; padded
    with +inf. The outcome for uniform u is the number of thresholds <= u."""
    width = max((len(r.probabilities) - 1 for r in rules), default=0)
    out = np.full((len(rules), width), np.inf)
    for i, r in enumerate(rules):
        acc = 0.0
        for j, p in enumerate(r.probabilities[:-1]):
            acc += p
            out[i, j] = acc
    return out


class FastEngine:
    """The :class:`~relplan.sim.batch.Simulator` protocol, vectorised across rows.

    ``dense=True`` evaluates conjunctions with a dense float32 BLAS product instead of the
    sparse int8 one (kept for measurement; see the module docstring). An engine keeps the
    applicability its last step computed, so share one between threads only with a lock
    (or give each thread its own; building one is cheap).
    """

    def __init__(self, task: GroundTask, dense: bool = False):
        self.task = task
        opts = task.options
        self.n_facts = F = task.n_facts
        self.n_decisions = task.n_decisions
        self.n_world = len(task.world_rules)
        self.has_wait = task.wait_index is not None
        self.max_chaining = opts.max_chaining
        self.horizon = opts.horizon

        decisions = [(d.pre_pos, d.pre_neg) for d in task.decisions]  # WAIT: empty, holds
        self.decision_matrix = ConjunctionMatrix(F, decisions, dense)

        # Conditions checked after each decision: goal, dead ends, reward terms.
        conds: list[tuple[Sequence[int], Sequence[int]]] = []
        self.goal_col = -1
        if task.goal_reachable:
            self.goal_col = len(conds)
            conds.append((task.goal.pos, task.goal.neg))
        dead_lo = len(conds)
        conds += [(c.pos, c.neg) for c in task.deadends]
        self.dead_cols = slice(dead_lo, len(conds))
        self.has_deadends = len(task.deadends) > 0
        self.terms: list[tuple[float, slice]] = []
        for term in task.reward_terms:
            lo = len(conds)
            conds += [(c.pos, c.neg) for c in term.conjunctions]
            self.terms.append((term.value, slice(lo, len(conds))))
        self.n_conds = len(conds)
        # One product per chaining round answers three questions for the round's rows:
        # which world rules fire, which conditions hold, which decisions are applicable
        # (the last two are final for every row that the round leaves unchanged).
        world = [(r.pre_pos, r.pre_neg) for r in task.world_rules]
        self.round_matrix = ConjunctionMatrix(F, world + conds + decisions, dense)
        self._cond_rows = slice(self.n_world, self.n_world + self.n_conds)
        self._dec_rows = slice(self.n_world + self.n_conds, None)

        timer_facts = {
            f for r in (*task.decisions, *task.world_rules) for o in r.outcomes for f, _ in o.starts
        }
        timer_facts |= {f for f, _ in task.init_timers}
        self.timer_cols = np.array(sorted(timer_facts), dtype=np.int64)
        missing = [task.facts[f] for f in self.timer_cols if int(f) not in task.terminates]
        if missing:
            raise ValueError(f"activities without a Terminate fact: {', '.join(missing)}")
        self.term_of = np.array([task.terminates[int(f)] for f in self.timer_cols], dtype=np.int64)

        effects: list[Effect] = []
        self.dec_eff0 = np.zeros(self.n_decisions, dtype=np.int64)
        for d in task.decisions:
            self.dec_eff0[d.index] = len(effects)
            effects.extend(d.outcomes)
        self.world_eff0 = np.zeros(self.n_world, dtype=np.int64)
        for r in task.world_rules:
            self.world_eff0[r.index] = len(effects)
            effects.extend(r.outcomes)
        self.effects = _EffectTable(effects, timer_facts)
        self.dec_thr = _thresholds(task.decisions)
        self.world_thr = _thresholds(task.world_rules)
        self.world_names = [r.name for r in task.world_rules]

        self.init_facts = np.zeros(F, dtype=bool)
        self.init_facts[list(task.init)] = True
        self.init_timers = np.zeros(F, dtype=np.float64)
        for f, t in task.init_timers:
            self.init_facts[f] = True
            self.init_timers[f] = t
        init_dists = list(dict.fromkeys(d for _, d in task.init_random))
        self.init_dist = {f: init_dists.index(d) for f, d in task.init_random}
        self.init_encoded = encode(init_dists)
        if task.random_durations:
            check_length_slots(F, opts.max_chaining)
        # Applicability computed by the last step/reset: (facts, done, (B, D) bool). It is
        # served (once) by applicable() only when the batch's facts and done flags equal these.
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # -- the protocol ---------------------------------------------------------------------
    def reset(self, n: int, rng: np.random.Generator | BatchDraws) -> BatchState:
        draws = as_draws(rng)
        bs = BatchState.empty(n, self.n_facts)
        bs.facts[:] = self.init_facts
        bs.timers[:] = self.init_timers
        if self.task.init_random and n:
            facts = np.array([f for f, _ in self.task.init_random], dtype=np.int64)
            k = np.array([self.init_dist[f] for f in facts.tolist()], dtype=np.int64)
            u = np.asarray(draws.lengths(np.repeat(np.arange(n), facts.size), np.tile(facts, n)))
            bs.timers[:, facts] = lengths(self.init_encoded, np.tile(k, n), u).reshape(n, -1)
        if n:
            rows = np.arange(n)
            _, dec = self._chain(bs.facts, bs.timers, rows, draws, n)
            self._remember(bs, rows, dec)
        return bs

    def applicable(self, bs: BatchState) -> np.ndarray:
        done = bs.done
        c = self._cache
        if (
            c is not None
            and c[0].shape == bs.facts.shape
            and np.array_equal(c[1], done)
            and np.array_equal(c[0], bs.facts)
        ):
            self._cache = None  # served once: the caller owns the array from now on
            return c[2]
        if not done.any():
            return self.decision_matrix(bs.facts)
        out = np.zeros((len(bs), self.n_decisions), dtype=bool)
        rows = (~done).nonzero()[0]
        if rows.size:
            out[rows] = self.decision_matrix.holds(bs.facts[rows]).T
        return out

    def step(
        self, bs: BatchState, decisions: np.ndarray, rng: np.random.Generator | BatchDraws
    ) -> np.ndarray:
        draws = as_draws(rng)
        n = len(bs)
        u_dec = draws.decision(n)
        rewards = np.zeros(n)
        rows = (~bs.done).nonzero()[0]
        if rows.size == 0:
            return rewards
        _ensure_contiguous(bs)
        dec = np.asarray(decisions, dtype=np.int64).reshape(-1)
        if dec.shape[0] != n:
            raise ValueError(f"expected {n} decisions, got {dec.shape[0]}")
        # All rows live (the common case): slices instead of fancy indexing.
        sel: slice | np.ndarray = slice(None) if rows.size == n else rows
        dec = dec[sel]
        if dec.min() < 0 or dec.max() >= self.n_decisions:
            raise ValueError(f"decision index out of range 0..{self.n_decisions - 1}")
        facts, timers = bs.facts, bs.timers
        ff, tf = facts.reshape(-1), timers.reshape(-1)
        duration = np.zeros(rows.size)

        if self.has_wait:
            is_wait = dec == 0
            act = ~is_wait
            act_rows, act_dec = rows[act], dec[act]
        else:
            is_wait = None
            act_rows, act_dec = rows, dec
        if act_rows.size:
            e = self.dec_eff0[act_dec]
            if self.dec_thr.shape[1]:
                e = e + (u_dec[act_rows, None] >= self.dec_thr[act_dec]).sum(1)
            dels, tdels, sets, starts, durs = self.effects.positions(act_rows * self.n_facts, e)
            if self.effects.random:
                self.effects.draw(e, starts, durs, self.n_facts, draws)
            ff[dels] = False
            tf[tdels] = 0.0
            ff[sets] = True
            tf[starts] = durs  # one effect per row: its started facts are distinct
        if is_wait is not None and is_wait.any():
            duration[is_wait] = self._wait(ff, tf, facts, rows[is_wait])

        cond, dec_app = self._chain(facts, timers, rows, draws, n)

        success = cond[self.goal_col] if self.goal_col >= 0 else np.zeros(rows.size, bool)
        if self.has_deadends:
            dead = ~success & cond[self.dead_cols].any(0)
        else:
            dead = np.zeros(rows.size, dtype=bool)
        steps = bs.steps[sel] + 1
        trunc = ~(success | dead) & (steps >= self.horizon)

        o = self.task.options
        r = -o.step_cost - o.time_cost * duration
        # np.where keeps the reference's exact sums (x + 0.0 would turn -0.0 into 0.0).
        for value, cols in self.terms:
            r = np.where(cond[cols].any(0), r + value, r)
        r = np.where(success, r + o.goal_reward, r)
        r = np.where(dead, r - o.dead_end_cost, r)
        rewards[sel] = r

        bs.time[sel] += duration
        bs.steps[sel] = steps
        bs.last[sel] = dec
        bs.success[sel] = success
        bs.dead_end[sel] = dead
        bs.truncated[sel] = trunc
        self._remember(bs, rows, dec_app)
        return rewards

    # -- the steps of the semantics ---------------------------------------------------------
    def _wait(
        self, ff: np.ndarray, tf: np.ndarray, facts: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        """Advance each row's time to its next activity end; return the time that passed.
        Works on the few running timers only (located through their activity facts)."""
        cols = self.timer_cols
        w = np.full(rows.size, np.inf)
        if cols.size:
            # take whole rows, then the timer columns: ~5x faster than 2-d fancy indexing
            hit = facts.take(rows, axis=0)[:, cols].ravel().nonzero()[0]
            ri, ci = np.divmod(hit, cols.size)
            flat = rows[ri] * self.n_facts + cols[ci]
            t = tf[flat]
            run = t > 0
            ri, ci, flat, t = ri[run], ci[run], flat[run], t[run]
            np.minimum.at(w, ri, t)
            left = t - w[ri]
            ended = left <= EPS
            tf[flat] = np.where(ended, 0.0, left)
            ff[rows[ri[ended]] * self.n_facts + self.term_of[ci[ended]]] = True
        w[np.isinf(w)] = IDLE_WAIT
        return w

    def _chain(
        self,
        facts: np.ndarray,
        timers: np.ndarray,
        rows: np.ndarray,
        draws: BatchDraws,
        n: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Forward-chain world rules on ``rows`` (sorted) in rounds, as the reference does.
        Returns, for every row's final state, the conditions (C, len(rows)) and the
        decisions' applicability (D, len(rows)), both bool."""
        F, R = self.n_facts, self.n_world
        ff, tf = facts.reshape(-1), timers.reshape(-1)
        cond = np.empty((self.n_conds, rows.size), dtype=bool)
        dec = np.empty((self.n_decisions, rows.size), dtype=bool)
        active = rows
        all_rows = rows.size == n  # then a row's position in ``rows`` is its index
        where = None  # positions of ``active`` within ``rows`` (None: all of them)
        rounds = 0
        recent: deque[np.ndarray] = deque(maxlen=8)  # the rules fired in the last rounds
        while active.size:
            sat = self.round_matrix.holds(facts if active.size == n else facts.take(active, axis=0))
            if where is None:  # the first round covers all rows: keep views, no copies
                cond = sat[self._cond_rows]
                dec = sat[self._dec_rows]
            else:
                cond[:, where] = sat[self._cond_rows]
                dec[:, where] = sat[self._dec_rows]
            firing = sat[:R].ravel().nonzero()[0] if R else np.empty(0, np.int64)
            if firing.size == 0:
                break
            pr, pi = np.divmod(firing, active.size)
            if rounds > self.max_chaining:
                # Name every rule of the cycle: those that fired in the last rounds too.
                looping = np.unique(np.concatenate([*recent, pr]))
                raise ChainingError([self.world_names[i] for i in looping], self.max_chaining)
            recent.append(pr)
            u = np.asarray(draws.round(n, R))
            pb = active[pi]
            e = self.world_eff0[pr]
            if self.world_thr.shape[1]:
                up = u.reshape(-1)[pb * R + pr]  # flat: 2-d fancy indexing is slow
                if self.world_thr.shape[1] == 1:
                    e = e + (up >= self.world_thr[pr, 0])
                else:
                    e = e + (up[:, None] >= self.world_thr[pr]).sum(1)
            dels, tdels, sets, starts, durs = self.effects.positions(pb * F, e)
            if self.effects.random:
                self.effects.draw(e, starts, durs, F, draws)
            touched = np.concatenate((dels, sets))
            before_f, before_t = ff[touched], tf[touched]
            # All deletes, then all adds, then all starts; the longest start wins.
            ff[dels] = False
            tf[tdels] = 0.0
            ff[sets] = True
            if starts.size:
                tf[starts] = 0.0
                np.maximum.at(tf, starts, durs)
            changed = (ff[touched] != before_f) | (tf[touched] != before_t)
            mark = np.zeros(n, dtype=bool)
            mark[touched[changed] // F] = True
            active = mark.nonzero()[0]
            where = active if all_rows else np.searchsorted(rows, active)
            rounds += 1
        return cond, dec

    def _remember(self, bs: BatchState, rows: np.ndarray, dec: np.ndarray) -> None:
        """Keep the applicability of the rows' final states for the next applicable()."""
        done = bs.done
        if rows.size == len(bs):
            app = np.ascontiguousarray(dec.T)
        else:
            app = np.zeros((len(bs), self.n_decisions), dtype=bool)
            app[rows] = dec.T
        app[done] = False
        self._cache = (bs.facts.copy(), done, app)


def _ensure_contiguous(bs: BatchState) -> None:
    """The engine updates rows through flat views; give it C-contiguous arrays."""
    if not bs.facts.flags.c_contiguous or bs.facts.dtype != np.bool_:
        bs.facts = np.ascontiguousarray(bs.facts, dtype=bool)
    if not bs.timers.flags.c_contiguous or bs.timers.dtype != np.float64:
        bs.timers = np.ascontiguousarray(bs.timers, dtype=np.float64)
