"""The transferable heuristics ``ridge-WL`` and ``ridge-PC``: lifted ridge models.

A :class:`LiftedRidgeHeuristic` binds a lifted model (``relplan fit --features WL``) to any
instance of the model's domain: it builds the task's graph tables once
(:class:`~relplan.learn.state_graph.TaskGraphs`) and then, per batch, the state graphs of
the rows that are not done, their colours and ``V̂(s) = b + counts(s)·w`` (a colour the
model never saw has weight 0), clipped to what the state can still pay
(:class:`ValueCeiling`: the value of h_max's admissible distance, so a state the
relaxation proves dead is worth a dead end's return). Done rows are worth 0. Nothing in
the model names an object, so one fitted on three-arm toolboxes evaluates six-arm ones.

The model must come from the same domain: its signature hash (types, predicates,
activities, rules, rewards) must be the task's; otherwise the factory refuses it and says
what differs (``--force`` uses it anyway).

:func:`make_lifted_heuristic` is the registry's factory: ``request.model`` if given, else a
fit on ``request.data``, else the cached default model (:func:`relplan.learn.cache.
default_lifted_model`: collected on small instances of the domain's family when relplan
can generate them, else on the task itself).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from relplan.ground.task import GroundTask
from relplan.learn.dataset import read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.heuristic import has_success_counts, kind_of, model_for
from relplan.learn.lifted import LiftedSpace
from relplan.learn.model import RidgeModel
from relplan.learn.state_graph import TaskGraphs
from relplan.plan.heuristic import Heuristic, HeuristicError, HeuristicRequest
from relplan.sim.batch import BatchState

# A tree search reads a learned value after this many random decisions (``thts --depth``),
# as mc does, rather than at the new leaf itself or as its decisions' initial values.
TREE_DEPTH = 10


class LiftedRidgeHeuristic:
    """A lifted ridge model evaluated on batches of engine states (kind "state").

    ``tree_depth``: how ``relplan run`` uses it in the tree search when no ``--depth`` is
    given: leaves valued by :data:`TREE_DEPTH` random decisions plus ``V̂``, and (with the
    default planner) no initialisation from ``V̂``. PROST's recipe, ``V̂`` at depth 0 and as
    every new node's initial values, suits a relaxation, whose value moves by one step
    cost per decision of progress; a learned ``V̂`` errs by more than that (χ_test 0.4-0.5
    on a held-out instance) and, on instances bigger than its training ones, errs
    *systematically*: on 6x6 toolboxes it values states in which five arms hold screws
    (a dead end h_max cannot prove: the one free arm would have to hold two parts) above
    the path that grasps a part first, whose value dips for three decisions before the
    fix pays. The tree then walks into the trap and never sees the horizon that would
    tell (thts, 100 trials, 10 episodes: 1/10 with depth 0 and initialisation, 0/10 with
    depth 0 alone on last session's model). A few random decisions before ``V̂`` reach past
    such dips: over 50 episodes, 10 of them give 50/50 on 6x6 and 5x5 (5 gave 47/50 and
    50/50), and 6/50 on 12-parcel deliveries against 0/50 without a heuristic
    (docs/heuristics.md, "The tree search").
    """

    kind: Literal["state", "action"] = "state"
    tree_depth: int = TREE_DEPTH

    def __init__(self, model: RidgeModel, task: GroundTask, name: str | None = None):
        if not model.lifted or not isinstance(model.space, LiftedSpace):
            raise ValueError(f"{model.kind.value} is not a lifted feature kind")
        self.model = model
        self.task = task
        self.name = name or f"ridge-{model.kind.value}"
        self.space: LiftedSpace = model.space
        self.graphs = TaskGraphs(task)
        self.coef = model.coef
        self.b = float(model.intercept)
        self.ceiling = ValueCeiling(task)

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        out = np.zeros(len(bs), dtype=np.float64)
        rows = np.flatnonzero(~bs.done)
        if len(rows):
            g = self.graphs.batch(bs, rows)
            v = self.space.predict(g, self.coef, self.b)
            out[rows] = np.minimum(v, self.ceiling.values(bs, rows))
        return out

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{self.name} estimates state values only (V̂, not Q̂)")


class BlendedHeuristic:
    """``w·V̂ + (1 − w)·V_h``: a learned heuristic's values blended with a relaxation's
    (h_add's, the default planner's), state by state (kind "state").

    A tree search reads it where it reads the learned value alone (``tree_depth``): the
    relaxation keeps the value moving by a step cost per decision of progress, the learned
    term adds what the relaxation does not see. ``weight`` 1 is the learned value, 0 the
    relaxation's."""

    kind: Literal["state", "action"] = "state"

    def __init__(self, learned: LiftedRidgeHeuristic, relaxed: Heuristic, weight: float):
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"the blend weight must be in [0, 1] (got {weight:g})")
        self.learned, self.relaxed, self.weight = learned, relaxed, float(weight)
        self.name = f"{learned.name}+{relaxed.name}"
        self.tree_depth = learned.tree_depth

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        w = self.weight
        v = self.learned.state_values(bs, applicable)
        h = self.relaxed.state_values(bs, applicable)
        # a state h_max proves dead is worth a dead end's return in both terms (V̂'s
        # ceiling), so in the blend too
        return w * v + (1.0 - w) * h

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{self.name} estimates state values only (V̂, not Q̂)")


