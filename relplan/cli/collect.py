"""`relplan collect FILE -o OUT.jsonl`: run the mc planner and record every visited state."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import ground_or_exit
from relplan.learn.collect import CollectStats, collect
from relplan.learn.dataset import DatasetWriter
from relplan.learn.errors import LearnError
from relplan.plan.mc import MCOptions


def _interrupt_on_sigterm() -> None:
    # SIGTERM (e.g. from a job scheduler) ends the run like Ctrl-C: the file keeps every record.
    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not in the main thread (e.g. under a test runner's worker)
        pass


@app.command("collect")
def collect_command(
    file: Path = typer.Argument(
        ..., help="The rules file (domain) to plan in.", show_default=False
    ),
    output: Path = typer.Option(
        ..., "--output", "-o", help="The dataset to write (JSON Lines).", show_default=False
    ),
    rollouts: int = typer.Option(1000, "--rollouts", "-n", min=1, help="mc rollouts per decision."),
    episodes: int = typer.Option(10, "--episodes", "-e", min=1, help="Episodes to run."),
    explore: float = typer.Option(
        0.0,
        "--explore",
        min=0.0,
        max=1.0,
        help="Probability of a uniformly random action instead of the best (reaches dead ends).",
    ),
    seed: int = typer.Option(0, "--seed", "-s", help="Random seed (episode i uses (seed, i))."),
    append: bool = typer.Option(False, "--append", help="Add to OUT instead of replacing it."),
    twin: bool = typer.Option(
        False,
        "--twin",
        help="Plan every state a second time with independent random numbers and record "
        "each action's best return there (twin estimates: `relplan fit` prints the targets' "
        "noise floor from them). Takes about twice as long; the other fields are unchanged.",
    ),
    engine: str = typer.Option(
        "auto", "--engine", help="Simulator: auto, fast, numba or reference."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run the mc planner and write one record per visited state (see docs/data.md)."""
    task = ground_or_exit(file)
    try:
        writer = DatasetWriter(output, append=append)
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    if writer.domain_hash is not None and writer.domain_hash != task.domain_hash:
        writer.discard()
        raise fail(
            f"{output} holds data of domain {writer.existing_domain!r} "
            f"(hash {writer.domain_hash[:12]}), "
            f"not of {task.name!r} (hash {task.domain_hash[:12]})",
            "write to a new file instead of --append",
        )
    _interrupt_on_sigterm()
    t0 = time.perf_counter()
    stats = CollectStats()
    interrupted = False
    progress = Progress(
        TextColumn("collect (with twins)" if twin else "collect"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("episodes · {task.fields[records]} states · {task.fields[ends]}"),
        TimeElapsedColumn(),
        console=err,
        disable=quiet,
        transient=False,
    )
    try:
        with writer, progress:
            bar = progress.add_task("collect", total=episodes, records=0, ends="")

            def on_step(s: CollectStats) -> None:
                progress.update(bar, records=writer.existing + s.records)

            def on_episode(s: CollectStats, result: object) -> None:
                progress.update(
                    bar,
                    advance=1,
                    records=writer.existing + s.records,
                    ends=f"{s.successes} goal, {s.dead_ends} dead end",
                )

            try:
                collect(
                    task,
                    writer,
                    rollouts=rollouts,
                    episodes=episodes,
                    explore=explore,
                    seed=seed,
                    first_episode=writer.next_episode,
                    options=MCOptions(rollouts=rollouts),
                    engine=engine,
                    on_step=on_step,
                    on_episode=on_episode,
                    stats=stats,
                    twin=twin,
                )
            except KeyboardInterrupt:
                interrupted = True
            except ValueError as exc:  # bad engine name and the like
                raise fail(str(exc)) from None
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    dt = time.perf_counter() - t0
    total = writer.existing + writer.count
    what = "interrupted: kept" if interrupted else "wrote"
    out.print(
        f"{output}: {what} {writer.count} states from {stats.episodes} complete episode(s)"
        + (f" ({total} in the file)" if writer.existing else "")
        + f"; {stats.successes} reached the goal, {stats.dead_ends} a dead end, "
        f"{stats.explored} random action(s)"
        + (f"; twin estimates for {stats.twins} states" if twin else "")
        + f"; {dt:.1f} s",
        markup=False,
    )
    if interrupted:
        raise typer.Exit(130)
