"""The THTS planner: the Python side of the compiled search (budget, tree reuse, Decision).

The search itself runs in numba-compiled code (:mod:`.search`) on the compiled engine's
tables of the task (:class:`relplan.sim.step.StepTask`). This class keeps the tree between
real steps, runs the budget (trials, or seconds in chunks of trials timed from here),
calls a Python :class:`~relplan.plan.heuristic.Heuristic` once per wave when one is
needed, and turns the root's statistics into a :class:`~relplan.plan.protocol.Decision`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.heuristic import Heuristic, risk_included
from relplan.plan.mc import rollout_task
from relplan.plan.protocol import Decision, argmax_ties, as_row, make_simulator_for
from relplan.plan.thts import search as S
from relplan.plan.thts.compiled_h import no_relaxed, relaxed_for, risk_only
from relplan.plan.thts.options import PRIORS, THTSOptions
from relplan.plan.thts.select import MAXUCT, MC
from relplan.plan.thts.step import DEAD_END, STUCK, SUCCESS, TRUNCATED
from relplan.plan.thts.tree import Tree, add_root, compact, find_reached, grow, make_tree
from relplan.plan.uct import default_timer_grid
from relplan.sim import reference as R
from relplan.sim import step as ST
from relplan.sim.batch import BatchState, Simulator
from relplan.sim.engine import FastEngine
from relplan.sim.kernel import HAVE_NUMBA, _chaining_error, _notice_compile, task_for
from relplan.sim.ref import as_ref
from relplan.sim.streams import base_from


class THTSPlanner:
    """Trial-based heuristic tree search, compiled (see :mod:`relplan.plan.thts`)."""

    name = "thts"

    def __init__(
        self,
        task: GroundTask,
        options: THTSOptions | None = None,
        heuristic: Heuristic | None = None,
        engine: str = "auto",
        simulator: Simulator | None = None,
        relaxation: Heuristic | None = None,
    ):
        """``relaxation``: a relaxation heuristic compiled beside a Python ``heuristic``
        (a learned one), the values mixed by ``options.learned_weight``
        (:func:`.compiled_h.queue_terms`); ignored with a relaxation or an exact
        ``heuristic``."""
        self.task = task
        self.options = opts = options or THTSOptions()
        if engine not in ("auto", "numba"):
            raise ValueError(
                f"thts runs its own compiled search on the engine's tables: engine {engine!r} "
                "does not apply (use auto or numba)"
            )
        if engine == "numba" and not HAVE_NUMBA:
            raise ValueError("engine numba needs the numba package: pip install 'relplan[fast]'")
        if opts.init == "heuristic" and heuristic is None:
            raise ValueError("init 'heuristic' needs a heuristic (name one with --heuristic)")
        sim = simulator if simulator is not None else make_simulator_for(rollout_task(task, opts))
        if not isinstance(sim, FastEngine):
            raise ValueError("thts needs the fast engine's tables (the reference cannot serve it)")
        self.sim = sim
        self.st = st = task_for(sim)
        # a relaxation heuristic runs inside the compiled search (values and dead-end
        # labels); any other is asked, once per wave, where a value is wanted: truncated
        # leaves or initialisation
        rx = relaxed_for(heuristic, st, opts.risk)
        wanted = opts.depth is not None or opts.init == "heuristic"
        self.heuristic = heuristic if (rx is None and wanted) else None
        # the relaxation's share of a learned value (0: the learned value alone)
        self.mixed = 0.0
        exact = risk_included(heuristic)
        if rx is None and self.heuristic is not None and relaxation is not None and not exact:
            rx = relaxed_for(relaxation, st, opts.risk)
            if rx is None:
                raise ValueError(
                    f"thts mixes a learned value with a relaxation heuristic, not with "
                    f"{getattr(relaxation, 'name', relaxation)!r} (use goal-count, hmax, hadd "
                    "or hff)"
                )
            self.mixed = 1.0 - opts.learned_weight
        elif rx is None and self.heuristic is not None and opts.risk and not exact:
            # a Python heuristic gets the same risk treatment: an h_max relaxation alongside
            # it labels the dead ends it proves and weighs the running activities' risk into
            # the values the heuristic gives (compiled_h.learned_terms)
            rx = risk_only(task, st)
        self.rx = rx if rx is not None else no_relaxed()
        # the risk of running activities is valued (with risk on, activities with rules at
        # their ends, and a heuristic whose values do not already include it)
        self.values_risk = bool(self.rx.risk.on[0])
        self.gamma = float(task.options.discount)
        self.par = np.zeros(S.N_PAR)
        self.par[S.P_BACKUP] = MAXUCT if opts.backup == "maxuct" else MC
        self.par[S.P_EXPLORATION] = opts.exploration
        self.par[S.P_DEPTH] = -1 if opts.depth is None else opts.depth
        self.par[S.P_INIT] = 1 if opts.init == "heuristic" else 0
        self.par[S.P_INIT_VISITS] = opts.init_visits
        self.par[S.P_PRIOR] = PRIORS.index(opts.init_prior)
        self.par[S.P_HAS_H] = 1.0 if self.heuristic is not None else 0.0
        self.par[S.P_SOLVE] = 1.0 if opts.solve else 0.0
        self.par[S.P_LOOPS] = 1.0 if opts.loops else 0.0
        self.par[S.P_INIT_SAMPLES] = opts.init_samples
        self.par[S.P_INIT_ENDS] = 1.0 if opts.init_ends else 0.0
        # chance nodes key continuous draws on a timer grid (relplan.plan.thts.tree)
        grid = default_timer_grid(task) if opts.timer_grid is None else opts.timer_grid
        self.grid = float(grid or 0.0)
        self.par[S.P_GRID] = self.grid
        self.par[S.P_MIX] = 1.0 - self.mixed
        # with heuristic initialisation no leaf is rolled out: None tells numba so, and the
        # default planner's first run does not compile the rollout (search.descend)
        self.roll = None if opts.init == "heuristic" else np.int64(0)
        # trials per real step (the task's size decides with an effort; options.trials_for)
        self.trials = opts.trials_for(st.n_decisions)
        if opts.wave is not None:
            self.wave = opts.wave
        elif self.heuristic is not None:
            self.wave = max(1, round(math.sqrt(self.trials)))
        else:
            self.wave = 1
        d = st.n_decisions
        entries = self.wave * (d * opts.init_samples if opts.init == "heuristic" else 1)
        self.wv = S.make_wave(st, self.wave, max(entries, d * opts.init_samples), opts.init_samples)
        self.scratch = ST.scratch_for(st)
        self.tree: Tree = self._empty_tree()
        self.root = -1
        self.reused = 0
        self._refs: tuple[Tree | None, object, object, object] | None = None  # _compiled's

    def _empty_tree(self) -> Tree:
        return make_tree(self.st.n_words, self.st.n_timers)

    def reset(self) -> None:
        self.tree = self._empty_tree()
        self.root = -1

    def node_state(self, node: int) -> BatchState:
        """Decision node ``node``'s state as a one-row batch (facts, timers, time, steps,
        last decision; the end flags from its flag)."""
        tree = self.tree
        facts = np.empty((1, self.st.n_facts), dtype=bool)
        timers = np.empty((1, self.st.n_facts))
        ST.decode(self.st, tree.words[node : node + 1], tree.timers[node : node + 1], facts, timers)
        flag = int(tree.flag[node])
        return BatchState(
            facts=facts,
            timers=timers,
            time=tree.time[node : node + 1].copy(),
            steps=tree.steps[node : node + 1].copy(),
            last=tree.last[node : node + 1].copy(),
            success=np.array([flag == SUCCESS]),
            dead_end=np.array([flag == DEAD_END]),
            truncated=np.array([flag in (TRUNCATED, STUCK)]),
        )

    # -- one real step ----------------------------------------------------------------

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        row = as_row(self.task, state)
        self._set_root(row)
        tree, root = self.tree, self.root
        self.reused = int(tree.n[root])
        trials = self._search(rng, self.trials, self.options.time_limit)
        tree, root = self.tree, self.root
        if tree.ncn[root] == 0:
            raise ValueError("the state has no applicable decision (is the episode over?)")
        return self._decision(rng, trials)

    def _set_root(self, row: BatchState) -> None:
        words, timers = ST.encode(self.st, row.facts, row.timers)
        words, timers = words[0], timers[0]
        steps = int(row.steps[0])
        if self.options.reuse and self.root >= 0:
            node = int(find_reached(self.tree, self.root, words, timers, steps, self.grid))
            # a node labelled solved before it was ever expanded (a dead end the relaxation
            # proved) has no decisions to recommend: the episode goes on, so start afresh
            if node >= 0 and not (self.tree.solved[node] and self.tree.cn0[node] < 0):
                self.tree, self.root = compact(self.tree, node)
                # on a timer grid the node stands for a cell: its statistics are kept, its
                # state becomes the one reached (the trials start from it)
                self.tree.timers[self.root] = timers
                self.tree.time[self.root] = float(row.time[0])
                return
        self.tree = self._empty_tree()
        self.root = int(
            add_root(
                self.tree, words, timers, float(row.time[0]), steps, int(row.last[0]), self.grid
            )
        )

    def _search(self, rng: np.random.Generator, n: int, limit: float | None) -> int:
        """Run trials until ``n`` are done (or ``limit`` seconds have passed); the count.
        Trial ``i`` draws from stream key ``i`` of a family drawn from ``rng`` (one 64-bit
        draw; :mod:`relplan.plan.thts.step`)."""
        base = np.uint64(base_from(rng))
        self.wv.trial[0] = 0
        done = 0
        start = time.perf_counter()
        chunk = 1
        while not self.tree.solved[self.root]:
            if limit is None:
                want = n - done
                if want <= 0:
                    break
            else:
                now = time.perf_counter()
                if done > 0 and now - start >= limit:
                    break
                if done > 0:
                    per = (now - start) / done
                    chunk = int(min(max(1, (start + limit - now) / per / 2), 4 * chunk + 1))
                want = chunk
            done += self._trials(want, base)
        return done

    def _trials(self, want: int, base: np.uint64) -> int:
        """Up to ``want`` trials (fewer if the root gets solved); grows the pools as needed."""
        d = self.st.n_decisions
        done = 0
        _notice_compile("tree search", S.search)
        while done < want and not self.tree.solved[self.root]:
            size = self.tree.size
            self.tree = grow(self.tree, int(size[0]) + 2, int(size[1]) + 2 * d + 1)
            if self.heuristic is None:
                k, status = self._compiled(want - done, base, self.wv.no_values, S.RUN)
            else:
                k, status = self._compiled(want - done, base, self.wv.no_values, S.DESCEND)
                self._compiled(int(k), base, self._values(), S.FINISH)
            done += int(k)
            if status == S.CHAINING:
                self._chaining_error()
            if status == S.FULL:
                size = self.tree.size
                self.tree = grow(self.tree, 2 * int(size[0]) + 2, 2 * int(size[1]) + 2 * d + 1)
        return done

    def _compiled(self, n: int, base: np.uint64, values: np.ndarray, mode: int) -> tuple[int, int]:
        """One call of the compiled :func:`.search.search` on this planner's tree."""
        # the tree, the wave and the relaxation cross as refs, one pointer each
        # (relplan.sim.ref: numba passes a NamedTuple as all of its ~350 arrays); a grown
        # tree is a new NamedTuple and needs a new ref
        if self._refs is None:
            self._refs = (None, None, as_ref(self.wv), as_ref(self.rx))
        if self._refs[0] is not self.tree:
            self._refs = (self.tree, as_ref(self.tree), *self._refs[2:])
        _, tree, wv, rx = self._refs
        return S.search(
            tree,
            self.st,
            self.root,
            n,
            self.wave,
            wv,
            np.ascontiguousarray(values, dtype=np.float64),  # one type: one compiled version
            self.par,
            base,
            self.scratch,
            rx,
            self.roll,
            mode,
        )

    def _values(self) -> np.ndarray:
        """The heuristic's values of the states the wave queued."""
        wv = self.wv
        m = int(wv.n_e[0])
        if m == 0 or self.heuristic is None:
            return np.zeros(1)
        facts = np.empty((m, self.st.n_facts), dtype=bool)
        timers = np.empty((m, self.st.n_facts))
        ST.decode(self.st, wv.e_words[:m], wv.e_timers[:m], facts, timers)
        bs = BatchState(
            facts=facts,
            timers=timers,
            time=wv.e_time[:m].copy(),
            steps=wv.e_steps[:m].copy(),
            last=wv.e_last[:m].copy(),
            success=np.zeros(m, dtype=bool),
            dead_end=np.zeros(m, dtype=bool),
            truncated=np.zeros(m, dtype=bool),
        )
        values = self.heuristic.state_values(bs, self.sim.applicable(bs))
        return np.ascontiguousarray(values, dtype=np.float64)

    def _chaining_error(self) -> None:
        sc = self.scratch
        self.reset()
        raise _chaining_error(self.sim, self.st, int(sc.rounds[0]), sc.last_round)

    def _decision(self, rng: np.random.Generator, trials: int) -> Decision:
        tree, root = self.tree, self.root
        d = self.st.n_decisions
        c0, k = int(tree.cn0[root]), int(tree.ncn[root])
        cn = np.arange(c0, c0 + k)
        actions = tree.c_action[cn]
        applicable = np.zeros(d, dtype=bool)
        applicable[actions] = True
        n = tree.c_n[cn]
        ni = tree.c_init_n[cn]
        solved = tree.c_solved[cn]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_c = np.where(n > 0, tree.c_w[cn] / np.maximum(n, 1), np.nan)
            if self.options.backup == "maxuct":
                q_c = np.where(n > 0, tree.c_q[cn], np.where(ni > 0, tree.c_init[cn], np.nan))
            else:
                q_c = np.where(
                    n + ni > 0,
                    (tree.c_w[cn] + tree.c_init[cn] * ni) / np.maximum(n + ni, 1),
                    np.nan,
                )
        q_c = np.where(solved, tree.c_q[cn], q_c)
        q, mean, best = (np.full(d, np.nan) for _ in range(3))
        visits = np.zeros(d, dtype=np.int64)
        q[actions] = q_c
        mean[actions] = mean_c
        best[actions] = np.where(n > 0, tree.c_best[cn], np.nan)
        visits[actions] = n
        known = ~np.isnan(q)
        action = argmax_ties(np.where(known, q, -np.inf), known & applicable, rng)
        return Decision(
            action=action,
            applicable=applicable,
            q=q,
            best=best,
            mean=mean,
            visits=visits,
            rollouts=trials,
            info={
                "reused_simulations": float(self.reused),
                "solved": float(bool(tree.solved[root])),
                "tree_nodes": float(tree.size[0]),
            },
        )

    # -- budget checks --------------------------------------------------------------------

    def seconds_per_trial(self, state: BatchState | R.State, trials: int = 20) -> float:
        """The cost of one trial from ``state``, measured (compiled code warmed up first) on a
        throwaway tree; the planner's own tree is left as it was."""
        saved = self.tree, self.root, self.reused
        rng = np.random.default_rng(0)
        try:
            self.reset()
            self._set_root(as_row(self.task, state))
            self._search(rng, 1, None)  # compiles (or loads the cache) on the first call
            self.reset()
            self._set_root(as_row(self.task, state))
            t = time.perf_counter()
            done = self._search(rng, trials, None)
            return (time.perf_counter() - t) / max(done, 1)
        finally:
            self.tree, self.root, self.reused = saved

    def check_time_limit(self, state: BatchState | R.State) -> None:
        """ValueError when ``time_limit`` is below the cost of one trial from ``state``."""
        limit = self.options.time_limit
        if limit is None:
            return
        cost = self.seconds_per_trial(state)
        if limit < cost:
            raise ValueError(
                f"time limit {limit:g} s is below the cost of one simulation on this task "
                f"({cost * 1000:.3g} ms measured from the start state): give at least "
                f"{cost:.2g} s per decision, or a budget in simulations (--rollouts)"
            )
