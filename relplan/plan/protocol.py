"""The planner protocol: what every planner (mc, uct, random) returns for one real step.

A planner is built for one grounded task with its options (budget, heuristic, ...) and
answers :meth:`Planner.plan` for the current state with a :class:`Decision`: the action to
take plus the statistics behind it (per-action Q estimate, best and mean return, visit
counts), which the episode runner records and the learning code turns into training data.

Arrays in a :class:`Decision` are indexed by decision id (``0..D-1``, ``0`` = WAIT when
enabled). Actions that are not applicable, or applicable but never tried, have ``NaN``
statistics and ``visits == 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from relplan.ground.task import GroundTask
from relplan.sim import reference as R
from relplan.sim.batch import BatchState, ReferenceBatch, Simulator

# Relative tolerance under which two Q estimates count as tied (returns are sums of floats).
TIE_TOLERANCE = 1e-9


@dataclass
class Decision:
    """The planner's answer for one state, with the statistics it was based on."""

    action: int
    applicable: np.ndarray  # (D,) bool
    q: np.ndarray  # (D,) the estimate the choice maximised; NaN where never tried
    best: np.ndarray  # (D,) max return seen for the action; NaN where never tried
    mean: np.ndarray  # (D,) mean return seen for the action; NaN where never tried
    visits: np.ndarray  # (D,) int, rollouts (or tree visits) that started with the action
    rollouts: int  # rollouts (simulations) spent on this decision
    info: dict[str, float] = field(default_factory=dict)  # planner-specific extras
    # (D,) int, the rollouts of each action that reached the goal (mc; None where unknown)
    successes: np.ndarray | None = None

    def ranked(self) -> list[int]:
        """Applicable actions, best estimate first (untried ones last, by index)."""
        idx = np.flatnonzero(self.applicable)
        q = np.where(np.isnan(self.q[idx]), -np.inf, self.q[idx])
        order = sorted(range(len(idx)), key=lambda i: (-q[i], int(idx[i])))
        return [int(idx[i]) for i in order]


class Planner(Protocol):
    name: str
    task: GroundTask

    def reset(self) -> None:
        """Forget everything carried between steps (call at the start of an episode)."""
        ...

    def plan(self, state: BatchState | R.State, rng: np.random.Generator) -> Decision:
        """Choose the decision for ``state`` (a one-row batch or a reference state)."""
        ...


# -- helpers the planners share ------------------------------------------------------------


def as_row(task: GroundTask, state: BatchState | R.State) -> BatchState:
    """A one-row batch copy of ``state`` (planners never modify the caller's state)."""
    if isinstance(state, BatchState):
        if len(state) != 1:
            raise ValueError(f"a planner plans for one state, got a batch of {len(state)}")
        return state.copy()
    return BatchState.from_states(task, [state])


ENGINES = ("auto", "fast", "numba", "reference")


def make_simulator_for(task: GroundTask, engine: str = "auto") -> Simulator:
    """The simulator planners run on: ``fast`` (the batched engine), ``reference`` (the
    row-by-row oracle), or ``auto`` (the fast engine when it is available). ``numba`` is
    the fast engine too; it tells ``mc`` to run its rollouts in the compiled kernel
    (:mod:`relplan.sim.kernel`), which ``auto`` also does when numba is installed."""
    if engine == "reference":
        return ReferenceBatch(task)
    if engine == "numba":
        from relplan.sim.kernel import HAVE_NUMBA

        if not HAVE_NUMBA:
            raise ValueError(
                "engine numba needs numba, which cannot be imported here "
                "(`relplan info` says why; pip install numba), or use --engine fast"
            )
        engine = "fast"
    try:
        from relplan.sim import make_simulator  # type: ignore[attr-defined]
    except ImportError:
        if engine == "fast":
            raise ValueError(
                "the fast engine (relplan.sim.make_simulator) is not available"
            ) from None
        return ReferenceBatch(task)
    if engine not in ("auto", "fast"):
        raise ValueError(f"unknown engine {engine!r}: use auto, fast, numba or reference")
    return make_simulator(task, "fast")


def uniform_choice(applicable: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random applicable decision per row (one draw per row); 0 for rows with
    none (done rows, which the simulator leaves unchanged anyway)."""
    counts = applicable.sum(axis=1, dtype=np.int32)
    k = (rng.random(applicable.shape[0]) * counts).astype(np.int32)
    csum = applicable.cumsum(axis=1, dtype=np.int32)
    # the (k+1)-th True column = how many columns have at most k Trues up to them
    choice = (csum <= k[:, None]).sum(axis=1, dtype=np.int32).astype(np.int64)
    return np.where(counts > 0, choice, 0)


def argmax_ties(q: np.ndarray, candidates: np.ndarray, rng: np.random.Generator | None) -> int:
    """The candidate with the largest ``q``. Ties (within TIE_TOLERANCE) go to a uniformly
    random one when ``rng`` is given, else to the lowest index."""
    idx = np.flatnonzero(candidates)
    if idx.size == 0:
        raise ValueError("no candidate action")
    vals = q[idx]
    top = vals.max()
    tied = idx[vals >= top - TIE_TOLERANCE * max(1.0, abs(top))]
    if rng is None or tied.size == 1:
        return int(tied[0])
    return int(tied[rng.integers(tied.size)])


def empty_stats(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(best, mean, visits) arrays for ``n`` decisions, nothing tried yet."""
    return np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, dtype=np.int64)
