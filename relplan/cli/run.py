"""`relplan run FILE`: run episodes of a planner and report success, steps and planning time."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path

import numpy as np
import typer

from relplan.cli.app import app, err, fail, out
from relplan.cli.common import TIES_HELP, Format, Ties, ground_or_exit
from relplan.ground.task import GroundTask
from relplan.plan.defaults import DEFAULT
from relplan.plan.episode import EpisodeResult, RunSummary, StepRecord, run_episode
from relplan.plan.heuristic import HeuristicError, HeuristicRequest, make_heuristic
from relplan.plan.protocol import Decision, Planner, make_simulator_for
from relplan.sim.reference import ChainingError


class PlannerName(StrEnum):
    mc = "mc"
    uct = "uct"
    thts = "thts"
    random = "random"


class Backup(StrEnum):
    max = "max"
    mean = "mean"
    maxuct = "maxuct"


class Init(StrEnum):
    none = "none"
    heuristic = "heuristic"


class Prior(StrEnum):
    none = "none"
    all = "all"
    random = "random"


class FirstAction(StrEnum):
    random = "random"
    round_robin = "round-robin"


class Engine(StrEnum):
    auto = "auto"
    fast = "fast"
    numba = "numba"
    reference = "reference"


# A learned heuristic named without --depth: the thesis's best setting for mc (5 random
# steps, then the heuristic); uct evaluates its new leaves with the heuristic directly.
DEFAULT_DEPTH = {"mc": 5, "uct": 0, "thts": 0}


@app.command("run")
def run(
    file: Path = typer.Argument(
        ..., help="The rules file (domain) to plan in.", show_default=False
    ),
    planner: PlannerName | None = typer.Option(
        None,
        "--planner",
        help="mc, uct, thts or random (default: relplan's default planner, see "
        "docs/planners.md; --planner mc is the thesis's planner with the thesis's options).",
        show_default=False,
    ),
    rollouts: int | None = typer.Option(
        None,
        "--rollouts",
        "-n",
        help="Rollouts (simulations) per step [default: 100; the default planner's own "
        "budget without --planner].",
        show_default=False,
    ),
    effort: int | None = typer.Option(
        None,
        "--effort",
        help="thts: rollouts per step from the task's size, EFFORT // D (D its decisions), "
        "at least --rollouts and at most 10 times it [default: 10000 for the default planner "
        "without --rollouts].",
        show_default=False,
    ),
    time_limit: float | None = typer.Option(
        None,
        "--time-limit",
        help="thts: seconds of search per decision instead of --rollouts simulations.",
    ),
    depth: int | None = typer.Option(
        None,
        "--depth",
        help="Truncate rollouts after k decisions and add the heuristic's value "
        "(default: full rollouts; 5 for mc / 0 for uct when a heuristic is named).",
    ),
    heuristic: str | None = typer.Option(
        None,
        "--heuristic",
        help="Heuristic name (none, exact, goal-count, hmax, hadd, hff, ridge-F, ...) "
        "[default: none; the default planner's own heuristic without --planner].",
        show_default=False,
    ),
    model: Path | None = typer.Option(None, "--model", help="Model file for a learned heuristic."),
    data: Path | None = typer.Option(None, "--data", help="Training data for a learned heuristic."),
    force: bool = typer.Option(
        False, "--force", help="Use a model even if its domain hash differs."
    ),
    backup: Backup | None = typer.Option(
        None,
        "--backup",
        help="mc: Q = max (thesis, the default) or mean return; thts: mean (Monte-Carlo, "
        "the default) or maxuct (partial Bellman).",
        show_default=False,
    ),
    first_action: FirstAction | None = typer.Option(
        None,
        "--first-action",
        help="mc: random (thesis, the default) or round-robin first actions.",
        show_default=False,
    ),
    ties: Ties | None = typer.Option(None, "--ties", help=TIES_HELP, show_default=False),
    rollout_dead_ends: bool = typer.Option(
        True,
        "--rollout-dead-ends/--no-rollout-dead-ends",
        help="Whether rollouts stop at dead ends (the thesis's rollouts did not).",
    ),
    thesis_terminal: bool = typer.Option(
        False,
        "--thesis-terminal",
        help="mc with --depth: a rollout that ends early keeps only the heuristic's value "
        "(thesis ch. 5).",
    ),
    rollout_horizon: str | None = typer.Option(
        None,
        "--rollout-horizon",
        help="mc: decisions per rollout, or 'remaining' for what is left of the episode's "
        "horizon (default: the task's horizon from the rollout's start, as in the thesis).",
    ),
    exploration: float = typer.Option(1.0, "--exploration", help="uct: UCB1 exploration constant."),
    wave: int | None = typer.Option(
        None,
        "--wave",
        help="uct, thts: simulations run as one batch (default: sqrt of --rollouts; "
        "thts: 1 without a heuristic).",
    ),
    init: Init | None = typer.Option(
        None,
        "--init",
        help="thts: initialise new nodes' decisions from the heuristic (PROST) or not "
        "[default: none].",
        show_default=False,
    ),
    init_visits: int = typer.Option(
        1, "--init-visits", help="thts: weight of the heuristic initialisation, in visits."
    ),
    init_prior: Prior | None = typer.Option(
        None,
        "--init-prior",
        help="thts, backup maxuct: keep the initial value in a decision's estimate as "
        "--init-visits pseudo-counts: none, all, random (random decisions only) "
        "[default: none].",
        show_default=False,
    ),
    risk: bool | None = typer.Option(
        None,
        "--risk/--no-risk",
        help="thts with a heuristic: value the chance that running activities "
        "end in a dead end (docs/planners.md) [default: on for the default planner].",
        show_default=False,
    ),
    learned_weight: float | None = typer.Option(
        None,
        "--learned-weight",
        help="thts with a learned --heuristic on the default planner: its value's weight "
        "against the default's hadd, V = w·V̂ + (1 - w)·V_hadd (1: the learned value alone) "
        "[default: 0.5 there].",
        show_default=False,
    ),
    episodes: int = typer.Option(10, "--episodes", "-e", help="Episodes to run."),
    seed: int = typer.Option(0, "--seed", help="Seed of every random draw."),
    explore: float = typer.Option(
        0.0, "--explore", help="Probability of a random action instead of the planner's."
    ),
    engine: Engine = typer.Option(
        Engine.auto,
        "--engine",
        help="Simulator: auto (mc's rollouts compiled when numba is installed), fast (numpy), "
        "numba (compiled; an error where numba cannot be imported) or reference.",
    ),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
    trace: bool = typer.Option(False, "--trace", help="Show every decision with its Q estimates."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar or notes."),
) -> None:
    """Run EPISODES episodes of a planner; print success rate, steps, dead ends, return and time."""
    default = planner is None
    own_heuristic, own_init = heuristic is None, init is None
    if default:
        # relplan's default planner: its options, under any the user gave
        s = DEFAULT
        planner = PlannerName(s.planner)
        if heuristic is None:
            heuristic = s.heuristic
            depth = s.depth if depth is None else depth
        if backup is None and s.backup is not None:
            backup = Backup(s.backup)
        if first_action is None:
            first_action = FirstAction(s.first_action)
        if rollout_horizon is None and s.rollout_horizon is not None:
            rollout_horizon = str(s.rollout_horizon)
        if init is None:
            init = Init(s.init)
        if rollouts is None:
            rollouts = s.rollouts
            # the default's budget follows the task's size, unless --rollouts fixes it
            effort = s.effort if effort is None else effort
        if risk is None:
            risk = s.risk
    rollouts = 100 if rollouts is None else rollouts
    risk = bool(risk)
    heuristic = "none" if heuristic is None else heuristic
    first_action = FirstAction.random if first_action is None else first_action
    init = Init.none if init is None else init
    if episodes < 1:
        raise fail(f"--episodes must be at least 1 (got {episodes})")
    if rollouts < 1 and planner is not PlannerName.random:
        raise fail(f"--rollouts must be at least 1 (got {rollouts})")
    if effort is not None:
        if planner is not PlannerName.thts:
            raise fail("--effort is a thts option", "use --planner thts, or --rollouts")
        if effort < 1:
            raise fail(f"--effort must be at least 1 (got {effort})")
    if time_limit is not None:
        if planner is not PlannerName.thts:
            raise fail("--time-limit is a thts option", "use --planner thts, or --rollouts")
        if not time_limit > 0:
            raise fail(
                f"--time-limit must be a positive number of seconds (got {time_limit:g})",
                "e.g. --time-limit 0.05 for 50 ms of search per decision",
            )
    if data is not None and not data.exists():
        raise fail(f"--data {data}: no such file", "check the path")
    if model is not None and not _model_exists(model):
        raise fail(
            f"--model {model}: no such model",
            "give the path `relplan fit -o` wrote: MODEL, MODEL.json or MODEL.npz",
        )
    task = ground_or_exit(file)
    own_depth = depth is None
    if heuristic != "none" and depth is None and planner is not PlannerName.random:
        depth = DEFAULT_DEPTH[planner.value]
    if heuristic == "none" and (model is not None or data is not None) and not quiet:
        err.print("note: --model/--data are only used by a learned --heuristic", markup=False)

    h = None
    if heuristic != "none" or depth is not None:
        request = HeuristicRequest(
            task=task, domain_path=file, model=model, data=data, seed=seed, force=force, quiet=quiet
        )
        try:
            h = make_heuristic(heuristic, request)
        except HeuristicError as exc:
            if not (default and own_heuristic):
                raise fail(exc.message, exc.hint or "") from None
            # the default planner's heuristic does not apply here: plan without it
            if not quiet:
                err.print(
                    f"note: the default heuristic {heuristic} does not apply to this task "
                    f"({exc.message}); planning without a heuristic",
                    markup=False,
                )
            h, heuristic, depth, init = None, "none", None, Init.none
    relaxation, weight = _relaxation_beside(
        task, h, default and not own_heuristic, learned_weight, quiet, heuristic
    )
    if own_depth and depth is not None and h is not None:
        also = ""
        tree_depth = None if relaxation is not None else getattr(h, "tree_depth", None)
        if planner is PlannerName.thts and tree_depth is not None:
            # a learned value is read after random decisions in the tree too, not at the
            # leaf itself nor as new nodes' initial values (relplan.learn.lifted_heuristic)
            depth = tree_depth
            if own_init and init is not Init.none:
                init = Init.none
                also = " --init none (a learned value)"
        if not quiet:
            err.print(
                f"note: --heuristic {heuristic} without --depth: using --depth {depth}{also}",
                markup=False,
            )
    try:
        the_planner = _make_planner(
            task,
            planner,
            rollouts=rollouts,
            depth=depth,
            heuristic=h,
            backup=None if backup is None else backup.value,
            time_limit=time_limit,
            init=init.value,
            init_visits=init_visits,
            init_prior=None if init_prior is None else init_prior.value,
            effort=effort,
            risk=risk,
            relaxation=relaxation,
            learned_weight=weight,
            first_action=first_action.value,
            ties=None if ties is None else ties.value,
            rollout_dead_ends=rollout_dead_ends,
            thesis_terminal=thesis_terminal,
            rollout_horizon=_rollout_horizon(rollout_horizon),
            exploration=exploration,
            wave=wave,
            engine=engine.value,
        )
        # the risk is valued with a heuristic that does not include it and activities to end
        risk = bool(getattr(the_planner, "values_risk", False))
        sim = make_simulator_for(task, engine.value)
        if time_limit is not None:
            from relplan.plan.thts import THTSPlanner

            assert isinstance(the_planner, THTSPlanner)
            the_planner.check_time_limit(sim.reset(1, np.random.default_rng(seed)))
    except ValueError as exc:
        raise fail(str(exc)) from None

    traces: list[list[dict[str, object]]] = []
    results: list[EpisodeResult] = []
    on_step = None
    if trace:

        def on_step(t: GroundTask, record: StepRecord) -> None:
            traces[-1].append(_trace_json(t, record))
            if format is Format.text:
                out.print(_trace_line(t, len(results), record), markup=False)

    try:
        with _progress(episodes, enabled=not quiet and err.is_terminal) as advance:
            for i in range(episodes):
                traces.append([])
                result = run_episode(
                    task, the_planner, seed, i, explore, sim, keep_records=False, on_step=on_step
                )
                results.append(result)
                advance(result)
    except (ChainingError, HeuristicError) as exc:
        hint = getattr(exc, "hint", None) or ""
        raise fail(f"episode {len(results)}: {exc}", hint) from None
    summary = RunSummary(results)

    if format is Format.json:
        report = summary.to_json()
        if trace:
            for ep, tr in zip(report["episodes"], traces, strict=True):  # type: ignore[arg-type]
                ep["trace"] = tr
        report |= {
            "domain": task.name,
            "domain_hash": task.domain_hash,
            "planner": planner.value,
            "default_planner": default,
            "backup": None if backup is None else backup.value,
            "rollouts": getattr(the_planner, "trials", rollouts),
            "effort": effort,
            "time_limit": time_limit,
            "depth": depth,
            "heuristic": heuristic,
            "risk": risk,
            "learned_weight": None if relaxation is None else weight,
            "ties": (ties or Ties.random).value if planner is PlannerName.mc else None,
            "seed": seed,
        }
        out.print(json.dumps(report, indent=2, allow_nan=False), markup=False)
        return
    budget = f"{getattr(the_planner, 'trials', rollouts)} rollouts/step"
    if effort is not None and time_limit is None:
        budget += f" (effort {effort} / {task.n_decisions} decisions)"
    if time_limit is not None:
        budget = f"{time_limit:g} s/step"
    label = planner.value
    if default:
        label = f"default planner ({planner.value}"
        label += "" if backup is None else f", backup {backup.value}"
        label += "" if init is Init.none else f", init {init.value}"
        label += ", risk" if risk else ""
        if relaxation is not None:
            label += f", {weight:g}·{heuristic} + {1 - weight:g}·{DEFAULT.heuristic}"
        label += ")"
    _print_summary(task, label, budget, depth, heuristic, summary)


def _relaxation_beside(
    task: GroundTask,
    h: object,
    on_default: bool,
    weight: float | None,
    quiet: bool,
    name: str,
) -> tuple[object | None, float]:
    """(the relaxation compiled beside a learned heuristic, the learned value's weight).

    On the default planner a learned heuristic (any the search cannot compile, exact
    values aside) does not replace the default's relaxation but is mixed with it,
    ``V = w·V̂ + (1 - w)·V_hadd`` (docs/planners.md, "A learned heuristic on the default
    planner"); a heuristic with tree settings of its own (``tree_depth``: ridge-WL) keeps
    them unless ``--learned-weight`` is given. Elsewhere: (None, 1)."""
    from relplan.plan.defaults import LEARNED_WEIGHT
    from relplan.plan.heuristic import risk_included
    from relplan.plan.relaxed_heuristic import RelaxedHeuristic

    if weight is not None and not 0.0 <= weight <= 1.0:
        raise fail(
            f"--learned-weight must be between 0 and 1 (got {weight:g})",
            "1 plans with the learned value alone, 0 with the default's relaxation alone",
        )
    learned = h is not None and not isinstance(h, RelaxedHeuristic) and not risk_included(h)
    if not (on_default and learned):
        if weight is not None:
            raise fail(
                "--learned-weight mixes a learned --heuristic with the default planner's "
                "relaxation",
                "name a learned heuristic (ridge-F, ridge-WL, ...) and no --planner",
            )
        return None, 1.0
    if weight is None and getattr(h, "tree_depth", None) is not None:
        return None, 1.0
    w = LEARNED_WEIGHT if weight is None else weight
    try:
        relaxation = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
    except HeuristicError:
        return None, 1.0  # the relaxation does not apply to the task: the learned value alone
    if not quiet:
        err.print(
            f"note: --heuristic {name} on the default planner: mixed with "
            f"{DEFAULT.heuristic}, V = {w:g}·{name} + {1 - w:g}·{DEFAULT.heuristic} "
            "(--learned-weight 1: the learned value alone)",
            markup=False,
        )
    return relaxation, w


def _make_planner(task: GroundTask, name: PlannerName, **kw: object) -> Planner:
    if name is not PlannerName.mc and kw["ties"] is not None:
        raise ValueError("--ties is an mc option")
    if name is PlannerName.random:
        from relplan.plan.random_policy import RandomPlanner

        return RandomPlanner(task, engine=str(kw["engine"]))
    common = {
        "rollouts": kw["rollouts"],
        "depth": kw["depth"],
        "rollout_dead_ends": kw["rollout_dead_ends"],
    }
    backup = kw["backup"]
    if name is not PlannerName.thts and (kw["init"] != "none" or kw["init_visits"] != 1):
        raise ValueError("--init and --init-visits are thts options")
    if name is not PlannerName.thts and kw["risk"]:
        raise ValueError("--risk is a thts option")
    if kw["init_prior"] is not None and (name is not PlannerName.thts or backup != "maxuct"):
        raise ValueError(
            "--init-prior is a thts option of --backup maxuct (the mean backup counts the "
            "initial value as --init-visits visits already)"
        )
    if name is PlannerName.mc:
        from relplan.plan.mc import MCOptions, MCPlanner

        if backup == "maxuct":
            raise ValueError("--backup maxuct is a thts backup: mc takes max or mean")
        opts = MCOptions(
            **common,  # type: ignore[arg-type]
            backup=backup or "max",  # type: ignore[arg-type]
            first_action=kw["first_action"],  # type: ignore[arg-type]
            ties=kw["ties"] or "random",  # type: ignore[arg-type]
            thesis_terminal=bool(kw["thesis_terminal"]),
            rollout_horizon=kw["rollout_horizon"],  # type: ignore[arg-type]
        )
        return MCPlanner(task, opts, kw["heuristic"], engine=str(kw["engine"]))  # type: ignore[arg-type]
    if kw["thesis_terminal"]:
        raise ValueError("--thesis-terminal is an mc option")
    if kw["rollout_horizon"] is not None:
        raise ValueError("--rollout-horizon is an mc option")
    if name is PlannerName.thts:
        from relplan.plan.thts import THTSOptions, THTSPlanner

        if backup == "max":
            raise ValueError(
                "--backup max is mc's: thts backs up the mean (Monte-Carlo) or maxuct "
                "(partial Bellman: max over decisions, expectation over outcomes)"
            )
        opts_t = THTSOptions(
            **common,  # type: ignore[arg-type]
            time_limit=kw["time_limit"],  # type: ignore[arg-type]
            backup="maxuct" if backup == "maxuct" else "mc",
            exploration=float(kw["exploration"]),  # type: ignore[arg-type]
            wave=kw["wave"],  # type: ignore[arg-type]
            init=kw["init"],  # type: ignore[arg-type]
            init_visits=int(kw["init_visits"]),  # type: ignore[call-overload]
            init_prior=kw["init_prior"] or "none",  # type: ignore[arg-type]
            effort=kw["effort"],  # type: ignore[arg-type]
            risk=bool(kw["risk"]),
            learned_weight=float(kw["learned_weight"]),  # type: ignore[arg-type]
        )
        return THTSPlanner(
            task,
            opts_t,
            kw["heuristic"],  # type: ignore[arg-type]
            engine=str(kw["engine"]),
            relaxation=kw["relaxation"],  # type: ignore[arg-type]
        )
    from relplan.plan.uct import UCTOptions, UCTPlanner

    if backup is not None:
        raise ValueError("--backup is an mc and thts option (uct backs up the mean)")
    opts_u = UCTOptions(
        **common,  # type: ignore[arg-type]
        exploration=float(kw["exploration"]),  # type: ignore[arg-type]
        wave=kw["wave"],  # type: ignore[arg-type]
    )
    return UCTPlanner(task, opts_u, kw["heuristic"], engine=str(kw["engine"]))  # type: ignore[arg-type]


class _progress:
    """A rich progress bar on stderr (only on a terminal); yields an ``advance`` callback."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled
        self.bar = None
        self.successes = 0

    def __enter__(self):
        if not self.enabled:
            return lambda result: None
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        self.bar = Progress(
            TextColumn("episodes"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[ok]}"),
            TimeRemainingColumn(),
            console=err,
            transient=True,
        )
        self.bar.start()
        tid = self.bar.add_task("run", total=self.total, ok="")

        def advance(result: EpisodeResult) -> None:
            self.successes += result.success
            assert self.bar is not None
            self.bar.update(tid, advance=1, ok=f"{self.successes} reached the goal")

        return advance

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()


def _fmt(x: float) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _trace_json(task: GroundTask, record: StepRecord) -> dict[str, object]:
    d: Decision = record.decision
    actions = {}
    for a in np.flatnonzero(d.applicable):
        q = d.q[a]
        actions[task.decisions[a].name] = {
            "q": None if np.isnan(q) else float(q),
            "visits": int(d.visits[a]),
        }
    return {
        "step": record.step,
        "action": task.decisions[record.action].name,
        "explored": record.explored,
        "reward": record.reward,
        "actions": actions,
    }


def _trace_line(task: GroundTask, episode: int, record: StepRecord) -> str:
    d = record.decision
    parts = []
    for a in d.ranked():
        q = d.q[a]
        mark = "*" if a == record.action else " "
        parts.append(f"{mark}{task.decisions[a].name}={_fmt(q)}/{int(d.visits[a])}")
    head = f"ep {episode} step {record.step}: {task.decisions[record.action].name}"
    if record.explored:
        head += " (explored)"
    return head + f"  reward {record.reward:g}\n    " + "  ".join(parts)


def _print_summary(
    task: GroundTask, planner: str, budget: str, depth: int | None, heuristic: str, s: RunSummary
) -> None:
    from rich.table import Table

    setting = f"{planner}" + ("" if planner == "random" else f", {budget}")
    if depth is not None:
        setting += f", depth {depth}, heuristic {heuristic}"
    table = Table(title=f"{task.name}: {setting}", show_header=False)
    table.add_column("measure")
    table.add_column("value", justify="right")
    ok = sum(e.success for e in s.episodes)
    table.add_row("episodes", str(s.n))
    table.add_row("success rate", f"{s.success_rate:.1%} ({ok}/{s.n})")
    if s.mean_steps is None:
        table.add_row("steps to goal", "— (no successful episode)")
    else:
        table.add_row("steps to goal", f"{s.mean_steps:.2f} ± {s.sd_steps:.2f} (mean ± sd)")
    table.add_row("dead ends", str(s.dead_ends))
    table.add_row("truncated", str(sum(e.truncated for e in s.episodes)))
    table.add_row("mean return", f"{s.mean_return:.3f}")
    table.add_row("planning time / decision", f"{s.seconds_per_decision * 1000:.2f} ms")
    out.print(table)


def _model_exists(model: Path) -> bool:
    """A model is the pair MODEL.npz + MODEL.json; accept any of the three spellings."""
    from relplan.learn.model import model_paths

    return any(p.exists() for p in model_paths(model))


def _rollout_horizon(text: str | None) -> int | str | None:
    """`--rollout-horizon`: a whole number of decisions, or `remaining`."""
    if text is None or text == "remaining":
        return text
    try:
        return int(text)
    except ValueError:
        raise fail(
            f"--rollout-horizon must be a whole number or 'remaining' (got {text!r})"
        ) from None
