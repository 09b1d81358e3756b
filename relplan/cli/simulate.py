"""`relplan simulate FILE`: random-policy episodes, per-episode outcomes and a summary."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path

import typer

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import Format, ground_or_exit
from relplan.ground import DEFAULT_MAX_GROUNDINGS, GroundTask
from relplan.lang.ast import NO_SPAN
from relplan.lang.diagnostics import error, render
from relplan.lang.load import load_file
from relplan.sim import SIMULATORS, make_simulator
from relplan.sim.episodes import Episode, run_random_episodes, summary
from relplan.sim.reference import ChainingError
from relplan.sim.step import HAVE_NUMBA


class Policy(StrEnum):
    random = "random"


class Engine(StrEnum):
    auto = "auto"
    numba = "numba"
    fast = "fast"
    reference = "reference"


assert set(SIMULATORS) <= set(Engine), "the --engine choices follow relplan.sim.SIMULATORS"


@app.command("simulate")
def simulate_command(
    file: Path = typer.Argument(..., help="The rules file (a whole task).", show_default=False),
    policy: Policy = typer.Option(
        Policy.random, "--policy", help="random: uniform among applicable decisions, WAIT too."
    ),
    episodes: int = typer.Option(10, "--episodes", "-n", help="Number of episodes."),
    seed: int = typer.Option(0, "--seed", help="Seed of the outcome draws and the policy."),
    trace: bool = typer.Option(
        False, "--trace", help="Show every decision with the facts it added and removed."
    ),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
    engine: Engine = typer.Option(
        Engine.auto,
        "--engine",
        help="auto (the compiled engine when numba is installed, else fast), numba, "
        "fast (numpy) or reference; all give the same episodes.",
    ),
    max_groundings: int = typer.Option(
        DEFAULT_MAX_GROUNDINGS, "--max-groundings", help="Grounding limit per rule."
    ),
) -> None:
    """Run episodes from the start state with the random policy; print each episode's
    outcome (success / dead end / horizon), decisions, time and return, then a summary."""
    if episodes < 1:
        raise fail(f"--episodes must be at least 1 (got {episodes})", "e.g. --episodes 100")
    if engine is Engine.numba and not HAVE_NUMBA:
        raise fail(
            "--engine numba needs the numba package",
            "pip install numba, or use --engine fast (the same episodes, slower)",
        )
    task = ground_or_exit(file, max_groundings)
    sim = make_simulator(task, "fast" if engine in (Engine.auto, Engine.numba) else engine.value)
    # the compiled engine keeps no trace: --trace runs on the numpy engine (same episodes)
    compiled = None if engine is Engine.auto else engine is Engine.numba
    if trace:
        compiled = False
    try:
        results = run_random_episodes(sim, episodes, seed, trace=trace, compiled=compiled)
    except ChainingError as exc:
        _chaining_diagnostic(file, task, exc)
        raise typer.Exit(1) from None
    if format is Format.json:
        report = summary(results)
        out.print(json.dumps(report, indent=2, allow_nan=False), markup=False)
        return
    _print_text(results)


def _print_text(results: list[Episode]) -> None:
    # one write for all lines: printing 20,000 lines through rich took longer than
    # simulating them
    lines = []
    for i, e in enumerate(results, 1):
        lines.append(
            f"episode {i}: {e.outcome} after {e.decisions} decisions, "
            f"time {e.time:g}, return {e.ret:g}"
        )
        for k, s in enumerate(e.trace or (), 1):
            change = " ".join(
                [
                    *(f"+{f}" + (f"={s.started[f]:g}" if f in s.started else "") for f in s.added),
                    *(f"-{f}" for f in s.removed),
                ]
            )
            lines.append(f"  {k:4d}. {s.decision:<36} t={s.time:<6g} r={s.reward:<6g} {change}")
    n = len(results)
    total = sum(e.decisions for e in results)
    successes = sum(e.success for e in results)
    dead = sum(e.dead_end for e in results)
    stuck = sum(e.stuck for e in results)
    horizon = sum(e.truncated and not e.stuck for e in results)
    lines.append(
        f"{n} episodes: success rate {successes / n:.3f} "
        f"({successes} success, {dead} dead end, {horizon} horizon"
        + (f", {stuck} without an applicable decision" if stuck else "")
        + "), "
        f"mean decisions {total / n:.2f}, total decisions {total}"
    )
    out.file.write("\n".join(lines) + "\n")
    out.file.flush()


def _chaining_diagnostic(file: Path, task: GroundTask, exc: ChainingError) -> None:
    """RP302 at the first looping world rule, naming all of them."""
    names = sorted(set(exc.rules))
    rule_names = {n.split()[0] for n in names}
    span = NO_SPAN
    result = load_file(file)
    if result.domain is not None:
        for r in result.domain.world_rules:
            if (r.name or f"rule@{r.span.line}") in rule_names:
                span = r.span
                break
    shown = ", ".join(f"`{n}`" for n in names[:8]) + (" ..." if len(names) > 8 else "")
    diag = error(
        "RP302",
        f"forward chaining did not reach a fixpoint within max_chaining = "
        f"{task.options.max_chaining} rounds; these world rules keep changing the state: {shown}",
        span,
        hint="make the rules' effects undo their own preconditions (e.g. delete the trigger "
        "fact), or raise `max_chaining` in the options block",
    )
    source = result.sources.get(diag.span.file) if diag.span.file else None
    err.print(render(diag, source), markup=False, highlight=False)