class ValueCeiling:
    """The most each state that is not done can still earn, when no reward term pays
    anything: :func:`~relplan.plan.relaxed_heuristic.value_of` of h_max's distance
    (negative preconditions compiled), which never exceeds the number of decisions any
    sequence of outcomes needs, so the value is an upper bound of every return from the
    state; a state h_max proves dead is worth a dead end's return. With a rewarding term
    there is no bound (``inf``).

    A linear model over counts extrapolates on instances bigger than its training ones:
    on 5x5 toolboxes it valued the state where every arm holds a screw (no arm left to
    hold a part: a dead end the task does not declare) at 123 when the goal pays 100,
    because a screw in hand is progress on the small instances; truncated rollouts then
    walked into it and waited there to the horizon (every failed episode of 20 ended so).
    A global clip (goal less one step) left all such leaves at the same 99 and the planner
    without a gradient; h_max proves that state dead, and bounds the others by their
    distance, so reaching the goal inside a rollout is worth at least as much as any leaf.
    """

    def __init__(self, task: GroundTask):
        from relplan.plan.relaxed_heuristic import RelaxedHeuristic

        self.unbounded = any(t.value > 0 for t in task.reward_terms)
        self.hmax = None if self.unbounded else RelaxedHeuristic(task, "hmax")

    def values(self, bs: BatchState, rows: np.ndarray) -> np.ndarray:
        """(len(rows),) the ceiling of ``bs``'s rows ``rows`` (which are not done)."""
        if self.hmax is None:
            return np.full(len(rows), np.inf)
        from relplan.plan.relaxed_heuristic import values_of

        sub = bs.take(rows)
        h = self.hmax.costs(sub)
        return values_of(self.hmax.params, h, np.zeros(len(rows)), sub.steps)


def check_signature(
    model: RidgeModel, task: GroundTask, *, force: bool = False, where: str = "the model"
) -> None:
    """Refuse a lifted model of another domain (unless forced), saying what differs."""
    sig = model.meta.signature
    if force or sig is None:
        return
    mine = task.signature
    if mine is not None and mine.hash == sig.hash:
        return
    preds = set() if mine is None else {p.strip("()").split()[0] for p in mine.predicates}
    if mine is not None:
        preds |= {p.strip("()").split()[0] for p in mine.activities}
    rules = set() if mine is None else set(mine.rules)
    lacking = [p for p in sig.predicates if p not in preds]
    lacking_rules = [r for r in sig.rules if r not in rules]
    what = []
    if lacking:
        what.append("predicates " + ", ".join(lacking))
    if lacking_rules:
        what.append("rules " + ", ".join(lacking_rules))
    detail = (
        f"; this task has no {' and no '.join(what)}"
        if what
        else "; the names agree, so a rule's body, a type or a reward differs"
    )
    raise LearnError(
        f"{where} was trained on instances of domain {model.meta.domain!r} (signature "
        f"{sig.hash[:12]}), and {task.name!r} is not one (signature "
        f"{'none' if mine is None else mine.hash[:12]}){detail}",
        "fit a model on instances of this domain, or pass --force to use it anyway",
    )


def make_lifted_heuristic(name: str, request: HeuristicRequest) -> LiftedRidgeHeuristic:
    """``--model`` if given, else fit on ``--data``, else the cached default model."""
    kind = kind_of(name)
    if not kind.lifted:
        raise HeuristicError(f"{name} is not a lifted heuristic", "use ridge-WL or ridge-PC")
    task = request.task

    def check(model: RidgeModel, where: str) -> None:
        check_signature(model, task, force=request.force, where=where)

    def fit(data: Path) -> RidgeModel:
        return fit_lifted_from_data(data, kind, task, request)

    def default() -> tuple[RidgeModel, str]:
        from relplan.learn.cache import default_lifted_model

        return default_lifted_model(task, kind)

    model = model_for(name, kind, request, check=check, fit=fit, default=default)
    return LiftedRidgeHeuristic(model, task, name)


def fit_lifted_from_data(
    data: Path, kind: FeatureKind, task: GroundTask, request: HeuristicRequest
) -> RidgeModel:
    from relplan.learn.train import fit_model

    ds = read_dataset(data)
    model = fit_model(ds, kind, seed=request.seed, drop_unreached=has_success_counts(ds)).model
    check_signature(model, task, force=request.force, where=f"the data {data}")
    return model
