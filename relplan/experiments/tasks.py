"""The independent tasks an experiment is made of, and the functions workers run for them.

Three kinds, one per stage:

* :class:`EpisodeTask`: one episode of the ``mc`` planner recorded for a dataset part;
* :class:`FitTask`: one ridge regression (a dataset, a feature kind, a λ grid), returning
  the χ table and the model files' bytes;
* :class:`PlanTask`: one planning run (planner setting × rollouts × dead-end variant × run
  index), returning success, dead end, steps, return and planning time.

A task is a frozen dataclass of plain values, so it pickles for process pools and Dask.
Its seed is derived from the config's seed and the task's *key* (its identity), never
from the order tasks are submitted or finish in: the same config gives the same numbers
on any executor with any number of workers. Data that a task needs from an earlier stage
(datasets, model files) travel inside it, so workers need no shared disk except for the
domain file.

Worker processes keep a small cache (grounded task per domain file, heuristic per model)
because many tasks of one experiment share them.
"""

from __future__ import annotations

import base64
import hashlib
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from relplan.experiments import library


def derive_seed(config_seed: int, key: str) -> int:
    """A 63-bit seed from the config seed and the task's identity."""
    digest = hashlib.sha256(f"{config_seed}\x1f{key}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def unb64(text: str) -> bytes:
    return base64.b64decode(text.encode("ascii"))


@dataclass(frozen=True)
class EpisodeTask:
    key: str
    spec: str
    domain_path: str
    domain_hash: str
    dataset: str
    part: int
    episode: int  # episode number within the dataset (records carry it)
    rollouts: int
    explore: float
    rollout_dead_ends: bool
    rollout_horizon: int | None
    backup: str
    first_action: str
    seed: int
    twin: bool = False  # a second, independent evaluation of every state (collect --twin)
    ties: str = "random"  # mc's rule for equal Q estimates: random, or first (lowest index)


@dataclass(frozen=True)
class FitTask:
    key: str
    spec: str
    fit: str
    features: str
    train_jsonl: str  # the training dataset, as JSONL text
    test_jsonl: str | None
    lambdas: tuple[float, ...]
    choose: str | float
    folds: int
    seed: int
    drop_unreached: bool = False  # leave out the rows no rollout reached the goal for


@dataclass(frozen=True)
class PlanTask:
    key: str
    spec: str
    domain_path: str
    domain_hash: str
    planner_name: str
    planner: dict[str, Any]  # PlannerSpec fields
    rollouts: int
    rollout_dead_ends: bool
    run: int
    seed: int
    model_files: dict[str, str] = field(default_factory=dict)  # suffix -> base64 bytes
    model_hash: str | None = None


def run_episode_task(t: EpisodeTask) -> dict[str, Any]:
    cpu = time.process_time()
    task = library.grounded(t.domain_path, t.domain_hash)
    start = time.perf_counter()
    out = library.collect_episode(
        task,
        rollouts=t.rollouts,
        explore=t.explore,
        rollout_dead_ends=t.rollout_dead_ends,
        rollout_horizon=t.rollout_horizon,
        backup=t.backup,
        first_action=t.first_action,
        episode=t.episode,
        seed=t.seed,
        twin=t.twin,
        ties=t.ties,
    )
    seconds = time.perf_counter() - start
    return {
        "key": t.key,
        "spec": t.spec,
        "dataset": t.dataset,
        "part": t.part,
        "episode": t.episode,
        "states": len(out.records),
        "success": out.success,
        "dead_end": out.dead_end,
        "steps": out.steps,
        "seconds": seconds,
        "cpu_seconds": time.process_time() - cpu,
        "records": out.records,
    }


def run_fit_task(t: FitTask) -> dict[str, Any]:
    cpu = time.process_time()
    start = time.perf_counter()
    out = library.fit_with_chi(
        train_jsonl=t.train_jsonl,
        test_jsonl=t.test_jsonl,
        features=t.features,
        lambdas=t.lambdas,
        choose=t.choose,
        folds=t.folds,
        seed=t.seed,
        drop_unreached=t.drop_unreached,
    )
    seconds = time.perf_counter() - start
    return {
        "key": t.key,
        "spec": t.spec,
        "fit": t.fit,
        "features": t.features,
        "chi": out.chi,
        "chi_floor": out.chi_floor,
        "lambda": out.chosen_lambda,
        "n_features": out.n_features,
        "n_rows": out.n_rows,
        "dropped": out.dropped,
        "seconds": seconds,
        "cpu_seconds": time.process_time() - cpu,
        "model_files": {suffix: b64(data) for suffix, data in out.model_files.items()},
    }


def run_plan_task(t: PlanTask) -> dict[str, Any]:
    # CPU time is what the run costs on an idle machine; the wall-clock `seconds` of the
    # planner also count the time other processes had the core
    cpu = time.process_time()
    task = library.grounded(t.domain_path, t.domain_hash)
    model_path: Path | None = None
    if t.model_files:
        assert t.model_hash is not None
        model_path = library.materialise_model(
            t.model_hash, {k: unb64(v) for k, v in t.model_files.items()}
        )
    result = library.plan_episode(
        task,
        domain_path=Path(t.domain_path),
        planner=t.planner,
        rollouts=t.rollouts,
        rollout_dead_ends=t.rollout_dead_ends,
        model_path=model_path,
        model_hash=t.model_hash,
        seed=t.seed,
    )
    return {
        "key": t.key,
        "spec": t.spec,
        "planner": t.planner_name,
        "rollouts": t.rollouts,
        "rollout_dead_ends": t.rollout_dead_ends,
        "run": t.run,
        "seed": t.seed,
        **asdict(result),
        "cpu_seconds": time.process_time() - cpu,
    }
