"""The only place where the experiment runner calls the planning and learning library.

Everything here is a thin wire to :mod:`relplan.plan` (the ``mc`` planner, the episode
runner, the heuristic registry) and :mod:`relplan.learn` (datasets, features, ridge,
model files). Nothing is re-implemented: if this module and ``relplan run`` /
``relplan collect`` / ``relplan fit`` disagree, it is a bug here.

Workers keep per-process caches (grounded task per domain file, planner per setting,
heuristic per model file) because the many runs of one experiment share them.
"""

from __future__ import annotations

import hashlib
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relplan.errors import RelplanError
from relplan.ground import ground
from relplan.ground.task import GroundTask
from relplan.lang.load import load_file


class ExperimentTaskError(RelplanError):
    """A task failed for a reason the user can fix (the message says which)."""

    def __reduce__(self) -> tuple[Any, ...]:  # keep both fields across process boundaries
        return (ExperimentTaskError, (self.message, self.hint))


_LOCK = threading.Lock()  # Dask runs tasks in threads too: keep the caches consistent
_TASKS: dict[str, GroundTask] = {}
_SIMS: dict[tuple[str, bool], Any] = {}
_HEURISTICS: dict[tuple[str, str, str], Any] = {}
_MODEL_DIR: Path | None = None


# -- domain --------------------------------------------------------------------------------


def load_task(domain_path: str | Path) -> GroundTask:
    """Load, check and ground a domain file (raising ExperimentTaskError on any problem)."""
    from relplan.ground import GroundingError
    from relplan.lang.diagnostics import render

    result = load_file(Path(domain_path))
    if not result.ok or result.domain is None:
        errors = [d for d in result.diagnostics if d.is_error]
        text = "\n".join(render(d, result.sources.get(d.span.file)) for d in errors[:5])
        raise ExperimentTaskError(
            f"domain {domain_path} has errors:\n{text}", "run `relplan validate` on it"
        )
    try:
        return ground(result.domain)
    except GroundingError as exc:
        raise ExperimentTaskError(
            f"cannot ground {domain_path}: {exc.diagnostic.message}"
        ) from None


def grounded(domain_path: str, domain_hash: str) -> GroundTask:
    """The grounded task of ``domain_path`` (cached per process), checked against the hash
    the experiment was planned with (a worker must see the same domain as the runner)."""
    with _LOCK:
        task = _TASKS.get(domain_path)
    if task is None:
        task = load_task(domain_path)
        with _LOCK:
            _TASKS[domain_path] = task
    if task.domain_hash != domain_hash:
        raise ExperimentTaskError(
            f"the domain {domain_path} on this worker (hash {task.domain_hash[:12]}) is not the "
            f"one the experiment was started with (hash {domain_hash[:12]})",
            "give every worker the same domain file",
        )
    return task


def _rollout_options(planner: dict[str, Any], rollouts: int, rollout_dead_ends: bool) -> Any:
    from relplan.plan.mc import MCOptions

    return MCOptions(
        rollouts=rollouts,
        depth=planner.get("depth"),
        backup=planner.get("backup", "max"),
        first_action=planner.get("first_action", "random"),
        ties=planner.get("ties", "random"),
        thesis_terminal=bool(planner.get("thesis_terminal", False)),
        rollout_dead_ends=rollout_dead_ends,
        rollout_horizon=planner.get("rollout_horizon"),
    )


def _simulator(task: GroundTask, rollout_dead_ends: bool) -> Any:
    """One simulator per (domain, dead-end knowledge): building the engine is not free."""
    from relplan.plan.mc import RolloutOptions, rollout_task
    from relplan.plan.protocol import make_simulator_for

    key = (task.domain_hash, rollout_dead_ends)
    with _LOCK:
        sim = _SIMS.get(key)
    if sim is None:
        sim = make_simulator_for(
            rollout_task(task, RolloutOptions(rollout_dead_ends=rollout_dead_ends))
        )
        with _LOCK:
            _SIMS[key] = sim
    return sim


