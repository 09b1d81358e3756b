"""The transferable heuristics ``ridge-WL`` and ``ridge-PC``: lifted ridge models.

A :class:`LiftedRidgeHeuristic` binds a lifted model (``relplan fit --features WL``) to any
instance of the model's domain: it builds the task's graph tables once
(:class:`~relplan.learn.state_graph.TaskGraphs`) and then, per batch, the state graphs of
the rows that are not done, their colours and ``V̂(s) = b + counts(s)·w`` (a colour the
model never saw has weight 0), clipped to what the task can still pay
(:func:`value_ceiling`). Done rows are worth 0. Nothing in the model names an
object, so one fitted on three-arm toolboxes evaluates six-arm ones.

The model must come from the same domain: its signature hash (types, predicates,
activities, rules, rewards) must be the task's; otherwise the factory refuses it and says
what differs (``--force`` uses it anyway).

:func:`make_lifted_heuristic` is the registry's factory: ``request.model`` if given, else a
fit on ``request.data``, else the cached default model (:func:`relplan.learn.cache.
default_lifted_model`: collected on small instances of the domain's family when relplan
can generate them, else on the task itself).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from relplan.ground.task import GroundTask
from relplan.learn.dataset import read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.heuristic import has_success_counts, kind_of, say
from relplan.learn.lifted import LiftedSpace
from relplan.learn.model import RidgeModel, load_model
from relplan.learn.state_graph import TaskGraphs
from relplan.plan.heuristic import HeuristicError, HeuristicRequest
from relplan.sim.batch import BatchState


class LiftedRidgeHeuristic:
    """A lifted ridge model evaluated on batches of engine states (kind "state")."""

    kind: Literal["state", "action"] = "state"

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
        self.ceiling = value_ceiling(task)

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        out = np.zeros(len(bs), dtype=np.float64)
        rows = np.flatnonzero(~bs.done)
        if len(rows):
            g = self.graphs.batch(bs, rows)
            out[rows] = np.minimum(self.space.predict(g, self.coef, self.b), self.ceiling)
        return out

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{self.name} estimates state values only (V̂, not Q̂)")


def value_ceiling(task: GroundTask) -> float:
    """The most a state that is not done can still earn: the goal reward less one step's
    cost (at least one more decision is needed), when no reward term pays anything;
    otherwise no bound (``inf``).

    A linear model over counts extrapolates on instances bigger than its training ones
    (more arms, more parts fixed: on 5x5 toolboxes it valued states one fixing short of
    the goal at 126 when the goal pays 100), and a planner then prefers such a state to
    reaching the goal. Clipped, reaching the goal inside a rollout is worth at least as
    much as any leaf."""
    o = task.options
    if any(t.value > 0 for t in task.reward_terms):
        return float("inf")
    return float(o.goal_reward - o.step_cost)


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
    try:
        if request.model is not None:
            model = load_model(request.model)
            if model.kind is not kind:
                raise LearnError(
                    f"{request.model}: the model has features {model.kind.value}, "
                    f"but {name} was asked for",
                    f"use --heuristic ridge-{model.kind.value}, or fit a {kind.value} model",
                )
            check_signature(model, task, force=request.force, where=str(request.model))
        elif request.data is not None:
            model = fit_lifted_from_data(request.data, kind, task, request)
            say(
                request,
                f"{name}: fitted on {request.data} ({model.meta.training.rows} rows, "
                f"λ = {model.meta.lam:g} by cross validation)",
            )
        else:
            from relplan.learn.cache import default_lifted_model

            model, message = default_lifted_model(task, kind)
            say(request, f"{name}: {message}")
    except LearnError as exc:
        raise HeuristicError(exc.message, exc.hint) from None
    return LiftedRidgeHeuristic(model, task, name)


def fit_lifted_from_data(
    data: object, kind: FeatureKind, task: GroundTask, request: HeuristicRequest
) -> RidgeModel:
    from relplan.learn.train import fit_model

    ds = read_dataset(data)  # type: ignore[arg-type]
    model = fit_model(ds, kind, seed=request.seed, drop_unreached=has_success_counts(ds)).model
    check_signature(model, task, force=request.force, where=f"the data {data}")
    return model
