"""`relplan experiment CONFIG.toml`: run (or resume) an experiment, print its summary."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import is_interrupt, sigterm_as_interrupt


class ExecutorChoice(StrEnum):
    local = "local"
    dask = "dask"
    serial = "serial"


class _RichProgress:
    """The runner's progress protocol on a rich progress bar (stderr)."""

    def __init__(self, progress: Progress):
        self.progress = progress
        self.task: Any = None

    def stage(self, name: str, total: int, done: int) -> None:
        if self.task is not None:
            self.progress.update(self.task, visible=False)
        self.task = self.progress.add_task(name, total=total, completed=done)

    def advance(self, n: int = 1) -> None:
        if self.task is not None:
            self.progress.advance(self.task, n)


def _num(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _summary_table(title: str, summary: list[dict[str, Any]]) -> Table:
    t = Table(title=title, title_justify="left")
    for col in (
        "planner",
        "N",
        "runs",
        "success",
        "dead ends",
        "steps",
        "return",
        "ms/dec",
        "CPU ms/dec",
    ):
        t.add_column(col, justify="left" if col == "planner" else "right")
    for r in summary:
        steps = "–"
        if r["mean_steps"] is not None:
            steps = f"{r['mean_steps']:.1f} ± {r['sd_steps']:.1f}"
        spd = r["seconds_per_decision"]
        cpd = r["cpu_seconds_per_decision"]
        t.add_row(
            r["planner"],
            str(r["rollouts"]),
            str(r["runs"]),
            f"{100 * r['success_rate']:.0f}%",
            str(r["dead_ends"]),
            steps,
            _num(r["mean_return"], 1),
            _num(None if spd is None else 1000 * spd, 2),
            _num(None if cpd is None else 1000 * cpd, 2),
        )
    return t


def _fits_table(fits: dict[str, dict[str, Any]]) -> Table:
    t = Table(title="fits (chosen λ)", title_justify="left")
    # the column of left-out unreached rows only when some fit left rows out
    dropped = any(fit.get("dropped") for fit in fits.values())
    cols = ("fit", "features", "λ", "columns", "rows", *(("dropped",) if dropped else ()))
    for col in (*cols, "χ_train", "χ_test"):
        t.add_column(col, justify="left" if col in ("fit", "features") else "right")
    for ref, fit in fits.items():
        name, _, feature = ref.partition("/")
        row = next((c for c in fit["chi"] if c["lambda"] == fit["lambda"]), {})
        cells = [name, feature, f"{fit['lambda']:g}", str(fit["n_features"]), str(fit["n_rows"])]
        if dropped:
            cells.append(str(fit.get("dropped") or 0))
        t.add_row(*cells, _num(row.get("chi_train"), 4), _num(row.get("chi_test"), 4))
    return t


@app.command("experiment")
def experiment(
    config: Path = typer.Argument(
        ..., help="Experiment config (TOML), e.g. experiments/smoke.toml."
    ),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="Output folder (default: out/<config name>)."
    ),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", help="Parallel workers (default: the number of cores)."
    ),
    executor: ExecutorChoice = typer.Option(
        ExecutorChoice.local, "--executor", help="local (processes), dask, or serial."
    ),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        help="Dask scheduler address, e.g. tcp://HOST:8786 (with --executor dask).",
    ),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Draw the figures."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar, no tables."),
) -> None:
    """Run an experiment (datasets, fits, planning runs); rerun to resume an interrupted one."""
    from relplan.experiments import (
        ConfigError,
        ExecutorError,
        ExperimentError,
        ExperimentTaskError,
        load_config,
        run_experiment,
    )

    try:
        cfg = load_config(config)
    except ConfigError as exc:
        raise fail(escape(exc.message), exc.hint) from None
    out_dir = output if output is not None else Path("out") / cfg.name
    if out_dir.exists() and not out_dir.is_dir():
        raise fail(f"{out_dir} exists and is not a folder", "give another --output")

    def log(message: str) -> None:
        if not quiet:
            err.print(message, markup=False, highlight=False)

    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        disable=quiet or not err.is_terminal,
        transient=True,
    )
    try:
        with sigterm_as_interrupt(), bar:
            result = run_experiment(
                cfg,
                out_dir,
                executor=executor.value,
                jobs=jobs,
                scheduler=scheduler,
                progress=_RichProgress(bar),
                log=log,
                figures=figures,
            )
    except (ConfigError, ExecutorError, ExperimentError, ExperimentTaskError) as exc:
        raise fail(
            escape(exc.message),
            (exc.hint + "; " if exc.hint else "") + "finished tasks are kept: rerun to resume",
        ) from None
    except (KeyboardInterrupt, SystemError) as exc:
        if not is_interrupt(exc):  # a SystemError that is not numba's wrapped Ctrl-C
            raise
        err.print(f"interrupted: finished tasks are in {out_dir}; rerun to resume", markup=False)
        raise typer.Exit(130) from None
    if not quiet:
        if result.result.fits:
            out.print(_fits_table(result.result.fits))
        for rde in sorted({r["rollout_dead_ends"] for r in result.summary}):
            variant = "rollouts stop at dead ends" if rde else "rollouts ignore dead ends"
            rows = [r for r in result.summary if r["rollout_dead_ends"] == rde]
            out.print(_summary_table(f"{cfg.name}: planning runs, {variant}", rows))
        timing = result.result.timing
        parts = ", ".join(
            f"{k} {v.seconds:.1f} s ({v.computed} computed, {v.reused} reused, "
            f"{v.cpu_seconds:.1f} CPU s)"
            for k, v in timing.items()
            if k != "total"
        )
        out.print(
            f"wall time {timing['total'].seconds:.1f} s on {result.result.executor}: {parts}",
            markup=False,
        )
        out.print(f"results in {out_dir} ({len(result.figures)} figure files)", markup=False)
