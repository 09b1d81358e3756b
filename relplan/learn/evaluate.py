"""How close a heuristic comes to the optimal values V* where a planner asks for them.

χ (:mod:`relplan.learn.ridge`) judges a model on a dataset: states that a near-optimal
planner visited, with targets that are maxima over noisy rollouts. A truncated rollout
(``mc --depth k``) asks the heuristic somewhere else: k - 1 random decisions after a
random first action, in states the training data may never have come near. On domains
small enough for the exact solver (:mod:`relplan.plan.exact`) this module measures a
heuristic there, against the truth:

* :func:`rollout_leaves` takes states (say, those of a few planned episodes), copies each
  and advances every copy by ``depth`` uniformly random decisions; copies that end on the
  way (goal, dead end, horizon) are dropped, as a rollout would not ask the heuristic there;
* :func:`leaf_errors` compares each heuristic's V̂ (for a Q model, the max of Q̂ over the
  applicable actions, as the planner uses it) with V* on those leaves, separately on the
  leaves that can still reach the goal and on the doomed ones, from which no policy can.

The doomed split matters: a model trained only on states of successful episodes has never
seen a doomed state and typically values it like a good one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from relplan.ground.task import GroundTask
from relplan.plan.exact import Solution
from relplan.plan.heuristic import ExactHeuristic, Heuristic
from relplan.plan.protocol import make_simulator_for
from relplan.sim import reference as R
from relplan.sim.batch import BatchState
from relplan.sim.kernel import kernel_for
from relplan.sim.streams import CounterDraws, base_from, choose_kth, stream_keys


@dataclass(frozen=True)
class ErrorStats:
    """V̂ against V* on a set of leaves."""

    leaves: int
    rmse: float
    bias: float  # mean of V̂ - V*: positive is optimistic
    corr: float  # Pearson correlation of V̂ and V* (nan with fewer than 2 leaves or no spread)

    @classmethod
    def of(cls, estimate: np.ndarray, truth: np.ndarray) -> ErrorStats:
        n = len(truth)
        if n == 0:
            return cls(0, float("nan"), float("nan"), float("nan"))
        e = estimate - truth
        corr = float("nan")
        if n >= 2 and np.std(estimate) > 0 and np.std(truth) > 0:
            corr = float(np.corrcoef(estimate, truth)[0, 1])
        return cls(n, float(np.sqrt(np.mean(e**2))), float(np.mean(e)), corr)


@dataclass(frozen=True)
class LeafErrors:
    heuristic: str
    all: ErrorStats
    live: ErrorStats  # leaves from which the goal is still reachable
    doomed: ErrorStats  # leaves from which it is not


def rollout_leaves(
    task: GroundTask,
    states: Sequence[R.State],
    *,
    depth: int,
    per_state: int,
    rng: np.random.Generator,
    engine: str = "auto",
) -> BatchState:
    """``per_state`` copies of every state, each advanced by ``depth`` random decisions.

    Copies that end before (success, dead end, horizon, or no decision applicable) are
    dropped. ``depth`` 0 returns the live copies unchanged.
    """
    if depth < 0 or per_state < 1:
        raise ValueError(f"need depth >= 0 and per_state >= 1 (got {depth}, {per_state})")
    if not states:
        raise ValueError("no states to start from")
    sim = make_simulator_for(task, engine)
    bs = BatchState.from_states(task, [s for s in states for _ in range(per_state)])
    keys = stream_keys(base_from(rng), len(bs))  # copy b's random walk: stream key b
    kernel = kernel_for(sim) if engine in ("auto", "numba") else None
    if kernel is not None and depth > 0:
        kernel.run(bs, keys, None, depth, 0)  # a row with nothing applicable ends truncated
        return bs.take(np.flatnonzero(~bs.done))
    for _ in range(depth):
        app = sim.applicable(bs)
        bs.truncated |= ~app.any(axis=1) & ~bs.done  # stuck: ends there, as in the kernel
        draws = CounterDraws(keys, bs.steps + 1)
        sim.step(bs, choose_kth(app, draws.policy(len(bs))), draws)
    return bs.take(np.flatnonzero(~bs.done))


def leaf_errors(
    task: GroundTask,
    heuristics: Mapping[str, Heuristic],
    leaves: BatchState,
    solution: Solution,
    engine: str = "auto",
) -> list[LeafErrors]:
    """Each heuristic's V̂ against V* on ``leaves``, also apart on live and doomed ones.

    ``solution`` is :func:`relplan.plan.exact.solve`'s for ``task``; its table of fewest
    decisions to the goal tells doomed leaves (infinite) from live ones.
    """
    app = make_simulator_for(task, engine).applicable(leaves)
    truth = ExactHeuristic(task, solution).state_values(leaves, app)
    ids = [solution.state_id(leaves.state(b)) for b in range(len(leaves))]
    doomed = ~np.isfinite(solution.distance[np.asarray(ids, dtype=np.int64)])
    out = []
    for name, h in heuristics.items():
        v = np.asarray(h.state_values(leaves, app), dtype=np.float64)
        out.append(
            LeafErrors(
                name,
                ErrorStats.of(v, truth),
                ErrorStats.of(v[~doomed], truth[~doomed]),
                ErrorStats.of(v[doomed], truth[doomed]),
            )
        )
    return out