def _heuristic(
    task: GroundTask,
    name: str,
    model_path: Path | None,
    model_hash: str | None,
    domain_path: Path | None,
) -> Any:
    from relplan.plan.heuristic import HeuristicError, HeuristicRequest, make_heuristic

    if name == "none":
        return None
    key = (task.domain_hash, name, model_hash or "")
    with _LOCK:
        h = _HEURISTICS.get(key)
    if h is None:
        try:
            h = make_heuristic(
                name,
                HeuristicRequest(task=task, domain_path=domain_path, model=model_path, quiet=True),
            )
        except HeuristicError as exc:
            raise ExperimentTaskError(f"heuristic {name}: {exc.message}", exc.hint or "") from None
        with _LOCK:
            _HEURISTICS[key] = h
    return h


# -- planning runs -------------------------------------------------------------------------


@dataclass
class PlanResult:
    success: bool
    dead_end: bool
    truncated: bool
    steps: int
    return_: float
    seconds: float  # planning time, all decisions
    seconds_per_decision: float
    sim_time: float


def plan_episode(
    task: GroundTask,
    *,
    domain_path: Path | None,
    planner: dict[str, Any],
    rollouts: int,
    rollout_dead_ends: bool,
    model_path: Path | None,
    model_hash: str | None,
    seed: int,
) -> PlanResult:
    """One real episode of the configured planner, seeded by ``seed``."""
    from relplan.plan.episode import run_episode

    kind = planner.get("planner", "mc")
    heuristic = _heuristic(
        task, planner.get("heuristic", "none"), model_path, model_hash, domain_path
    )
    if kind == "mc":
        from relplan.plan.mc import MCPlanner

        p: Any = MCPlanner(
            task,
            _rollout_options(planner, rollouts, rollout_dead_ends),
            heuristic,
            simulator=_simulator(task, rollout_dead_ends),
        )
    elif kind == "random":
        from relplan.plan.random_policy import RandomPlanner

        p = RandomPlanner(task)
    else:
        raise ExperimentTaskError(
            f"planner {kind!r} is not supported by experiments yet", 'use planner = "mc"'
        )
    res = run_episode(task, p, seed, 0, simulator=_simulator(task, True), keep_records=False)
    return PlanResult(
        success=res.success,
        dead_end=res.dead_end,
        truncated=res.truncated,
        steps=res.steps,
        return_=float(res.return_),
        seconds=float(res.seconds),
        seconds_per_decision=float(res.seconds) / res.steps if res.steps else 0.0,
        sim_time=float(res.time),
    )


# -- data collection -----------------------------------------------------------------------


@dataclass
class CollectedEpisode:
    records: list[dict[str, Any]]  # StateRecord JSON objects, in step order
    success: bool
    dead_end: bool
    steps: int


def collect_episode(
    task: GroundTask,
    *,
    rollouts: int,
    explore: float,
    rollout_dead_ends: bool,
    rollout_horizon: int | None,
    backup: str,
    first_action: str,
    episode: int,
    seed: int,
    twin: bool = False,
    ties: str = "random",
) -> CollectedEpisode:
    """One episode of the ``mc`` planner with every visited state recorded (as
    ``relplan collect`` records it, with ``twin`` as ``relplan collect --twin``)."""
    from relplan.learn.collect import TwinEvaluator, final_record, step_record
    from relplan.plan.episode import run_episode
    from relplan.plan.mc import MCOptions, MCPlanner

    options = MCOptions(
        rollouts=rollouts,
        backup=backup,  # type: ignore[arg-type]
        first_action=first_action,  # type: ignore[arg-type]
        ties=ties,  # type: ignore[arg-type]
        rollout_dead_ends=rollout_dead_ends,
        rollout_horizon=rollout_horizon,
    )
    planner = MCPlanner(task, options, None, simulator=_simulator(task, rollout_dead_ends))
    res = run_episode(
        task, planner, seed, episode, explore, simulator=_simulator(task, True), keep_records=True
    )
    # exactly what `relplan collect` writes: a record per decision, then the final state;
    # the twin evaluations come after the episode, in step order, as collect's do per step
    # (they draw from their own generator only, so the order against the episode's is free)
    twins = None
    if twin:
        twins = TwinEvaluator(task, options, simulator=_simulator(task, rollout_dead_ends))
        twins.start(seed, episode)
    records = [
        step_record(task, episode, rec, None if twins is None else twins.evaluate(rec))
        for rec in res.records
    ]
    records.append(final_record(task, res))
    return CollectedEpisode(
        records=[r.model_dump(mode="json") for r in records],
        success=res.success,
        dead_end=res.dead_end,
        steps=res.steps,
    )


