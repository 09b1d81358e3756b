"""THTS options: budget, the parts of the search, and how leaves are evaluated."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

BACKUPS = ("mc", "maxuct")
INITS = ("none", "heuristic")
PRIORS = ("none", "all", "random")
EFFORT_CAP = 10  # the most trials an effort gives, in multiples of rollouts


@dataclass(frozen=True)
class THTSOptions:
    rollouts: int = 100  # trials per real step (ignored when time_limit is set)
    # trials from the task's size instead: effort // D (D the task's decisions: a trial's
    # cost grows with the decisions each new node samples), at least rollouts, at most
    # EFFORT_CAP × rollouts (None: rollouts); see trials_for
    effort: int | None = None
    time_limit: float | None = None  # seconds of search per real step instead
    backup: Literal["mc", "maxuct"] = "mc"
    exploration: float = 1.0  # UCB1's constant, on the normalised reward scale
    # leaf evaluation: None, a random rollout to the end of the episode; k, k random
    # decisions then γ^k · V̂ (the heuristic's value; 0 without a heuristic)
    depth: int | None = None
    init: Literal["none", "heuristic"] = "none"  # new decision nodes' decisions from V̂
    init_visits: int = 1  # the initial value's weight, in virtual visits
    # maxuct: the initial value stays in a decision's estimate as init_visits pseudo-counts
    # (none: dropped once the decision has children; all; random: random decisions only)
    init_prior: Literal["none", "all", "random"] = "none"
    init_samples: int = 8  # samples of a random decision's initial value (their mean)
    init_ends: bool = True  # a started activity's sample runs on (WAITs) until it ends
    # a compiled relaxation's values weigh the chance that the activities running in the
    # state end in a dead end (:mod:`relplan.plan.thts.risk`)
    risk: bool = False
    # with a Python heuristic and a compiled relaxation beside it (THTSPlanner's
    # ``relaxation``): the Python heuristic's weight, V = w·V̂ + (1 - w)·V_relaxation
    learned_weight: float = 0.5
    wave: int | None = None  # trials per batch (None: 1, or round(sqrt(N)) with a heuristic)
    reuse: bool = True  # keep the subtree of the state reached between real steps
    solve: bool = True  # solved labels (exact values of terminal / deterministic subtrees)
    loops: bool = True  # a self-loop outcome is valued by its parent, not searched anew
    rollout_dead_ends: bool = True  # False: search the task without its dead-end conditions
    # chance nodes key their children by timers rounded up to this grid (0: exact timers;
    # None: relplan.plan.uct.default_timer_grid, exact unless durations are continuous)
    timer_grid: float | None = None

    def __post_init__(self) -> None:
        if self.rollouts < 1:
            raise ValueError(f"rollouts must be at least 1 (got {self.rollouts})")
        if self.effort is not None and self.effort < 1:
            raise ValueError(f"effort must be at least 1 (got {self.effort})")
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(
                f"time_limit must be a positive number of seconds (got {self.time_limit})"
            )
        if self.backup not in BACKUPS:
            raise ValueError(f"backup must be one of {', '.join(BACKUPS)} (got {self.backup!r})")
        if self.init_prior not in PRIORS:
            raise ValueError(
                f"init_prior must be one of {', '.join(PRIORS)} (got {self.init_prior!r})"
            )
        if self.init not in INITS:
            raise ValueError(f"init must be one of {', '.join(INITS)} (got {self.init!r})")
        if not self.exploration >= 0:
            raise ValueError(f"exploration must not be negative (got {self.exploration})")
        if self.depth is not None and self.depth < 0:
            raise ValueError(f"depth must not be negative (got {self.depth})")
        if self.init_samples < 1:
            raise ValueError(f"init_samples must be at least 1 (got {self.init_samples})")
        if self.init_visits < 1:
            raise ValueError(f"init_visits must be at least 1 (got {self.init_visits})")
        if self.wave is not None and self.wave < 1:
            raise ValueError(f"wave must be at least 1 (got {self.wave})")
        if not 0.0 <= self.learned_weight <= 1.0:
            raise ValueError(f"learned_weight must be between 0 and 1 (got {self.learned_weight})")
        if self.timer_grid is not None and not self.timer_grid >= 0:
            raise ValueError(f"timer_grid must not be negative (got {self.timer_grid})")

    def trials_for(self, n_decisions: int) -> int:
        """Trials per real step on a task with ``n_decisions`` decisions: ``rollouts``, or
        with an ``effort`` E, E // n_decisions clamped to [rollouts, EFFORT_CAP × rollouts]
        (a fixed amount of search per step, as PROST's time per step, but deterministic: a
        small task gets more trials for the same work)."""
        if self.effort is None:
            return self.rollouts
        return max(
            self.rollouts, min(self.effort // max(n_decisions, 1), EFFORT_CAP * self.rollouts)
        )
