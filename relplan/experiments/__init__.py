"""Experiments: reproduce the thesis's evaluations from a TOML config.

``run_experiment(config_path, out_dir)`` collects the datasets, fits the models and runs
the planners the config declares, as independent tasks on an executor (local processes by
default, or Dask), resuming from whatever the output folder already holds, then writes
the tables and figures. ``relplan experiment`` is the command-line face of it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from relplan.experiments.config import ConfigError, ExperimentConfig, load_config
from relplan.experiments.executors import ExecutorError, ExecutorKind, default_jobs, make_executor
from relplan.experiments.library import ExperimentTaskError
from relplan.experiments.runner import (
    ExperimentError,
    ExperimentResult,
    Progress,
    Runner,
    StageTiming,
)


@dataclass
class ExperimentOutput:
    config: ExperimentConfig
    result: ExperimentResult
    summary: list[dict[str, Any]]
    figures: list[Path]


def run_experiment(
    config: ExperimentConfig | Path,
    out_dir: Path,
    *,
    executor: ExecutorKind = "local",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
    figures: bool = True,
) -> ExperimentOutput:
    """Run (or resume) an experiment into ``out_dir`` and write its outputs."""
    import time

    from relplan.experiments.figures import draw_figures
    from relplan.experiments.outputs import write_outputs

    cfg = load_config(config) if isinstance(config, Path) else config
    t0 = time.perf_counter()
    with make_executor(executor, jobs, scheduler) as (ex, where):
        slots = jobs or default_jobs()
        if log is not None:
            log(f"running {cfg.name} on {where} into {out_dir}")
        runner = Runner(cfg, out_dir, ex, slots=slots, progress=progress, log=log)
        result = runner.run()
        result.executor = where
    stages = list(result.timing.values())
    result.timing["total"] = StageTiming(
        seconds=time.perf_counter() - t0,
        computed=sum(s.computed for s in stages),
        reused=sum(s.reused for s in stages),
        cpu_seconds=sum(s.cpu_seconds for s in stages),
    )
    summary = write_outputs(cfg, result)
    paths = draw_figures(cfg, summary, result.fits, out_dir / "figures") if figures else []
    return ExperimentOutput(cfg, result, summary, paths)


__all__ = [
    "ConfigError",
    "ExecutorError",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentOutput",
    "ExperimentResult",
    "ExperimentTaskError",
    "load_config",
    "run_experiment",
]
