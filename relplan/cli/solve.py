"""`relplan solve FILE`: solve a small task exactly and print its optimum."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import typer

from relplan.cli.app import app, fail, out
from relplan.cli.common import Format, ground_or_exit
from relplan.ground import DEFAULT_MAX_GROUNDINGS
from relplan.plan.exact import DEFAULT_MAX_STATES, Solution, SolverError, Trajectory, solve
from relplan.sim.reference import ChainingError


@app.command("solve")
def solve_command(
    file: Path = typer.Argument(..., help="The rules file (domain) to solve.", show_default=False),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
    max_states: int = typer.Option(
        DEFAULT_MAX_STATES, "--max-states", help="Stop with an error past this many states."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled optimal trajectory."),
    with_horizon: bool = typer.Option(
        False,
        "--with-horizon",
        help="Solve the finite-horizon problem (the episode ends after `horizon` decisions) "
        "instead of ignoring the horizon.",
    ),
    max_groundings: int = typer.Option(
        DEFAULT_MAX_GROUNDINGS, "--max-groundings", help="Grounding limit per rule."
    ),
) -> None:
    """Enumerate the reachable states and compute the exact optimum: fewest decisions,
    success probability, expected decisions and expected return; print an optimal first
    decision and one sampled optimal trajectory."""
    if max_states < 1:
        raise fail(
            f"--max-states must be at least 1 (got {max_states})", "e.g. --max-states 100000"
        )
    task = ground_or_exit(file, max_groundings)
    try:
        solution = solve(task, max_states=max_states, include_horizon=with_horizon)
        trajectory = solution.sample_trajectory(np.random.default_rng(seed))
    except SolverError as exc:
        raise fail(f"{file}: {exc.message}", exc.hint) from None
    except ChainingError as exc:
        raise fail(f"{file}: {exc}", "make the named world rules stop changing the state") from None
    if format is Format.json:
        report = solution.to_json() | {
            "file": str(file),
            "seed": seed,
            "trajectory": None if solution.unbounded_below else trajectory.to_json(),
        }
        out.print(json.dumps(report, indent=2, allow_nan=False), markup=False)
        return
    _print_text(file, solution, trajectory, seed)


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if math.isinf(x):
        return "-inf" if x < 0 else "inf"
    return f"{x:.6g}"


def _print_text(file: Path, sol: Solution, trajectory: Trajectory, seed: int) -> None:
    task = sol.task
    sp = sol.space
    out.print(
        f"{file}: {sol.reachable_states:,} reachable states ({sp.n_pairs:,} state-decision "
        f"pairs, {len(sp.tr_next):,} transitions), solved in {sol.seconds:.2f} s",
        markup=False,
    )
    horizon = (
        f"horizon {task.options.horizon} decisions" if sol.include_horizon else "horizon ignored"
    )
    rows = [
        ("fewest decisions to the goal", _fmt(sol.min_decisions)),
        ("highest success probability", _fmt(sol.success_probability)),
        ("expected decisions (given success)", _fmt(sol.expected_decisions)),
        ("optimal expected return", _fmt(sol.expected_return)),
    ]
    if task.options.time_cost != 0:
        # time costs: the return-optimal policy's time beside its decisions
        rows += [
            ("optimal policy: expected decisions", _fmt(sol.policy_expected_decisions)),
            ("optimal policy: expected time", _fmt(sol.policy_expected_time)),
        ]
    for label, value in rows:
        out.print(f"  {label:<36} {value}", markup=False)
    out.print(f"  (discount {task.options.discount:g}, {horizon})", markup=False)
    for note in sol.notes:
        out.print(f"  note: {note}", markup=False)
    if sol.unbounded_below:
        # every decision's Q* is -inf: naming one, and a trajectory of it, would mislead
        out.print(
            "optimal first decision: none (every policy's return from the start is -inf: "
            "solve with --with-horizon, or give the domain a discount < 1)",
            markup=False,
        )
        return
    first = sol.first_decision()
    out.print(
        "optimal first decision: "
        + ("none (the start is terminal)" if first is None else task.decisions[first].name),
        markup=False,
    )
    end = (
        "success"
        if trajectory.success
        else "dead end"
        if trajectory.steps and trajectory.steps[-1].dead_end
        else "horizon"
    )
    out.print(
        f"sampled optimal trajectory (seed {seed}): {len(trajectory.steps)} decisions, {end}, "
        f"return {_fmt(trajectory.discounted_return)}",
        markup=False,
    )
    for i, step in enumerate(trajectory.steps, 1):
        changes = " ".join(
            [f"+{f}" for f in step.added if not f.startswith("(Terminate ")]
            + [f"-{f}" for f in step.removed if not f.startswith("(Terminate ")]
        )
        out.print(f"  {i:>3}  {step.name:<32} {changes}", markup=False)
