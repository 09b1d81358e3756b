"""Planner settings by value, and the default setting of ``relplan run FILE``.

A :class:`PlannerSetting` names a planner (``mc``, ``uct``, ``thts``, ``random``) and its
options; :func:`build_planner` makes the planner for a task. :data:`DEFAULT` is what
``relplan run FILE`` runs when no planner option is given, chosen by measurement on the
benchmark suite and the random tasks (``benchmarks/bench_suite.py``,
``benchmarks/bench_random_tasks.py``; the figures and the reasons are in docs/planners.md).
``relplan run FILE --planner mc`` is the thesis's planner with the thesis's options, not
this default.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from relplan.ground.task import GroundTask
from relplan.plan.heuristic import Heuristic
from relplan.plan.protocol import Planner

PlannerName = Literal["mc", "uct", "thts", "random"]

# A heuristic named without a depth: mc truncates its rollouts after 5 decisions (the
# thesis's best setting); uct and thts value new leaves with the heuristic itself.
DEFAULT_DEPTH: dict[str, int] = {"mc": 5, "uct": 0, "thts": 0}


@dataclass(frozen=True)
class PlannerSetting:
    """A planner and its options (None: the planner's own default)."""

    planner: PlannerName = "mc"
    rollouts: int = 100
    effort: int | None = None  # thts: trials from the task's size (THTSOptions.trials_for)
    depth: int | None = None
    heuristic: str = "none"
    backup: str | None = None  # mc: max (thesis) / mean; thts: mc / maxuct
    first_action: Literal["random", "round-robin"] = "random"  # mc
    rollout_horizon: int | Literal["remaining"] | None = None  # mc
    rollout_dead_ends: bool = True
    exploration: float = 1.0  # uct, thts
    wave: int | None = None  # uct, thts
    init: Literal["none", "heuristic"] = "none"  # thts
    init_visits: int = 1  # thts
    init_prior: str = "none"  # thts, maxuct: the initial value kept as pseudo-counts
    init_samples: int | None = None  # thts (None: its default)
    init_ends: bool | None = None  # thts (None: its default)
    risk: bool = False  # thts: leaf and initial values weigh running activities' dead ends

    def with_heuristic(self, name: str, depth: int | None = None) -> PlannerSetting:
        """The same setting with heuristic ``name`` (at ``depth``, or the setting's own
        depth, or the planner's default depth for a heuristic)."""
        if depth is None:
            depth = self.depth if self.depth is not None else DEFAULT_DEPTH.get(self.planner)
        return dataclasses.replace(self, heuristic=name, depth=depth)

    def describe(self) -> str:
        """One line for reports: ``mc, 100 rollouts/step, backup mean, ...``."""
        if self.planner == "random":
            return "random"
        parts = [self.planner, f"{self.rollouts} rollouts/step"]
        for name in ("backup", "first_action", "rollout_horizon", "depth"):
            value = getattr(self, name)
            if value is not None and not (name == "first_action" and value == "random"):
                parts.append(f"{name.replace('_', '-')} {value}")
        if self.heuristic != "none":
            parts.append(f"heuristic {self.heuristic}")
        if self.init != "none":
            parts.append(f"init {self.init}")
        if self.effort is not None:
            parts.append(f"effort {self.effort}")
        if self.init_prior != "none":
            parts.append(f"init-prior {self.init_prior}")
        if self.init_ends is False:
            parts.append("init-ends off")
        if self.risk:
            parts.append("risk")
        return ", ".join(parts)


def build_planner(
    task: GroundTask,
    setting: PlannerSetting,
    heuristic: Heuristic | None = None,
    engine: str = "auto",
) -> Planner:
    """The planner ``setting`` describes, for ``task``. ``heuristic`` is the heuristic
    object for ``setting.heuristic`` (None for ``none``). Bad options raise ValueError."""
    s = setting
    if s.planner == "random":
        from relplan.plan.random_policy import RandomPlanner

        return RandomPlanner(task, engine=engine)
    if s.planner == "mc":
        from relplan.plan.mc import MCOptions, MCPlanner

        opts = MCOptions(
            rollouts=s.rollouts,
            depth=s.depth,
            rollout_dead_ends=s.rollout_dead_ends,
            backup=s.backup or "max",  # type: ignore[arg-type]
            first_action=s.first_action,
            rollout_horizon=s.rollout_horizon,
        )
        return MCPlanner(task, opts, heuristic, engine=engine)
    if s.planner == "uct":
        from relplan.plan.uct import UCTOptions, UCTPlanner

        opts_u = UCTOptions(
            rollouts=s.rollouts,
            depth=s.depth,
            rollout_dead_ends=s.rollout_dead_ends,
            exploration=s.exploration,
            wave=s.wave,
        )
        return UCTPlanner(task, opts_u, heuristic, engine=engine)
    if s.planner == "thts":
        from relplan.plan.thts import THTSOptions, THTSPlanner

        opts_t = THTSOptions(
            rollouts=s.rollouts,
            effort=s.effort,
            backup=s.backup or "mc",  # type: ignore[arg-type]
            exploration=s.exploration,
            depth=s.depth,
            init=s.init,
            init_visits=s.init_visits,
            init_prior=s.init_prior,  # type: ignore[arg-type]
            **({} if s.init_samples is None else {"init_samples": s.init_samples}),
            **({} if s.init_ends is None else {"init_ends": s.init_ends}),
            risk=s.risk,
            wave=s.wave,
            rollout_dead_ends=s.rollout_dead_ends,
        )
        return THTSPlanner(task, opts_t, heuristic, engine=engine)
    raise ValueError(f"unknown planner {s.planner!r} (mc, uct, thts or random)")


# The default of `relplan run FILE` (see docs/planners.md, "The default planner").
# THTS with MaxUCT backups (max over decisions, expectation over outcomes), new decision
# nodes initialised from h_add on the all-outcomes determinisation (PROST's recipe) and
# new leaves valued by it, the risk of running activities valued (their ends' dead-end
# mass counted exactly, the estimate on the safe determinisation; thts/risk.py); trials
# per decision from the task's size, 10,000 // D for D decisions, 60 to 600 (a trial's
# cost grows with D: the biggest suite task, delivery's 169 decisions, keeps 60 trials and
# its ms line, a small task gets up to 600, which its worst decisions needed;
# docs/planners.md, "The worst random task"); thts's own defaults for the rest (self-loops
# valued by their parent; initial values sampled on to the end of the running activities,
# 8 samples of a random decision; MaxUCT without the initial value's pseudo-counts).
# A learned heuristic named on top of the default (`relplan run FILE --heuristic ridge-F`):
# its value's weight beside the default's relaxation, V = w·V̂ + (1 - w)·V_hadd
# (docs/planners.md, "A learned heuristic on the default planner").
LEARNED_WEIGHT = 0.5

DEFAULT = PlannerSetting(
    "thts",
    backup="maxuct",
    heuristic="hadd",
    depth=0,
    init="heuristic",
    rollouts=60,
    effort=10_000,
    risk=True,
)
