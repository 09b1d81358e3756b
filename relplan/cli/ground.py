"""`relplan ground FILE`: ground a task and report its size (and, with --list, its decisions)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import Format, load_or_exit
from relplan.ground import DEFAULT_MAX_GROUNDINGS, GroundingError, GroundTask, ground
from relplan.lang.diagnostics import render


@app.command("ground")
def ground_command(
    file: Path = typer.Argument(..., help="The rules file (a whole task).", show_default=False),
    list_decisions: bool = typer.Option(False, "--list", help="List the ground decisions."),
    max_groundings: int = typer.Option(
        DEFAULT_MAX_GROUNDINGS,
        "--max-groundings",
        help="Stop with an error (RP301) if a rule could have more instances than this.",
    ),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
) -> None:
    """Ground a task: typed, pairwise-distinct substitutions, static predicates evaluated,
    unreachable facts and rule instances dropped. Prints the counts and the time taken."""
    if max_groundings < 1:
        raise fail(
            f"--max-groundings must be at least 1 (got {max_groundings})",
            "e.g. --max-groundings 10000000",
        )
    domain = load_or_exit(file)  # syntax and check errors come first, off the clock
    start = time.perf_counter()
    try:
        task = ground(domain, max_groundings)
    except GroundingError as exc:
        print_grounding_error(exc)
        raise typer.Exit(1) from None
    seconds = time.perf_counter() - start
    if format is Format.json:
        out.print(json.dumps(report(task, file, seconds, list_decisions), indent=2), markup=False)
        return
    name = task.name + (f" / {task.problem}" if task.problem else "")
    out.print(
        f"{file}: {name}: {task.n_facts} ground facts, {task.n_decisions} decisions"
        f"{' (WAIT included)' if task.wait_index is not None else ''}, "
        f"{len(task.world_rules)} world-rule instances; grounded in {seconds:.3f} s",
        markup=False,
    )
    if not task.goal.pos and not task.goal.neg and not task.goal_reachable:
        out.print("note: the domain has no goal: no episode succeeds", markup=False)
    elif not task.goal_reachable:
        out.print("note: the goal can never hold (relaxed reachability)", markup=False)
    if list_decisions:
        for d in task.decisions:
            out.print(f"{d.index:6d}  {d.name}", markup=False)


def print_grounding_error(exc: GroundingError) -> None:
    d = exc.diagnostic
    try:
        source = Path(d.span.file).read_text("utf-8") if d.span.file else None
    except (OSError, UnicodeDecodeError):
        source = None
    err.print(render(d, source), markup=False, highlight=False)


def report(task: GroundTask, file: Path, seconds: float, list_decisions: bool) -> dict[str, object]:
    data: dict[str, object] = {
        "file": str(file),
        "domain": task.name,
        "problem": task.problem,
        "facts": task.n_facts,
        "decisions": task.n_decisions,
        "world_rules": len(task.world_rules),
        "wait": task.wait_index is not None,
        "goal_reachable": task.goal_reachable,
        "seconds": seconds,
    }
    if list_decisions:
        data["decision_list"] = [d.name for d in task.decisions]
    return data
