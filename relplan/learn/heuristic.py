"""The ``ridge-F``, ``ridge-FF2``, ``ridge-FA``, ``ridge-FF2A`` and ``ridge-FxA`` heuristics.

A :class:`RidgeHeuristic` binds a :class:`~relplan.learn.model.RidgeModel` to a grounded
task once, at construction: every engine fact id is mapped to its fact-list column (the
fact's text without a duration), every decision to the column of its
``decision(...)`` fact and to its action-list column. A fact, decision or action the model
has never seen maps to nothing (weight 0), as in the thesis. Evaluation is then a dense
matrix product per batch:

    V̂(s)    = b + x·w + w_dec[last]                          (F)
    V̂(s)    = b + z·w + Σ_{i<j} z_i z_j W_ij                 (FF2, z = facts + last decision)
    Q̂(s, a) = V-part(s) + w_act[a]                            (FA, FF2A)
    Q̂(s, a) = V-part(s) + w_act[a] + z·M[:, a]               (FxA, M the per-action blocks)

FxA's M is kept only for the decisions whose action the model knows (the others have no
block), so its size is bounded by the model, not by the task's decision count.

Done rows are worth 0 (the protocol's convention: values are *future* returns).

:func:`make_ridge_heuristic` is the registry's factory: it uses ``request.model`` if
given, else fits on ``request.data``, else builds (or reuses) the cached default model
(:mod:`relplan.learn.cache`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np

from relplan.ground.task import GroundTask
from relplan.learn.dataset import Dataset, decision_fact, fact_key, read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind, pair_index, parse_kind
from relplan.learn.model import RidgeModel, check_domain, load_model
from relplan.plan.heuristic import HeuristicError, HeuristicRequest, masked_max
from relplan.sim.batch import BatchState

log = logging.getLogger(__name__)


class RidgeHeuristic:
    """A ridge model evaluated on batches of engine states."""

    def __init__(self, model: RidgeModel, task: GroundTask, name: str | None = None):
        self.model = model
        self.task = task
        kind = model.kind
        self.feature_kind = kind
        self.name = name or f"ridge-{kind.value}"
        self.kind: Literal["state", "action"] = "action" if kind.actions else "state"
        space = model.space
        coef = model.coef
        n = space.n_facts
        fi = {f: i for i, f in enumerate(space.facts)}
        # model fact-list position of each engine fact and of each decision's decision(...) fact
        self._fact_pos = np.array([fi.get(fact_key(t), -1) for t in task.facts], dtype=np.int64)
        self._dec_pos = np.array(
            [fi.get(decision_fact(d.name), -1) for d in task.decisions], dtype=np.int64
        )
        self.b = float(model.intercept)
        # linear weights; the decision weights get a leading 0 for "no decision yet" (last = -1)
        self.w_fact = _gather(coef, self._fact_pos)
        self.w_dec = np.concatenate([[0.0], _gather(coef, self._dec_pos)])
        self.w_act = np.zeros(task.n_decisions)
        if kind.actions:
            act = np.array([space.action_id(d.name) for d in task.decisions], dtype=np.int64)
            ok = act >= 0
            self.w_act[ok] = coef[space.action_offset + act[ok]]
            self.known_actions = ok
        else:
            self.known_actions = np.zeros(task.n_decisions, dtype=bool)
        # FxA: row e of M_fact / M_dec is engine fact e / decision fact d+1, column j the
        # j-th known decision; the leading zero row of M_dec is "no decision yet"
        self._int_cols = np.zeros(0, dtype=np.int64)
        self.M_fact = self.M_dec = None
        if kind.interactions:
            cols = np.flatnonzero(self.known_actions)
            base = space.interaction_offset + act[cols] * n
            self._int_cols = cols
            self.M_fact = _gather_block(coef, self._fact_pos, base)
            self.M_dec = np.vstack(
                [np.zeros((1, len(cols))), _gather_block(coef, self._dec_pos, base)]
            )
        self.W: np.ndarray | None = None
        if kind.pairs:
            # strictly upper-triangular pair weights over [engine facts, decision facts]
            pos = np.concatenate([self._fact_pos, self._dec_pos])
            e = np.flatnonzero(pos >= 0)
            W = np.zeros((len(pos), len(pos)))
            if len(e) > 1:
                i, j = np.triu_indices(len(e), k=1)
                pi, pj = pos[e[i]], pos[e[j]]
                lo, hi = np.minimum(pi, pj), np.maximum(pi, pj)
                W[e[i], e[j]] = coef[n + pair_index(lo, hi, n)]
            self.W = W
        self.coverage = float(np.mean(self._fact_pos >= 0)) if task.n_facts else 1.0

    # -- evaluation ---------------------------------------------------------------------

    def _base(self, bs: BatchState) -> np.ndarray:
        """The state part of the estimate, every row (done rows included)."""
        x = bs.facts
        v = x @ self.w_fact + self.w_dec[bs.last + 1] + self.b
        if self.W is not None:
            z = np.zeros((len(bs), self.W.shape[0]))
            z[:, : x.shape[1]] = x
            rows = np.flatnonzero(bs.last >= 0)
            z[rows, x.shape[1] + bs.last[rows]] = 1.0
            v = v + np.einsum("ij,ij->i", z @ self.W, z)
        return v

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        if self.kind == "action":
            return masked_max(self.action_values(bs, applicable), applicable)
        return np.where(bs.done, 0.0, self._base(bs))

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        if self.kind == "state":
            raise NotImplementedError(f"{self.name} estimates state values only (V̂, not Q̂)")
        q = self._base(bs)[:, None] + self.w_act[None, :]
        if self.M_fact is not None and len(self._int_cols):
            q[:, self._int_cols] += bs.facts @ self.M_fact + self.M_dec[bs.last + 1]
        return np.where(applicable & ~bs.done[:, None], q, -np.inf)


def _gather(coef: np.ndarray, pos: np.ndarray) -> np.ndarray:
    out = np.zeros(len(pos))
    ok = pos >= 0
    out[ok] = coef[pos[ok]]
    return out


def _gather_block(coef: np.ndarray, pos: np.ndarray, base: np.ndarray) -> np.ndarray:
    """``out[e, j] = coef[base[j] + pos[e]]`` where ``pos[e] >= 0``, else 0."""
    out = np.zeros((len(pos), len(base)))
    ok = np.flatnonzero(pos >= 0)
    out[ok] = coef[base[None, :] + pos[ok, None]]
    return out


# -- the factory -----------------------------------------------------------------------------


def kind_of(name: str) -> FeatureKind:
    if not name.startswith("ridge-"):
        raise HeuristicError(
            f"{name!r} is not a ridge heuristic",
            "use " + ", ".join(f"ridge-{k.value}" for k in FeatureKind),
        )
    try:
        return parse_kind(name.removeprefix("ridge-"))
    except LearnError as exc:
        raise HeuristicError(exc.message, exc.hint) from None


def say(request: HeuristicRequest, message: str) -> None:
    """One line for the user about where the model came from (unless ``quiet``), as an INFO
    record of the ``relplan`` logger (the CLI prints those on stderr)."""
    if not request.quiet:
        log.info(message)


def make_ridge_heuristic(name: str, request: HeuristicRequest) -> RidgeHeuristic:
    """``--model`` if given, else fit on ``--data``, else the cached default model."""
    kind = kind_of(name)
    if kind.lifted:
        from relplan.learn.lifted_heuristic import make_lifted_heuristic

        return make_lifted_heuristic(name, request)  # type: ignore[return-value]
    task = request.task

    def check(model: RidgeModel, where: str) -> None:
        check_domain(model, task.name, task.domain_hash, force=request.force, where=where)

    def fit(data: Path) -> RidgeModel:
        return fit_from_data(data, kind, task, force=request.force, seed=request.seed)

    def default() -> tuple[RidgeModel, str]:
        from relplan.learn.cache import default_model

        return default_model(task, kind)

    model = model_for(name, kind, request, check=check, fit=fit, default=default)
    return RidgeHeuristic(model, task, name)


def model_for(
    name: str,
    kind: FeatureKind,
    request: HeuristicRequest,
    *,
    check: Callable[[RidgeModel, str], None],
    fit: Callable[[Path], RidgeModel],
    default: Callable[[], tuple[RidgeModel, str]],
) -> RidgeModel:
    """The model a ridge heuristic ``name`` of ``kind`` evaluates: ``request.model``
    (loaded, of that kind, accepted by ``check``), else ``fit(request.data)``, else
    ``default()`` (the cached default model and a line about it). The ground-fact and the
    lifted heuristics differ only in those three functions; a :class:`LearnError` comes
    out as the registry's :class:`HeuristicError`."""
    try:
        if request.model is not None:
            model = load_model(request.model)
            if model.kind is not kind:
                raise LearnError(
                    f"{request.model}: the model has features {model.kind.value}, "
                    f"but {name} was asked for",
                    f"use --heuristic ridge-{model.kind.value}, or fit a {kind.value} model",
                )
            check(model, str(request.model))
        elif request.data is not None:
            model = fit(request.data)
            say(
                request,
                f"{name}: fitted on {request.data} ({model.meta.training.rows} rows, "
                f"λ = {model.meta.lam:g} by cross validation)",
            )
        else:
            model, message = default()
            say(request, f"{name}: {message}")
    except LearnError as exc:
        raise HeuristicError(exc.message, exc.hint) from None
    return model


def fit_from_data(
    data: Path | str, kind: FeatureKind, task: GroundTask, *, force: bool = False, seed: int = 0
) -> RidgeModel:
    """Fit a model of ``kind`` on a dataset file, checking it comes from ``task``'s domain."""
    from relplan.learn.train import fit_model

    ds = read_dataset(data)
    if ds.domain_hash != task.domain_hash and not force:
        raise LearnError(
            f"{data}: the data come from domain {ds.domain!r} (hash {ds.domain_hash[:12]}), "
            f"not from {task.name!r} (hash {task.domain_hash[:12]})",
            "collect data on this domain with `relplan collect`, or pass --force",
        )
    return fit_model(ds, kind, seed=seed, drop_unreached=has_success_counts(ds)).model


def has_success_counts(ds: Dataset) -> bool:
    """Every action with rollouts carries its success count (data of a current relplan).

    The ridge heuristics then fit without the unreached rows (``drop_unreached``): on data
    with dead-end exploration a handful of doomed states at the failure value otherwise
    dominate the least-squares fit of the linear models, and planning with them fails
    (docs/heuristics.md); older data without counts are fitted whole."""
    return any(r.actions for r in ds.records) and all(r.counted for r in ds.records)
