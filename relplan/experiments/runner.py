"""Runs an experiment: datasets, then fits, then planning runs, with resume.

Each stage turns the config into independent tasks (:mod:`relplan.experiments.tasks`),
skips those whose result is already in the stage's JSONL file in the output folder (same
key, same spec hash), submits the rest to the executor, and appends each result as it
arrives. A rerun after an interruption therefore only computes what is missing, and a
config edit recomputes exactly the tasks (and everything downstream) that it changed.

Datasets that ask for a number of *states* are collected in waves of episodes: episode i
always has the same seed, and the dataset is the first ``states`` records of episodes
0, 1, 2, ...; the wave sizes only decide how much is computed, never what is kept.

Output folder layout::

    manifest.json          config name, fingerprint, domain hash, relplan version
    episodes.jsonl         one line per collected episode (its records included)
    datasets/NAME.jsonl    the assembled datasets (relplan's dataset format)
    fits.jsonl             one line per fit (χ table, chosen λ, rows dropped, model bytes)
    models/FIT-FEAT.{npz,json}   the models (relplan's model format)
    runs.jsonl  runs.csv   one row per planning run
    chi.csv                one row per fit and λ
    summary.{csv,json,md}  per planner setting: success rate, steps mean/sd, times
    timing.json            wall time of each stage of the last invocation
    figures/*.png|svg
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from relplan.errors import RelplanError
from relplan.experiments import library
from relplan.experiments.config import DatasetPart, ExperimentConfig, stable_hash
from relplan.experiments.store import ResultStore, atomic_write_bytes, atomic_write_text
from relplan.experiments.tasks import (
    EpisodeTask,
    FitTask,
    PlanTask,
    derive_seed,
    run_episode_task,
    run_fit_task,
    run_plan_task,
    unb64,
)

# How many states an episode is guessed to give before any has been collected (sizes
# the first wave of a `states = N` dataset part; later waves use the measured mean).
_FIRST_GUESS_STATES = 15
# Tasks in flight at once: at least _MIN_IN_FLIGHT, or _IN_FLIGHT per worker slot. Enough
# to keep a cluster busy, few enough that Ctrl-C and errors stop the run promptly.
_IN_FLIGHT = 64
_MIN_IN_FLIGHT = 256


class Progress(Protocol):
    def stage(self, name: str, total: int, done: int) -> None: ...

    def advance(self, n: int = 1) -> None: ...


class _NoProgress:
    def stage(self, name: str, total: int, done: int) -> None:
        pass

    def advance(self, n: int = 1) -> None:
        pass


class ExperimentError(RelplanError):
    pass


@dataclass
class StageTiming:
    seconds: float = 0.0  # wall clock of this invocation
    computed: int = 0
    reused: int = 0
    cpu_seconds: float = 0.0  # CPU time of the tasks computed in this invocation


@dataclass
class ExperimentResult:
    out_dir: Path
    datasets: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    fits: dict[str, dict[str, Any]] = field(default_factory=dict)  # "FIT/FEAT" -> fits.jsonl row
    runs: list[dict[str, Any]] = field(default_factory=list)  # in config order
    timing: dict[str, StageTiming] = field(default_factory=dict)
    executor: str = ""


def _run_tasks(
    executor: Executor,
    fn: Callable[[Any], dict[str, Any]],
    tasks: Iterable[Any],
    store: ResultStore,
    progress: Progress,
    slots: int,
    timing: StageTiming,
) -> None:
    """Submit ``tasks`` (a bounded number at a time), append each result as it comes."""
    pending: dict[Future[dict[str, Any]], str] = {}
    it: Iterator[Any] = iter(tasks)
    limit = max(_MIN_IN_FLIGHT, slots * _IN_FLIGHT)
    exhausted = False
    try:
        while True:
            while not exhausted and len(pending) < limit:
                try:
                    t = next(it)
                except StopIteration:
                    exhausted = True
                    break
                pending[executor.submit(fn, t)] = t.key
            if not pending:
                return
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            # in submission order, not the set's: the serial executor's files are then
            # the same from run to run, line for line
            for f in [f for f in pending if f in finished]:
                key = pending.pop(f)
                try:
                    row = f.result()
                except library.ExperimentTaskError:
                    raise  # says what is wrong already
                except Exception as exc:  # a task's error stops the run; finished rows are kept
                    raise ExperimentError(
                        f"task {key} failed: {type(exc).__name__}: {exc}",
                        "this is likely a bug or a domain problem; rerun resumes after a fix",
                    ) from exc
                store.append(row)
                timing.computed += 1
                timing.cpu_seconds += float(row.get("cpu_seconds", 0.0))
                progress.advance()
    finally:
        for f in pending:
            f.cancel()


class Runner:
    def __init__(
        self,
        config: ExperimentConfig,
        out_dir: Path,
        executor: Executor,
        slots: int = 1,
        progress: Progress | None = None,
        log: Callable[[str], None] | None = None,
    ):
        self.config = config
        self.out = out_dir
        self.executor = executor
        self.slots = max(1, slots)
        self.progress = progress or _NoProgress()
        self.log = log or (lambda _msg: None)
        self.domain_path = str(config.domain_path())
        self.task = library.load_task(self.domain_path)
        self.domain_hash = self.task.domain_hash

    # -- the whole experiment ---------------------------------------------------------------

    def run(self) -> ExperimentResult:
        self.out.mkdir(parents=True, exist_ok=True)
        self._write_manifest()
        result = ExperimentResult(self.out)
        t0 = time.perf_counter()
        result.datasets = self._datasets(result)
        result.timing["datasets"].seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        result.fits = self._fits(result)
        result.timing["fits"].seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        result.runs = self._planning(result)
        result.timing["planning"].seconds = time.perf_counter() - t0
        return result

    def _write_manifest(self) -> None:
        from relplan import __version__

        manifest = {
            "name": self.config.name,
            "fingerprint": self.config.fingerprint(),
            "seed": self.config.seed,
            "domain": self.domain_path,
            "domain_hash": self.domain_hash,
            "relplan": __version__,
            "config": self.config.model_dump(mode="json"),
        }
        atomic_write_text(self.out / "manifest.json", json.dumps(manifest, indent=2) + "\n")

    # -- stage 1: datasets ------------------------------------------------------------------

    def _part_spec(self, part: DatasetPart) -> str:
        return stable_hash(
            {
                "part": part.model_dump(mode="json", exclude={"episodes", "states"}),
                "seed": self.config.seed,
                "domain": self.domain_hash,
            }
        )

    def _episode_task(self, name: str, p: int, part: DatasetPart, i: int) -> EpisodeTask:
        key = f"data:{name}/part{p}/episode{i}"
        return EpisodeTask(
            key=key,
            spec=self._part_spec(part),
            domain_path=self.domain_path,
            domain_hash=self.domain_hash,
            dataset=name,
            part=p,
            episode=i,
            rollouts=part.rollouts,
            explore=part.explore,
            rollout_dead_ends=part.rollout_dead_ends,
            rollout_horizon=part.rollout_horizon,
            backup=part.backup,
            first_action=part.first_action,
            seed=derive_seed(self.config.seed, key),
            twin=part.twin,
            ties=part.ties,
        )

    def dataset_spec(self, name: str) -> str:
        spec = self.config.datasets[name]
        return stable_hash(
            {
                "spec": spec.model_dump(mode="json", exclude={"description"}),
                "seed": self.config.seed,
                "domain": self.domain_hash,
            }
        )

    def _datasets(self, result: ExperimentResult) -> dict[str, list[dict[str, Any]]]:
        timing = result.timing.setdefault("datasets", StageTiming())
        parts = [
            (name, p, part)
            for name, ds in self.config.datasets.items()
            for p, part in enumerate(ds.parts)
        ]
        if not parts:
            return {}
        specs = {(name, p): self._part_spec(part) for name, p, part in parts}

        def valid(row: dict[str, Any]) -> bool:
            # the episode count of a `states` part is not known in advance: any index of a
            # wanted part with the part's current spec is kept
            return specs.get((row.get("dataset"), row.get("part"))) == row["spec"]

        store = ResultStore(self.out / "episodes.jsonl").open(valid)
        if store.dropped:
            self.log(f"episodes.jsonl: {store.dropped} stale or unreadable line(s) dropped")
        timing.reused = len(store.rows)
        try:
            while True:
                wave = []
                for name, p, part in parts:
                    wave += self._missing_episodes(store, name, p, part)
                if not wave:
                    break
                self.progress.stage("collecting data", len(wave), 0)
                _run_tasks(
                    self.executor, run_episode_task, wave, store, self.progress, self.slots, timing
                )
        finally:
            store.close()
        out: dict[str, list[dict[str, Any]]] = {}
        for name, ds in self.config.datasets.items():
            records: list[dict[str, Any]] = []
            episode_no = 0
            for p, part in enumerate(ds.parts):
                part_records: list[dict[str, Any]] = []
                for row in self._part_rows(store, name, p, part):
                    part_records += [rec | {"episode": episode_no} for rec in row["records"]]
                    episode_no += 1
                if part.states is not None:  # exactly the first `states` records
                    part_records = part_records[: part.states]
                records += part_records
            out[name] = records
            self._write_dataset(name, records)
        return out

    def _part_rows(
        self, store: ResultStore, name: str, p: int, part: DatasetPart
    ) -> list[dict[str, Any]]:
        """The episode rows a part keeps, in episode order."""
        rows = []
        i = 0
        have = 0
        while True:
            if part.episodes is not None and i >= part.episodes:
                break
            if part.states is not None and have >= part.states:
                break
            row = store.rows.get(f"data:{name}/part{p}/episode{i}")
            if row is None:
                break
            rows.append(row)
            have += row["states"]
            i += 1
        return rows

    def _missing_episodes(
        self, store: ResultStore, name: str, p: int, part: DatasetPart
    ) -> list[EpisodeTask]:
        if part.episodes is not None:
            return [
                self._episode_task(name, p, part, i)
                for i in range(part.episodes)
                if f"data:{name}/part{p}/episode{i}" not in store
            ]
        assert part.states is not None
        mine = [r for r in store.rows.values() if r.get("dataset") == name and r.get("part") == p]
        # A missing episode before episodes already collected (an interrupted run): fill
        # that hole alone first, so the rest is planned with its true size, not a guess.
        last = max((r["episode"] for r in mine), default=-1)
        have = 0
        for i in range(last):
            row = store.rows.get(f"data:{name}/part{p}/episode{i}")
            if have >= part.states:
                break
            if row is None:
                return [self._episode_task(name, p, part, i)]
            have += row["states"]
        # Walk the episodes in order: finished ones count their states, missing ones the
        # mean so far (or a first guess), until the part would have enough.
        sizes = [r["states"] for r in mine]
        per = max(1.0, sum(sizes) / len(sizes)) if sizes else float(_FIRST_GUESS_STATES)
        have, expected, i = 0, 0.0, 0
        tasks = []
        while have < part.states and have + expected < part.states:
            row = store.rows.get(f"data:{name}/part{p}/episode{i}")
            if row is None:
                tasks.append(self._episode_task(name, p, part, i))
                expected += per
            elif not tasks:
                have += row["states"]
            else:
                expected += row["states"]
            i += 1
        return tasks

    def _write_dataset(self, name: str, records: list[dict[str, Any]]) -> None:
        """The dataset in relplan's format, validated, fields in schema order (so that the
        file is the same whether its episodes were computed now or reused)."""
        from relplan.learn.dataset import StateRecord

        text = "".join(StateRecord.model_validate(r).model_dump_json() + "\n" for r in records)
        atomic_write_text(self.out / "datasets" / f"{name}.jsonl", text)

    # -- stage 2: fits ----------------------------------------------------------------------

    def fit_spec(self, fit_name: str, feature: str) -> str:
        fit = self.config.fits[fit_name]
        return stable_hash(
            {
                "fit": fit.model_dump(mode="json", exclude={"description", "features"}),
                "feature": feature,
                "train": self.dataset_spec(fit.train),
                "test": self.dataset_spec(fit.test) if fit.test else None,
                "seed": self.config.seed,
            }
        )

    def _fits(self, result: ExperimentResult) -> dict[str, dict[str, Any]]:
        timing = result.timing.setdefault("fits", StageTiming())
        wanted = [(n, k) for n, fit in self.config.fits.items() for k in fit.features]
        if not wanted:
            return {}
        valid = {f"fit:{n}/{k}": self.fit_spec(n, k) for n, k in wanted}
        store = ResultStore(self.out / "fits.jsonl").open(valid)
        timing.reused = len(store.rows)
        texts = {
            name: (self.out / "datasets" / f"{name}.jsonl").read_text("utf-8")
            for name in self.config.datasets
        }
        tasks = []
        for n, k in wanted:
            key = f"fit:{n}/{k}"
            if key in store:
                continue
            fit = self.config.fits[n]
            tasks.append(
                FitTask(
                    key=key,
                    spec=valid[key],
                    fit=n,
                    features=k,
                    train_jsonl=texts[fit.train],
                    test_jsonl=texts[fit.test] if fit.test else None,
                    lambdas=fit.lambdas,
                    choose=fit.choose,
                    folds=fit.folds,
                    seed=derive_seed(self.config.seed, key),
                    drop_unreached=fit.drop_unreached,
                )
            )
        try:
            if tasks:
                self.progress.stage("fitting", len(tasks), 0)
                _run_tasks(
                    self.executor, run_fit_task, tasks, store, self.progress, self.slots, timing
                )
        finally:
            store.close()
        out = {}
        for n, k in wanted:
            row = store.rows[f"fit:{n}/{k}"]
            out[f"{n}/{k}"] = row
            base = self.out / "models" / f"{n}-{k}"
            for suffix, data in row["model_files"].items():
                target = base.with_name(base.name + suffix)
                atomic_write_bytes(target, unb64(data))
        return out

    # -- stage 3: planning ------------------------------------------------------------------

    def run_keys(self) -> Iterator[tuple[str, str, int, bool, int]]:
        """(key, planner, rollouts, rollout_dead_ends, run) in config order."""
        planning = self.config.planning
        if planning is None:
            return
        for pname in self.config.planners:
            for rde in planning.rollout_dead_ends:
                for n in planning.rollouts:
                    for i in range(planning.runs):
                        yield f"run:{pname}|N={n}|rde={int(rde)}|{i}", pname, n, rde, i

    def _planning(self, result: ExperimentResult) -> list[dict[str, Any]]:
        timing = result.timing.setdefault("planning", StageTiming())
        if self.config.planning is None:
            return []
        models: dict[str, tuple[dict[str, str], str, str]] = {}
        for ref, row in result.fits.items():
            files = {s: unb64(v) for s, v in row["model_files"].items()}
            models[ref] = (row["model_files"], library.model_hash(files), row["spec"])
        specs: dict[str, str] = {}
        plan_specs: dict[str, str] = {}
        for pname, p in self.config.planners.items():
            plan_specs[pname] = stable_hash(
                {
                    "planner": p.model_dump(mode="json", exclude={"label", "color"}),
                    "model": models[p.model][2] if p.model else None,
                    "seed": self.config.seed,
                    "domain": self.domain_hash,
                }
            )
        for key, pname, n, rde, _i in self.run_keys():
            specs[key] = stable_hash([plan_specs[pname], n, rde])
        store = ResultStore(self.out / "runs.jsonl").open(specs)
        if store.dropped:
            self.log(f"runs.jsonl: {store.dropped} stale or unreadable line(s) dropped")
        timing.reused = len(store.rows)

        def todo() -> Iterator[PlanTask]:
            for key, pname, n, rde, i in self.run_keys():
                if key in store:
                    continue
                p = self.config.planners[pname]
                files, digest = ({}, None)
                if p.model is not None:
                    files, digest = models[p.model][0], models[p.model][1]
                yield PlanTask(
                    key=key,
                    spec=specs[key],
                    domain_path=self.domain_path,
                    domain_hash=self.domain_hash,
                    planner_name=pname,
                    planner=p.model_dump(mode="json", exclude={"label", "color", "model"}),
                    rollouts=n,
                    rollout_dead_ends=rde,
                    run=i,
                    seed=derive_seed(self.config.seed, key),
                    model_files=files,
                    model_hash=digest,
                )

        missing = len(specs) - len(store.rows)
        try:
            if missing:
                self.progress.stage("planning", missing, 0)
                _run_tasks(
                    self.executor, run_plan_task, todo(), store, self.progress, self.slots, timing
                )
        finally:
            store.close()
        return [store.rows[key] for key, *_ in self.run_keys()]
