"""`relplan collect FILE -o OUT.jsonl`: run a planner (mc, or the default thts) and record
every visited state."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import TIES_HELP, Ties, ground_or_exit, is_interrupt
from relplan.learn.collect import CollectStats, collect, default_planner
from relplan.learn.dataset import DatasetWriter
from relplan.learn.errors import LearnError
from relplan.plan.heuristic import HeuristicError
from relplan.plan.mc import MCOptions

# mc's rollouts per decision, when -n is not given (thts takes the default planner's)
MC_ROLLOUTS = 1000


class _StopRequest:
    """Ctrl-C and SIGTERM while collecting: stop after the step being planned.

    A KeyboardInterrupt raised wherever the signal lands can land inside the numba rollout
    kernel's calls back into Python, where numba turns it into a SystemError: a traceback
    and exit 1 instead of a clean stop. So the first signal only sets a flag, and
    :meth:`check` (called between steps) raises KeyboardInterrupt from plain Python code.
    A second signal raises at once, for the impatient; that one may surface as a
    SystemError, which :func:`relplan.cli.common.is_interrupt` recognises.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def __enter__(self) -> _StopRequest:
        for sig in self.SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not in the main thread (e.g. a test runner's worker)
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in self._previous.items():
            # None: the old handler was not installed from Python; the default is the best guess
            signal.signal(sig, signal.SIG_DFL if previous is None else previous)


@app.command("collect")
def collect_command(
    files: list[Path] = typer.Argument(
        ...,
        help="The rules file(s) to plan in: several problem files of one domain give one "
        "dataset (each record names its instance; EPISODES episodes each).",
        show_default=False,
    ),
    output: Path = typer.Option(
        ..., "--output", "-o", help="The dataset to write (JSON Lines).", show_default=False
    ),
    rollouts: int | None = typer.Option(
        None,
        "--rollouts",
        "-n",
        min=1,
        help=f"mc rollouts per decision (default {MC_ROLLOUTS}), or thts trials (default: "
        "the default planner's).",
        show_default=False,
    ),
    planner: str = typer.Option(
        "mc",
        "--planner",
        help="mc (targets: each state's best rollout return), or thts: the default planner "
        "of `relplan run` (MaxUCT, h_add, the risk of running activities valued), whose "
        "backed-up Q per action is recorded and becomes the target (an expectation over "
        "outcomes, so risky states are valued with their risk).",
    ),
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
    ties: Ties = typer.Option(Ties.random, "--ties", help=TIES_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run a planner (mc, or thts) and write one record per visited state (see docs/data.md)."""
    if planner not in ("mc", "thts"):
        raise fail(f"--planner {planner!r}: collect runs mc or thts", "use --planner mc or thts")
    if planner == "thts" and twin:
        raise fail("--twin is an mc collection's option", "drop --twin, or use --planner mc")
    tasks = [ground_or_exit(f) for f in files]
    task = tasks[0]
    sig = task.signature.hash if task.signature is not None else None
    for f, t in zip(files[1:], tasks[1:], strict=True):
        if t.domain_hash == task.domain_hash:
            raise fail(
                f"{f} is the same task as {files[0]} (hash {t.domain_hash[:12]})",
                "give each instance once; more episodes with --episodes",
            )
        if t.signature is None or t.signature.hash != sig:
            diff = (
                "; ".join(task.signature.differences(t.signature))
                if task.signature is not None and t.signature is not None
                else ""
            )
            raise fail(
                f"{f} is not an instance of the domain of {files[0]} ({task.name!r}): "
                + (diff or "a rule's body, a type or a reward differs"),
                "one dataset holds instances of one domain: same types, predicates, "
                "activities, rules and rewards",
            )
    try:
        writer = DatasetWriter(output, append=append)
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    if not writer.accepts(task):
        writer.discard()
        raise fail(
            f"{output} holds data of domain {writer.existing_domain!r} "
            f"(hash {writer.domain_hash[:12]}), "  # type: ignore[index]
            f"not of {task.name!r} (hash {task.domain_hash[:12]})",
            "write to a new file instead of --append",
        )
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
        with writer, progress, _StopRequest() as stop:
            bar = progress.add_task("collect", total=episodes * len(tasks), records=0, ends="")

            def on_step(s: CollectStats) -> None:
                progress.update(bar, records=writer.existing + s.records)
                stop.check()

            def on_episode(s: CollectStats, result: object) -> None:
                progress.update(
                    bar,
                    advance=1,
                    records=writer.existing + s.records,
                    ends=f"{s.successes} goal, {s.dead_ends} dead end",
                )
                stop.check()

            try:
                first = writer.next_episode
                for f, t in zip(files, tasks, strict=True):
                    # episode numbers run on across the files: each (seed, episode) once
                    collect(
                        t,
                        writer,
                        planner=None if planner == "mc" else default_planner(t, rollouts, engine),
                        rollouts=rollouts or MC_ROLLOUTS,
                        episodes=episodes,
                        explore=explore,
                        seed=seed,
                        first_episode=first,
                        options=MCOptions(rollouts=rollouts or MC_ROLLOUTS, ties=ties.value),
                        engine=engine,
                        on_step=on_step,
                        on_episode=on_episode,
                        stats=stats,
                        twin=twin,
                        instance=str(f) if len(files) > 1 else None,
                    )
                    first += episodes
            except KeyboardInterrupt:
                interrupted = True
            except SystemError as exc:
                if not is_interrupt(exc):
                    raise
                interrupted = True
            except ValueError as exc:  # bad engine name and the like
                raise fail(str(exc)) from None
            except HeuristicError as exc:  # the default planner's h_add does not apply
                raise fail(exc.message, exc.hint or "use --planner mc") from None
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    dt = time.perf_counter() - t0
    total = writer.existing + writer.count
    what = "interrupted: kept" if interrupted else "wrote"
    out.print(
        f"{output}: {what} {writer.count} states from {stats.episodes} complete episode(s)"
        + (f" of {len(files)} instances" if len(files) > 1 else "")
        + (f" ({total} in the file)" if writer.existing else "")
        + f"; {stats.successes} reached the goal, {stats.dead_ends} a dead end, "
        f"{stats.explored} random action(s)"
        + (f"; twin estimates for {stats.twins} states" if twin else "")
        + f"; {dt:.1f} s",
        markup=False,
    )
    if interrupted:
        raise typer.Exit(130)
