"""`mc`: the thesis's flat Monte-Carlo planner, and truncated rollouts with a heuristic.

At every real step the planner runs N rollouts from the current state, all N as **one
batch** on the simulator: each rollout takes a first action (uniformly random among the
applicable ones, as in the thesis, or round-robin), then uniformly random decisions until
the rollout ends (goal, dead end or horizon). Q(s, a) is the **max** return seen after
first action ``a`` (the thesis; ``backup="mean"`` averages instead) and the planner takes
the argmax.

Choices (see docs/planners.md):

- Horizon: by default every rollout gets the task's horizon counted from its own start,
  as the thesis's C++ rollouts had (100 decisions on toolbox); ``rollout_horizon=H`` gives
  it H decisions, and ``rollout_horizon="remaining"`` lets it inherit the real episode's
  step counter, so it ends where the real episode would (the finite-horizon returns of
  the task being solved, which late in an episode leaves the rollouts no time to find
  the goal).
- Ties between equal Q estimates go to a uniformly random action (drawn from the
  planner's generator, so still deterministic by seed); ``ties="first"`` takes the lowest
  decision index instead.
- Unexplored actions (applicable, but no rollout started with them, which happens when
  N is smaller than the number of applicable actions) get no estimate (NaN) and are never
  chosen while any action was explored.
- Truncated rollouts (``depth=k``): the first action and k-1 random decisions, then
  ``γ^k · V̂(s_k)`` is added (for an action-value heuristic ``max_a Q̂(s_k, a)``). A rollout
  that ends inside the k steps keeps its true return; ``thesis_terminal=True`` is the
  thesis's variant (ch. 5): such a rollout's return is discarded and replaced by
  ``γ^j · V̂(s_j)``, the heuristic's value of the state where it ended, ``j`` steps in.
- ``rollout_dead_ends=False`` runs the rollouts on the task without its dead-end
  conditions (as the thesis's C++ rollouts, which knew nothing of dead ends), while the
  real episode still ends at a dead end.

Engines: on the fast engine the rollout loop of :meth:`Rollouts.run` runs either as numpy
batch steps or, with ``engine="auto"`` when numba is installed (or ``engine="numba"``), in
the compiled kernel of :mod:`relplan.sim.kernel` (rollouts on all cores), which gives
bit-for-bit the same returns and final states for the same generator: every rollout draws
from its own counter-based stream (:mod:`relplan.sim.streams`), keyed by one 64-bit draw
of the planner's generator per planning step; ``engine="fast"`` keeps the numpy loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.heuristic import Heuristic
from relplan.plan.protocol import (
    Decision,
    argmax_ties,
    as_row,
    make_simulator_for,
    uniform_choice,
)
from relplan.sim import reference as R
from relplan.sim.batch import BatchState, Simulator
from relplan.sim.kernel import RolloutKernel, kernel_for
from relplan.sim.streams import CounterDraws, base_from, choose_kth, stream_keys

# Compact the working batch once fewer than this fraction of its rows are still running:
# stepping finished rows costs engine time, copying costs numpy time.
_COMPACT_BELOW = 0.5
REMAINING = "remaining"


@dataclass(frozen=True)
class RolloutOptions:
    """How a rollout runs after its first action (shared by mc and uct's leaf evaluation)."""

    depth: int | None = None  # None: to the end of the episode; k: k steps, then the heuristic
    thesis_terminal: bool = False
    rollout_dead_ends: bool = True
    # None: the task's horizon from the rollout's start (the thesis); an int: that many
    # decisions; "remaining": what is left of the real episode's horizon
    rollout_horizon: int | Literal["remaining"] | None = None

    def __post_init__(self) -> None:
        if self.depth is not None and self.depth < 0:
            raise ValueError(f"depth must not be negative (got {self.depth})")
        h = self.rollout_horizon
        if h is not None and h != REMAINING and not (isinstance(h, int) and h >= 1):
            raise ValueError(f"rollout_horizon must be at least 1 or {REMAINING!r} (got {h!r})")


@dataclass(frozen=True)
class MCOptions(RolloutOptions):
    rollouts: int = 100
    backup: Literal["max", "mean"] = "max"
    first_action: Literal["random", "round-robin"] = "random"
    ties: Literal["random", "first"] = "random"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.depth is not None and self.depth < 1:
            # the first action is one of the k steps: mc needs at least that one
            raise ValueError(f"depth must be at least 1 for mc (got {self.depth})")
        if self.rollouts < 1:
            raise ValueError(f"rollouts must be at least 1 (got {self.rollouts})")
        if self.backup not in ("max", "mean"):
            raise ValueError(f"backup must be max or mean (got {self.backup!r})")
        if self.first_action not in ("random", "round-robin"):
            raise ValueError(
                f"first_action must be random or round-robin (got {self.first_action!r})"
            )
        if self.ties not in ("random", "first"):
            raise ValueError(f"ties must be random or first (got {self.ties!r})")


def rollout_task(task: GroundTask, options: RolloutOptions) -> GroundTask:
    """The task rollouts run on (without dead ends when ``rollout_dead_ends`` is off)."""
    if options.rollout_dead_ends or not task.deadends:
        return task
    return dataclasses.replace(task, deadends=())


class Rollouts:
    """Runs batches of rollouts on one simulator and scores them (returns per row)."""

    def __init__(
        self,
        sim: Simulator,
        options: RolloutOptions,
        heuristic: Heuristic | None = None,
        kernel: RolloutKernel | None = None,
    ):
        self.sim = sim
        self.task = sim.task
        self.options = options
        self.heuristic = heuristic
        self.kernel = kernel  # the compiled loop for ``sim`` (None: numpy batch steps)
        self.gamma = float(sim.task.options.discount)
        self.steps_simulated = 0  # decisions simulated, for statistics

    def start(self, row: BatchState, n: int) -> BatchState:
        """``n`` copies of the one-row ``row``, with the step counter set for the horizon."""
        batch = row.take(np.zeros(n, dtype=np.int64))
        h = self.options.rollout_horizon
        if h != REMAINING:
            # truncation happens at steps >= horizon: leave exactly h decisions
            length = self.task.options.horizon if h is None else h
            batch.steps[:] = self.task.options.horizon - length
        return batch

    def run(
        self,
        batch: BatchState,
        rng: np.random.Generator,
        first: np.ndarray | None = None,
        depth_done: int = 0,
    ) -> np.ndarray:
        """Play the rows of ``batch`` out (in place) and return their (B,) returns.

        ``first`` are the rows' first decisions (random when None). ``depth_done`` decisions
        already count against ``depth`` (uct's tree steps do not: its leaves start fresh).
        Row ``b`` draws from stream key ``b`` of a family drawn from ``rng`` (one 64-bit
        draw; :mod:`relplan.sim.streams`), so its rollout does not depend on the others.
        """
        keys = stream_keys(base_from(rng), len(batch))
        if self.kernel is not None:
            return self._run_kernel(batch, keys, first, depth_done)
        opts = self.options
        n = len(batch)
        returns = np.zeros(n)
        ids = np.arange(n)  # row of ``work`` -> row of ``batch``
        work = batch
        disc = 1.0
        t = depth_done
        depth = opts.depth
        use_h = depth is not None and self.heuristic is not None
        alive = ~work.done
        while alive.any() and (depth is None or t < depth):
            if alive.sum() < _COMPACT_BELOW * len(work):
                keep = np.flatnonzero(alive)
                if work is not batch:  # rows finished in an earlier copy: hand them back
                    gone = np.flatnonzero(~alive)
                    _put_rows(batch, ids[gone], work.take(gone))
                work, ids, alive = work.take(keep), ids[keep], alive[keep]
                if first is not None:
                    first = first[keep]
            app = self.sim.applicable(work)
            stuck = alive & ~app.any(axis=1)
            if stuck.any():
                # nothing applicable (possible with WAIT off): the rollout ends here, worth
                # nothing more; marked truncated so that the simulator leaves it alone
                work.truncated[stuck] = True
                alive &= ~stuck
                if not alive.any():
                    break
            draws = CounterDraws(keys[ids], work.steps + 1)
            if first is not None:
                decisions = first
                first = None
            else:
                decisions = choose_kth(app, draws.policy(len(work)))
            r = self.sim.step(work, decisions, draws)
            self.steps_simulated += int(alive.sum())
            returns[ids[alive]] += disc * r[alive]
            if use_h and opts.thesis_terminal:
                ended = alive & (work.success | work.dead_end)
                if ended.any():
                    rows = np.flatnonzero(ended)
                    returns[ids[rows]] = disc * self.gamma * self._terminal_values(work.take(rows))
            disc *= self.gamma
            t += 1
            alive = ~work.done
        if use_h and alive.any():
            assert self.heuristic is not None
            keep = np.flatnonzero(alive)
            tail = work.take(keep)
            values = self.heuristic.state_values(tail, self.sim.applicable(tail))
            returns[ids[keep]] += disc * values
        # the rows of ``batch`` that were compacted away hold their final states already;
        # the ones still in ``work`` are copied back so callers see where every row ended
        if work is not batch:
            _put_rows(batch, ids, work)
        return returns

    def _run_kernel(
        self,
        batch: BatchState,
        keys: np.ndarray,
        first: np.ndarray | None,
        depth_done: int,
    ) -> np.ndarray:
        """:meth:`run` with the loop in the compiled kernel; the heuristic is evaluated here,
        on the same batches of states (same rows, same order) as the numpy loop uses."""
        assert self.kernel is not None
        opts = self.options
        res = self.kernel.run(batch, keys, first, opts.depth, depth_done)
        self.steps_simulated += res.simulated
        returns = res.returns
        if opts.depth is None or self.heuristic is None:
            return returns
        if opts.thesis_terminal:
            # the numpy loop replaces an ended rollout's return in the step it ended, one
            # heuristic call per step
            for t in np.unique(res.end_t[res.end_t >= 0]):
                rows = np.flatnonzero(res.end_t == t)
                disc = res.end_disc[rows[0]]
                returns[rows] = disc * self.gamma * self._terminal_values(batch.take(rows))
        keep = np.flatnonzero(~batch.done)
        if keep.size:
            tail = batch.take(keep)
            values = self.heuristic.state_values(tail, self.sim.applicable(tail))
            returns[keep] += res.disc[keep] * values
        return returns

    def _terminal_values(self, ended: BatchState) -> np.ndarray:
        """The heuristic's value of states where rollouts ended, as if they had not (the
        thesis's terminal-state rule); their applicable decisions are listed as usual."""
        assert self.heuristic is not None
        live = ended.copy()
        live.success[:] = False
        live.dead_end[:] = False
        live.truncated[:] = False
        return self.heuristic.state_values(live, self.sim.applicable(live))


def _put_rows(dst: BatchState, rows: np.ndarray, src: BatchState) -> None:
    for name in ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated"):
        getattr(dst, name)[rows] = getattr(src, name)


class MCPlanner:
    """The flat Monte-Carlo planner (see the module docstring)."""

    name = "mc"

    def __init__(
        self,
        task: GroundTask,
        options: MCOptions | None = None,
        heuristic: Heuristic | None = None,
        engine: str = "auto",
        simulator: Simulator | None = None,
    ):
        self.task = task
        self.options = options or MCOptions()
        # depth without a heuristic: k-step returns (as the `none` heuristic, V̂ = 0)
        self.heuristic = heuristic
        sim = (
            simulator
            if simulator is not None
            else make_simulator_for(rollout_task(task, self.options), engine)
        )
        # auto: the compiled rollout loop whenever it can run (numba installed, fast engine)
        kernel = kernel_for(sim) if engine in ("auto", "numba") else None
        if engine == "numba" and kernel is None:
            raise ValueError("engine numba needs numba installed and the fast engine")
        self.rollouts = Rollouts(sim, self.options, heuristic, kernel)

    def reset(self) -> None:
        pass

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        opts = self.options
        row = as_row(self.task, state)
        sim = self.rollouts.sim
        applicable = sim.applicable(row)[0]
        if not applicable.any():
            raise ValueError("the state has no applicable decision (is the episode over?)")
        n = opts.rollouts
        if opts.first_action == "round-robin":
            idx = np.flatnonzero(applicable)
            first = idx[np.arange(n) % idx.size]
        else:
            first = uniform_choice(np.broadcast_to(applicable, (n, applicable.size)), rng)
        batch = self.rollouts.start(row, n)
        returns = self.rollouts.run(batch, rng, first=first)
        # ``run`` leaves every row in its final state: its success flag says whether that
        # rollout reached the goal (within ``depth``, for truncated rollouts)
        return decision_from_returns(
            applicable,
            first,
            returns,
            opts.backup,
            rng if opts.ties == "random" else None,
            reached=batch.success,
        )


def decision_from_returns(
    applicable: np.ndarray,
    first: np.ndarray,
    returns: np.ndarray,
    backup: str,
    tie_rng: np.random.Generator | None,
    reached: np.ndarray | None = None,
) -> Decision:
    """Per-action statistics of a set of rollouts and the action they recommend.

    ``reached`` (one bool per rollout: it ended at the goal) gives the success counts."""
    d = applicable.size
    visits = np.bincount(first, minlength=d).astype(np.int64)
    successes = None
    if reached is not None:
        successes = np.bincount(first, weights=reached, minlength=d).astype(np.int64)
    sums = np.bincount(first, weights=returns, minlength=d)
    best = np.full(d, -np.inf)
    np.maximum.at(best, first, returns)
    tried = visits > 0
    mean = np.where(tried, sums / np.maximum(visits, 1), np.nan)
    best = np.where(tried, best, np.nan)
    q = best if backup == "max" else mean
    action = argmax_ties(np.where(tried, q, -np.inf), tried & applicable, tie_rng)
    return Decision(
        action=action,
        applicable=applicable.copy(),
        q=q.copy(),
        best=best,
        mean=mean,
        visits=visits,
        rollouts=int(first.size),
        successes=successes,
    )