# -- fits ----------------------------------------------------------------------------------


@dataclass
class FitOutput:
    chi: list[dict[str, float | None]]  # per λ: lambda, chi_train, chi_cv, chi_test
    chosen_lambda: float
    n_features: int
    n_rows: int
    model_files: dict[str, bytes]  # ".npz" / ".json" -> file contents
    # the test set's noise floor against the training σ² (None: the test set has no twins)
    chi_floor: float | None = None
    dropped: int = 0  # training rows left out as unreached (``drop_unreached``)


def _dataset(text: str, what: str) -> Any:
    from relplan.learn.dataset import Dataset, StateRecord

    records = [StateRecord.model_validate_json(line) for line in text.splitlines() if line.strip()]
    return Dataset(path=what, records=records)


def fit_with_chi(
    *,
    train_jsonl: str,
    test_jsonl: str | None,
    features: str,
    lambdas: Sequence[float],
    choose: str | float,
    folds: int,
    seed: int,
    drop_unreached: bool = False,
) -> FitOutput:
    """Ridge over the λ grid with χ_train (and χ_test) per λ; the model at the chosen λ,
    chosen by cross validation, by the lowest χ_test (the thesis), or given. With
    ``drop_unreached`` the rows no rollout reached the goal for are left out of the
    training and the test data (``relplan fit --drop-unreached``)."""
    from relplan.learn.errors import LearnError
    from relplan.learn.features import parse_kind
    from relplan.learn.model import save_model
    from relplan.learn.train import fit_model

    try:
        train = _dataset(train_jsonl, "train")
        test = _dataset(test_jsonl, "test") if test_jsonl is not None else None
        kind = parse_kind(features)
        lam = float(choose) if isinstance(choose, (int, float)) else None
        common: dict[str, Any] = dict(
            lambdas=lambdas, folds=folds, test=test, seed=seed, drop_unreached=drop_unreached
        )
        result = fit_model(train, kind, lam=lam, **common)
        if choose == "best-test":
            tests = [np.inf if r.chi_test is None else r.chi_test for r in result.fit.rows]
            best = result.fit.rows[int(np.argmin(tests))].lam
            result = fit_model(train, kind, lam=best, **common)
        with tempfile.TemporaryDirectory() as tmp:
            npz, js = save_model(result.model, Path(tmp) / "model")
            files = {".npz": npz.read_bytes(), ".json": js.read_bytes()}
    except LearnError as exc:
        raise ExperimentTaskError(f"fit {features}: {exc.message}", exc.hint) from None
    chi = [
        {
            "lambda": r.lam,
            "chi_train": _finite(r.chi_train),
            "chi_cv": _finite(r.chi_cv),
            "chi_test": _finite(r.chi_test),
        }
        for r in result.fit.rows
    ]
    # the floor of the test targets only: without a test set there is no χ_test to bound
    floor = result.noise_floor if test is not None else None
    return FitOutput(
        chi,
        float(result.fit.lam),
        int(result.space.n_features),
        int(result.train.X.shape[0]),
        files,
        None if floor is None else _finite(floor.chi),
        int(result.train.dropped),
    )


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def model_hash(files: dict[str, bytes]) -> str:
    h = hashlib.sha256()
    for suffix in sorted(files):
        h.update(suffix.encode())
        h.update(files[suffix])
    return h.hexdigest()[:16]


def materialise_model(digest: str, files: dict[str, bytes]) -> Path:
    """Write a model shipped inside a task to this worker's temp dir (once per model);
    returns the base path (without suffix) that heuristics load."""
    global _MODEL_DIR
    with _LOCK:
        if _MODEL_DIR is None:
            _MODEL_DIR = Path(tempfile.mkdtemp(prefix="relplan-models-"))
        base = _MODEL_DIR / digest
        if not all(base.with_suffix(s).exists() for s in files):
            for suffix, data in files.items():
                tmp = base.with_suffix(suffix + ".tmp")
                tmp.write_bytes(data)
                tmp.replace(base.with_suffix(suffix))
    return base
