"""`uct`: Monte-Carlo tree search with UCB1, chance nodes, heuristic leaves and tree reuse.

The tree alternates decision nodes (a state) and chance nodes (a state and an action);
a chance node's children are keyed by the **resulting state** (facts and remaining
timers), so a stochastic decision or world rule grows one child per outcome seen, visited
in proportion to its sampled probability. WAIT is an ordinary decision.

One simulation (the budget unit, as one rollout in ``mc``) descends from the root, in
each node taking an untried action (uniformly random among them) or else the action
maximising UCB1::

    mean(a) + c · span · sqrt(ln N / n(a))

where ``span`` is the range of returns seen so far in the search (so ``c`` does not
depend on the domain's reward scale; ``c = exploration``, default 1.0). It stops at the
first new state, which is evaluated by a random rollout to the end of the episode (in the
compiled kernel when numba is installed), or, with ``depth=k``, by k random decisions plus
``γ^k · V̂`` from the heuristic (``depth=0``: the heuristic's value of the leaf itself).
Returns are backed up along the path.

Simulations run in *waves* of ``wave`` simulations that descend together as one batch
on the simulator (with a virtual visit per selection so that the simulations of a wave
spread out) and whose leaves are evaluated as one batch of rollouts; ``wave=1`` is
textbook sequential UCT. The default, ``round(sqrt(N))``, balances the two costs: a wave
is as slow as its longest rollout, and a wave's simulations do not see each other's
results. The action executed is the root action with the highest mean
return (ties random by seed). Every simulation of a wave draws its outcomes from its own
counter-based stream (:mod:`relplan.sim.streams`), keyed by one draw of the planner's
generator per wave. Between real steps the subtree of the actual outcome is
kept and searched further (``reuse=False`` starts afresh).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.heuristic import Heuristic
from relplan.plan.mc import RolloutOptions, Rollouts, rollout_task
from relplan.plan.protocol import TIE_TOLERANCE, Decision, argmax_ties, as_row, make_simulator_for
from relplan.sim import reference as R
from relplan.sim.batch import BatchState, Simulator
from relplan.sim.kernel import kernel_for
from relplan.sim.streams import CounterDraws, base_from, stream_keys


@dataclass(frozen=True)
class UCTOptions(RolloutOptions):
    rollouts: int = 100  # simulations per real step
    exploration: float = 1.0
    wave: int | None = None  # simulations per batch; None: round(sqrt(rollouts))
    reuse: bool = True
    # chance nodes key their children by timers rounded up to this grid (0: exact timers;
    # None: default_timer_grid(task), exact unless the task has continuous durations)
    timer_grid: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rollouts < 1:
            raise ValueError(f"rollouts must be at least 1 (got {self.rollouts})")
        if self.wave is not None and self.wave < 1:
            raise ValueError(f"wave must be at least 1 (got {self.wave})")
        if self.exploration < 0:
            raise ValueError(f"exploration must not be negative (got {self.exploration})")
        if self.timer_grid is not None and not self.timer_grid >= 0:
            raise ValueError(f"timer_grid must not be negative (got {self.timer_grid})")
        if self.rollout_horizon is not None:
            raise ValueError("uct searches within the episode's horizon: rollout_horizon is for mc")
        if self.thesis_terminal:
            raise ValueError("thesis_terminal is an mc option (the thesis's truncated rollouts)")


def state_key(bs: BatchState, b: int, grid: float | None = None) -> bytes:
    """Identifies row ``b``'s state among the outcomes of one (state, action) pair.

    Timers are rounded so that float noise in remaining durations does not split outcomes;
    with a ``grid`` they are rounded up to it, so that continuous durations (a new timer
    with every draw) give a chance node a bounded number of children: the states in one
    cell share a node, whose statistics then average over the cell."""
    if grid is not None:
        return bs.facts[b].tobytes() + np.ceil(bs.timers[b] / grid).astype(np.int64).tobytes()
    return bs.facts[b].tobytes() + np.round(bs.timers[b], 9).tobytes()


def default_timer_grid(task: GroundTask) -> float | None:
    """A quarter of the smallest mean among the task's continuous durations (None when it
    has none: exact timers, so fixed and discrete durations search as before)."""
    means = [d.mean for d in task.distributions() if not d.discrete]
    return min(means) / 4 if means else None


@dataclass(eq=False)
class Node:
    row: BatchState  # one row
    applicable: np.ndarray  # (D,) bool
    n: np.ndarray  # (D,) int64 completed simulations through each action
    w: np.ndarray  # (D,) sum of their returns
    best: np.ndarray  # (D,) max return
    virtual: np.ndarray  # (D,) int64 simulations of the current wave still under way
    total: int = 0  # simulations that reached this state (creation included)
    # action -> resulting-state key -> (child, reward of the transition)
    children: dict[int, dict[bytes, tuple[Node, float]]] = field(default_factory=dict)

    @classmethod
    def make(cls, row: BatchState, applicable: np.ndarray) -> Node:
        d = applicable.size
        return cls(
            row=row,
            applicable=applicable,
            n=np.zeros(d, dtype=np.int64),
            w=np.zeros(d),
            best=np.full(d, -np.inf),
            virtual=np.zeros(d, dtype=np.int64),
        )

    @property
    def terminal(self) -> bool:
        # a state where nothing is applicable (WAIT off) ends the episode too
        return bool(self.row.done[0]) or not self.applicable.any()

    def size(self) -> int:
        return 1 + sum(c.size() for out in self.children.values() for c, _ in out.values())


class UCTPlanner:
    """UCT over the simulator (see the module docstring)."""

    name = "uct"

    def __init__(
        self,
        task: GroundTask,
        options: UCTOptions | None = None,
        heuristic: Heuristic | None = None,
        engine: str = "auto",
        simulator: Simulator | None = None,
    ):
        self.task = task
        self.options = options or UCTOptions()
        self.heuristic = heuristic
        sim = (
            simulator
            if simulator is not None
            else make_simulator_for(rollout_task(task, self.options), engine)
        )
        self.sim = sim
        # auto: the leaves' rollouts in the compiled kernel whenever it can run
        kernel = kernel_for(sim) if engine in ("auto", "numba") else None
        if engine == "numba" and kernel is None:
            raise ValueError("engine numba needs numba installed and the fast engine")
        self.rollouts = Rollouts(sim, self.options, heuristic, kernel)
        self.gamma = float(task.options.discount)
        self.root: Node | None = None
        self.lo, self.hi = math.inf, -math.inf  # range of returns seen (UCB1's scale)
        self.reused = 0
        grid = self.options.timer_grid
        self.grid = default_timer_grid(task) if grid is None else (grid or None)

    def reset(self) -> None:
        self.root = None
        self.lo, self.hi = math.inf, -math.inf

    # -- the search ------------------------------------------------------------------------

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        row = as_row(self.task, state)
        root = self._reuse(row) if self.options.reuse else None
        self.reused = 0 if root is None else root.total
        if root is None:
            root = Node.make(row, self.sim.applicable(row)[0])
        if not root.applicable.any():
            raise ValueError("the state has no applicable decision (is the episode over?)")
        self.root = root
        left = self.options.rollouts
        wave = self.options.wave or max(1, round(math.sqrt(left)))
        while left > 0:
            w = min(wave, left)
            self._wave(root, w, rng)
            left -= w
        tried = root.n > 0
        mean = np.where(tried, root.w / np.maximum(root.n, 1), np.nan)
        best = np.where(tried, root.best, np.nan)
        action = argmax_ties(np.where(tried, mean, -np.inf), tried & root.applicable, rng)
        return Decision(
            action=action,
            applicable=root.applicable.copy(),
            q=mean.copy(),
            best=best,
            mean=mean,
            visits=root.n.copy(),
            rollouts=self.options.rollouts,
            info={"reused_simulations": float(self.reused)},
        )

    def _reuse(self, row: BatchState) -> Node | None:
        """The kept subtree for the state the real episode reached, if the search saw it."""
        if self.root is None:
            return None
        key = state_key(row, 0, self.grid)
        for outcomes in self.root.children.values():
            hit = outcomes.get(key)
            if hit is not None and int(hit[0].row.steps[0]) == int(row.steps[0]):
                return hit[0]
        return None

    def _select(self, node: Node, rng: np.random.Generator) -> int:
        n_eff = node.n + node.virtual
        untried = node.applicable & (n_eff == 0)
        if untried.any():
            idx = np.flatnonzero(untried)
            a = int(idx[rng.integers(idx.size)])
        else:
            # an action whose only simulations are still under way has no mean yet: give it
            # the node's mean, so only its exploration bonus (which shrinks) decides
            done = node.n > 0
            prior = node.w[done].sum() / node.n[done].sum() if done.any() else 0.0
            mean = np.where(done, node.w / np.maximum(node.n, 1), prior)
            span = self.hi - self.lo if self.hi > self.lo else 1.0
            total = max(1, int(n_eff[node.applicable].sum()))
            bonus = (
                self.options.exploration * span * np.sqrt(math.log(total) / np.maximum(n_eff, 1))
            )
            ucb = np.where(node.applicable, mean + bonus, -np.inf)
            top = ucb.max()
            tied = np.flatnonzero(ucb >= top - TIE_TOLERANCE * max(1.0, abs(top)))
            a = int(tied[rng.integers(tied.size)]) if tied.size > 1 else int(tied[0])
        node.virtual[a] += 1
        return a

    def _wave(self, root: Node, w: int, rng: np.random.Generator) -> None:
        """``w`` simulations from ``root``: descend together, evaluate leaves, back up."""
        paths: list[list[tuple[Node, int, float]]] = [[] for _ in range(w)]
        leaf_value = np.zeros(w)
        at = [root] * w
        rows = root.row.take(np.zeros(w, dtype=np.int64))
        keys = stream_keys(base_from(rng), w)  # simulation i's stream, down the tree
        active = np.arange(w)
        leaves: list[int] = []  # simulations whose new leaf needs a rollout
        leaf_batch: list[BatchState] = []
        while active.size:
            actions = np.array([self._select(at[i], rng) for i in active], dtype=np.int64)
            rewards = self.sim.step(rows, actions, CounterDraws(keys[active], rows.steps + 1))
            # new states, grouped: two simulations of a wave may reach the same new state
            fresh: dict[tuple[int, int, bytes], tuple[Node, list[int]]] = {}
            go_on: list[int] = []
            for j, i in enumerate(active):
                node, a, r = at[i], int(actions[j]), float(rewards[j])
                paths[i].append((node, a, r))
                key = state_key(rows, j, self.grid)
                hit = node.children.setdefault(a, {}).get(key)
                if hit is None:
                    fresh.setdefault((id(node), a, key), (node, []))[1].append(j)
                elif not hit[0].terminal:
                    at[i] = hit[0]
                    go_on.append(j)
                else:  # a known end of the episode, worth nothing beyond its reward
                    hit[0].total += 1
            if fresh:
                firsts = [js[0] for _, js in fresh.values()]
                new_rows = rows.take(firsts)
                app = self.sim.applicable(new_rows)
                for k, ((_, a, key), (node, js)) in enumerate(fresh.items()):
                    child = Node.make(new_rows.take([k]), app[k])
                    node.children[a][key] = (child, float(rewards[js[0]]))
                    child.total = len(js)  # every simulation that arrived here visited it
                    if not child.terminal:
                        for j in js:
                            leaves.append(int(active[j]))
                            leaf_batch.append(child.row)
            rows = rows.take(go_on)
            active = active[go_on]
        if leaves:
            batch = _concat(leaf_batch)
            leaf_value[np.array(leaves)] = self.rollouts.run(batch, rng)
        for i in range(w):
            g = float(leaf_value[i])
            for node, a, r in reversed(paths[i]):
                g = r + self.gamma * g
                node.virtual[a] -= 1
                node.n[a] += 1
                node.w[a] += g
                if g > node.best[a]:
                    node.best[a] = g
                node.total += 1
            self.lo, self.hi = min(self.lo, g), max(self.hi, g)


def _concat(rows: list[BatchState]) -> BatchState:
    names = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")
    return BatchState(*(np.concatenate([getattr(r, f) for r in rows]) for f in names))
