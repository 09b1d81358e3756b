"""`relplan evaluate FILE --heuristic H ...`: heuristics against V* where rollouts ask them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import TIES_HELP, Format, Ties, ground_or_exit
from relplan.learn.evaluate import ErrorStats, LeafErrors, leaf_errors, rollout_leaves
from relplan.plan.episode import run_episode
from relplan.plan.exact import DEFAULT_MAX_STATES, SolverError, solve
from relplan.plan.heuristic import Heuristic, HeuristicError, HeuristicRequest, make_heuristic
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.sim.reference import ChainingError, State


@app.command("evaluate")
def evaluate_command(
    file: Path = typer.Argument(
        ..., help="The rules file (a domain the exact solver can solve).", show_default=False
    ),
    heuristics: list[str] = typer.Option(
        ["ridge-F"], "--heuristic", help="A heuristic to judge (repeat the option for several)."
    ),
    data: Path | None = typer.Option(
        None,
        "--data",
        help="Training data for the learned heuristics (default: their cached model).",
    ),
    force: bool = typer.Option(
        False,
        "--force",
        help="Use --data of another domain anyway (its unknown facts count as absent).",
    ),
    depth: int = typer.Option(
        5, "--depth", min=0, help="Random decisions from a planned state to a leaf (mc's --depth)."
    ),
    episodes: int = typer.Option(
        5, "--episodes", "-e", min=1, help="mc episodes whose states are the starts."
    ),
    rollouts: int = typer.Option(
        200, "--rollouts", "-n", min=1, help="mc rollouts per decision of those episodes."
    ),
    per_state: int = typer.Option(20, "--per-state", min=1, help="Leaves drawn from every start."),
    ties: Ties = typer.Option(Ties.random, "--ties", help=TIES_HELP),
    seed: int = typer.Option(0, "--seed", "-s", help="Seed of the episodes and the leaves."),
    max_states: int = typer.Option(
        DEFAULT_MAX_STATES, "--max-states", help="The exact solver's state limit."
    ),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
) -> None:
    """Compare heuristics with the exact optimal values V* on the states a truncated
    rollout asks them about: planned states advanced by --depth random decisions. Reports
    the error on all leaves, on those that can still reach the goal, and on the doomed ones."""
    task = ground_or_exit(file)
    try:
        solution = solve(task, max_states=max_states)
    except SolverError as exc:
        raise fail(f"{file}: {exc.message}", exc.hint) from None
    except ChainingError as exc:
        raise fail(f"{file}: {exc}", "make the named world rules stop changing the state") from None
    built: dict[str, Heuristic] = {}
    for name in dict.fromkeys(heuristics):
        request = HeuristicRequest(
            task=task,
            domain_path=file,
            data=data,
            seed=seed,
            force=force,
            quiet=format is Format.json,
        )
        try:
            built[name] = make_heuristic(name, request)
        except HeuristicError as exc:
            raise fail(f"--heuristic {name}: {exc.message}", exc.hint) from None
    planner = MCPlanner(task, MCOptions(rollouts=rollouts, ties=ties.value))
    starts: list[State] = []
    for ep in range(episodes):
        result = run_episode(task, planner, seed, ep, keep_records=True)
        starts += [r.state for r in result.records]
    leaves = rollout_leaves(
        task, starts, depth=depth, per_state=per_state, rng=np.random.default_rng(seed)
    )
    if len(leaves) == 0:
        raise fail(f"every leaf ended within {depth} decisions", "use a smaller --depth")
    reports = leaf_errors(task, built, leaves, solution)
    if format is Format.json:
        doc = {
            "file": str(file),
            "depth": depth,
            "starts": len(starts),
            "leaves": len(leaves),
            "heuristics": [_json(r) for r in reports],
        }
        out.print(json.dumps(doc, indent=2), markup=False)
        return
    first = reports[0]
    err.print(
        f"{file}: {len(starts)} planned states, {len(leaves)} leaves {depth} random decisions "
        f"on ({first.live.leaves} can reach the goal, {first.doomed.leaves} doomed)",
        markup=False,
    )
    out.print(_table(reports))


def _num(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.3g}"


def _table(reports: list[LeafErrors]) -> Table:
    t = Table(title="V̂ - V* on the leaves (bias > 0: optimistic)")
    t.add_column("heuristic", no_wrap=True)
    for head in ("rmse live", "bias live", "corr live", "rmse doomed", "bias doomed"):
        t.add_column(head, justify="right")
    for r in reports:
        t.add_row(
            r.heuristic,
            _num(r.live.rmse),
            _num(r.live.bias),
            _num(r.live.corr),
            _num(r.doomed.rmse),
            _num(r.doomed.bias),
        )
    return t


def _stats(s: ErrorStats) -> dict[str, float | int | None]:
    def clean(x: float) -> float | None:
        return None if not math.isfinite(x) else x

    return {"leaves": s.leaves, "rmse": clean(s.rmse), "bias": clean(s.bias), "corr": clean(s.corr)}


def _json(r: LeafErrors) -> dict[str, object]:
    return {
        "heuristic": r.heuristic,
        "all": _stats(r.all),
        "live": _stats(r.live),
        "doomed": _stats(r.doomed),
    }
