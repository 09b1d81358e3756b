"""Transfer: lifted heuristics trained on small instances, used on big ones.

    python benchmarks/bench_transfer.py toolbox            # 3x3..4x5 -> 3x3..6x6
    python benchmarks/bench_transfer.py delivery           # 2-4 parcels -> 6 and 12
    python benchmarks/bench_transfer.py toolbox --planner thts   # the tree search instead
    python benchmarks/bench_transfer.py toolbox --planner thts --init heuristic  # PROST's
    python benchmarks/bench_transfer.py toolbox --episodes 10 --out /tmp/t   # quicker

For one instance family it

1. collects training data with ``mc`` on the small training instances (greedy episodes
   and exploring ones, as the default recipe; ``relplan collect FILE...`` does the same),
2. fits ridge on the lifted features WL and PC (λ by 5-fold CV, unreached rows left out),
3. runs the planner at equal rollouts per decision on every test instance with no
   heuristic and with each lifted heuristic, the same episode seeds for all: ``mc``
   (``--planner mc``, the default) with full random rollouts against rollouts truncated
   after ``--depth`` decisions and valued by the heuristic; or ``thts`` (``--planner
   thts``: MaxUCT backups, as the default planner) with full random rollouts at the
   leaves against leaves valued by ``--depth`` random decisions (default 10) plus the
   heuristic's value (``relplan run --heuristic ridge-WL``'s recipe), or, with ``--init
   heuristic``, the heuristic's values at the leaves and in new nodes' initialisation
   (the default planner's recipe for h_add, which a learned value misleads), and
4. solves each test instance exactly where the solver finishes (its optimal success
   probability and expected decisions are the reference).

It writes ``transfer-FAMILY-PLANNER.json`` and a markdown table to ``--out`` and the figure
(success and steps against instance size) as PNG and SVG. Every random choice flows from
``--seed``. Timings: CPU ms per decision (``time.process_time`` over the episodes, the
heuristic included; run with ``NUMBA_NUM_THREADS=1``), wall ms in the JSON, and the load
average at the start and after each run, on this machine only (no cross-run comparison).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import subprocess
import textwrap
import time
from pathlib import Path

import numpy as np

import relplan
from relplan.ground.task import GroundTask
from relplan.learn.collect import CollectStats, collect, default_planner
from relplan.learn.dataset import DatasetWriter, read_dataset
from relplan.learn.features import FeatureKind
from relplan.learn.heuristic import has_success_counts
from relplan.learn.lifted import DEFAULT_HASH, DEFAULT_ITERATIONS, WL_HASHES
from relplan.learn.lifted_heuristic import TREE_DEPTH, LiftedRidgeHeuristic
from relplan.learn.model import load_model, save_model
from relplan.learn.train import fit_model
from relplan.plan.defaults import DEFAULT
from relplan.plan.episode import run_episodes
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.thts import THTSOptions, THTSPlanner

ROOT = Path(__file__).resolve().parents[1]

FAMILIES = {
    # name: (generator module, training sizes, test sizes, size label, size of an instance)
    "toolbox": (
        "relplan.gen.toolbox_family",
        [(3, 3), (3, 4), (3, 5), (4, 4), (4, 5)],
        [(3, 3), (4, 4), (5, 5), (6, 6)],
        "agents x objects",
    ),
    "delivery": (
        "relplan.gen.delivery",
        [(2, 6, 2), (2, 6, 3), (2, 8, 4), (3, 8, 4)],
        [(2, 8, 4), (4, 12, 6), (4, 12, 12)],
        "vans x sites x parcels",
    ),
}
# training episodes per instance, (exploring, greedy): delivery's instances are longer
TRAIN_EPISODES = {"toolbox": (3, 6), "delivery": (2, 4)}


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def task_of(module: str, size: tuple[int, ...]) -> GroundTask:
    import importlib

    gen = importlib.import_module(module)
    loaded = relplan.load_text(gen.whole_text(*size))
    assert loaded.domain is not None
    return relplan.ground(loaded.domain)


def label(size: tuple[int, ...]) -> str:
    return "x".join(map(str, size))


def training_planner(task: GroundTask, args: argparse.Namespace):
    """None (collect's own mc at ``--train-rollouts``), or the default planner of
    ``relplan run`` (thts, MaxUCT, h_add, risk) at its own trials, whose Q are the targets."""
    return None if args.train_planner == "mc" else default_planner(task)


def collect_training(
    module: str, sizes: list[tuple[int, ...]], path: Path, args: argparse.Namespace
) -> CollectStats:
    stats = CollectStats()
    with DatasetWriter(path) as writer:
        first = 0
        for size in sizes:
            task = task_of(module, size)
            for episodes, explore in ((args.train_explore, 0.3), (args.train_greedy, 0.0)):
                collect(
                    task,
                    writer,
                    planner=training_planner(task, args),
                    rollouts=args.train_rollouts,
                    episodes=episodes,
                    explore=explore,
                    seed=args.seed,
                    first_episode=first,
                    stats=stats,
                    instance=label(size),
                )
                first += episodes
    return stats


def make_planner(
    task: GroundTask, heuristic, args: argparse.Namespace, weight: float | None = None
):
    """The planner of the comparison: without a heuristic, full random rollouts; with one,
    its values where the rollouts are cut (mc) or at the leaves and new nodes (thts).
    ``default``: relplan run's default planner (thts + h_add + risk) against the same with
    the learned heuristic in h_add's place, as ``relplan run --heuristic ridge-WL`` sets it
    up (its values after ``--depth`` random decisions, ``--init``), or, with a ``weight``,
    mixed with h_add, ``V = weight·V̂ + (1 - weight)·V_hadd``, on the default's own depth
    and initialisation (``relplan run --heuristic ridge-WL --learned-weight W``)."""
    if args.planner == "default":
        from relplan.plan.defaults import build_planner

        if heuristic is None:
            return default_planner(task, args.rollouts)
        if weight is not None:
            from relplan.plan.heuristic import HeuristicRequest, make_heuristic

            opts_m = THTSOptions(
                rollouts=args.rollouts,
                backup=DEFAULT.backup,  # type: ignore[arg-type]
                depth=DEFAULT.depth,
                init=DEFAULT.init,
                risk=DEFAULT.risk,
                learned_weight=weight,
            )
            relaxation = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
            return THTSPlanner(task, opts_m, heuristic, relaxation=relaxation)
        learned = dataclasses.replace(
            DEFAULT,
            rollouts=args.rollouts,
            heuristic=heuristic.name,
            depth=args.depth,
            init=args.init,
        )
        return build_planner(task, learned, heuristic)
    if args.planner == "thts":
        prost = args.init == "heuristic"
        opts_t = THTSOptions(
            rollouts=args.rollouts,
            backup="maxuct",
            depth=None if heuristic is None else (0 if prost else args.depth),
            init="heuristic" if heuristic is not None and prost else "none",
        )
        return THTSPlanner(task, opts_t, heuristic)
    depth = None if heuristic is None else args.depth
    return MCPlanner(task, MCOptions(rollouts=args.rollouts, depth=depth), heuristic)


def run(task: GroundTask, heuristic, args: argparse.Namespace, weight: float | None = None) -> dict:
    planner = make_planner(task, heuristic, args, weight)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = run_episodes(task, planner, args.episodes, args.seed + 1000)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    results = summary.episodes
    ok = [r for r in results if r.success]
    decisions = sum(r.steps for r in results)
    return {
        "episodes": len(results),
        "success": len(ok) / len(results),
        "successes": len(ok),
        "dead_ends": sum(r.dead_end for r in results),
        "truncated": sum(r.truncated for r in results),
        "steps_mean": float(np.mean([r.steps for r in ok])) if ok else None,
        "steps_sd": float(np.std([r.steps for r in ok], ddof=1)) if len(ok) > 1 else None,
        "return_mean": float(np.mean([r.return_ for r in results])),
        "ms_per_decision": 1000 * sum(r.seconds for r in results) / max(decisions, 1),
        "wall_s": wall,
        "cpu_s": cpu,
        "cpu_ms_per_decision": 1000 * cpu / max(decisions, 1),
        "load_after": os.getloadavg()[0],
    }


def progress(size: str, name: str, r: dict) -> None:
    """One line per finished run (a long run's figures survive its being stopped)."""
    steps = "-" if r["steps_mean"] is None else f"{r['steps_mean']:.1f}"
    print(
        f"  {size} {name}: {r['successes']}/{r['episodes']}, {steps} steps, "
        f"{r['dead_ends']} dead ends, {r['cpu_ms_per_decision']:.1f} CPU ms/decision, "
        f"{r['cpu_s']:.0f} CPU s, load {r['load_after']:.1f}",
        flush=True,
    )


def exact(task: GroundTask, max_states: int) -> dict | None:
    from relplan.plan.exact import solve

    try:
        sol = solve(task, max_states=max_states)
    except Exception as exc:  # too large, or a chaining loop: no reference then
        return {"solved": False, "why": str(exc).splitlines()[0][:120]}
    return {
        "solved": True,
        "success": float(sol.success_probability),
        "expected_decisions": float(sol.expected_decisions),
        "min_decisions": sol.min_decisions,
    }


def figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = [row["size"] for row in result["test"]]
    x = np.arange(len(sizes))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.4))
    names = ["none", *result["heuristics"]]
    for i, name in enumerate(names):
        succ = [row["runs"][name]["success"] for row in result["test"]]
        steps = [row["runs"][name]["steps_mean"] for row in result["test"]]
        off = (i - (len(names) - 1) / 2) * 0.08
        a1.plot(x + off, succ, "o-", label=f"{result['planner']} + {name}")
        steps_ = [np.nan if s is None else s for s in steps]
        a2.plot(x + off, steps_, "o-", label=f"{result['planner']} + {name}")
    ex = [row["exact"] for row in result["test"]]
    ex_x = [i for i, e in enumerate(ex) if e and e.get("solved")]
    if ex_x:
        a1.plot(ex_x, [ex[i]["success"] for i in ex_x], "k*", ms=12, label="exact optimum")
        a2.plot(
            ex_x, [ex[i]["expected_decisions"] for i in ex_x], "k*", ms=12, label="exact optimum"
        )
    for ax, what in ((a1, "success rate"), (a2, "mean steps (successful episodes)")):
        ax.set_xticks(x, sizes)
        ax.set_xlabel(result["size_label"] + " (trained on " + ", ".join(result["train"]) + ")")
        ax.set_ylabel(what)
        ax.grid(alpha=0.3)
    a1.set_ylim(-0.05, 1.05)
    a1.legend(fontsize=8)
    loads = [r["load_after"] for row in result["test"] for r in row["runs"].values()]
    head = textwrap.fill(
        f"{result['family']}: {result['setting']}, {result['episodes']} episodes", 120
    )
    fig.suptitle(
        f"{head}\n"
        f"{result['cpu']}, {os.cpu_count()} cores shared, load average "
        f"{min(loads):.0f}-{max(loads):.0f} (the same machine's other jobs)",
        fontsize=9,
    )
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(path.with_suffix(f".{ext}"))
    plt.close(fig)


def fisher_greater(a: int, n: int, b: int, m: int) -> float:
    """One-sided Fisher exact p that ``a`` successes in ``n`` beat ``b`` in ``m`` by luck:
    the hypergeometric chance of ``a`` or more of the ``a + b`` successes falling in the
    first ``n`` episodes, the margins fixed."""
    k = a + b
    total = math.comb(n + m, k)
    return sum(math.comb(n, i) * math.comb(m, k - i) for i in range(a, min(n, k) + 1)) / total


def table(result: dict) -> str:
    names = ["none", *result["heuristics"]]
    head = "| instance | " + " | ".join(f"{result['planner']} + {n}" for n in names) + " | exact |"
    lines = [head, "|" + " --- |" * (len(names) + 2)]
    for row in result["test"]:
        cells = []
        base = row["runs"]["none"]
        for n in names:
            r = row["runs"][n]
            steps = "—" if r["steps_mean"] is None else f"{r['steps_mean']:.1f}"
            p = ""
            if n != "none":
                pv = fisher_greater(
                    r["successes"], r["episodes"], base["successes"], base["episodes"]
                )
                p = f", p {pv:.2g}"
            cells.append(
                f"{r['successes']}/{r['episodes']}, {steps} steps, {r['dead_ends']} dead ends, "
                f"{r['cpu_ms_per_decision']:.0f} ms{p}"
            )
        e = row["exact"]
        ex = (
            f"P* = {e['success']:.2f}, {e['expected_decisions']:.1f} decisions"
            if e and e.get("solved")
            else "too large"
        )
        lines.append(f"| {row['size']} | " + " | ".join(cells) + f" | {ex} |")
    return "\n".join(lines)


def setting(args: argparse.Namespace) -> str:
    if args.planner == "default":
        how = (
            "its values at the leaves and in new nodes"
            if args.init == "heuristic"
            else f"leaves valued by {args.depth} random decisions, then its value"
        )
        if args.learned_weights:
            return (
                f"relplan run's default planner (thts, MaxUCT, risk), {args.rollouts} "
                f"trials/decision; none: its h_add (no learning); a learned heuristic wW: "
                f"mixed with h_add, V = W·V̂ + (1 - W)·V_hadd, the default's depth 0 and "
                f"initialisation ('own': {how})"
            )
        return (
            f"relplan run's default planner (thts, MaxUCT, risk), {args.rollouts} "
            f"trials/decision; none: its h_add (no learning); a learned heuristic in h_add's "
            f"place: {how}"
        )
    if args.planner == "thts":
        how = (
            "its values at the leaves and in new nodes"
            if args.init == "heuristic"
            else f"leaves valued by {args.depth} random decisions, then its value"
        )
        return (
            f"thts (MaxUCT), {args.rollouts} trials/decision; none: random rollouts at the "
            f"leaves; a heuristic: {how}"
        )
    return (
        f"mc (max backup), {args.rollouts} rollouts/decision; none: full random rollouts; "
        f"a heuristic: rollouts cut after {args.depth} decisions"
    )


def data_tag(args: argparse.Namespace, *, with_hash: bool = True) -> str:
    """What sets the data (and, ``with_hash``, the models) apart from the default recipe's
    (mc on the family's training sizes, the default hash)."""
    tag = "" if args.train_planner == "mc" else f"-train-{args.train_planner}"
    if args.train_sizes:
        tag += "-" + args.train_sizes.replace(",", "-")
    return tag + ("" if args.hash == DEFAULT_HASH or not with_hash else f"-{args.hash}")


def stem_of(args: argparse.Namespace) -> str:
    """The name of the run's JSON, table and figure."""
    stem = f"transfer-{args.family}-{args.planner}"
    if args.planner == "thts" and args.init == "heuristic":
        stem += "-init"
    if args.learned_weights:
        stem += "-mix"
    return stem + data_tag(args)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("family", choices=sorted(FAMILIES))
    p.add_argument("--planner", choices=("mc", "thts", "default"), default="mc")
    p.add_argument("--kinds", default="WL,PC", help="lifted feature kinds to compare")
    p.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS, help="WL iterations")
    p.add_argument("--hash", choices=WL_HASHES, default=DEFAULT_HASH, help="WL's message hash")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--rollouts", type=int, default=None, help="default: 50 (mc), 100 (thts)")
    p.add_argument("--depth", type=int, default=None, help=f"default: 10 (mc), {TREE_DEPTH} (thts)")
    p.add_argument(
        "--init",
        choices=("none", "heuristic"),
        default="none",
        help="thts: heuristic = the heuristic at depth 0 and in new nodes (PROST's recipe)",
    )
    p.add_argument(
        "--learned-weights",
        default=None,
        help="default planner: comma-separated weights w of the learned value mixed with "
        "h_add, V = w·V̂ + (1 - w)·V_hadd (relplan run's --learned-weight); 'own' is "
        "the heuristic's own recipe (--depth, --init, unmixed). Default: own",
    )
    p.add_argument("--train-rollouts", type=int, default=200, help="mc's, when it collects")
    p.add_argument(
        "--train-planner",
        choices=("mc", "thts"),
        default="mc",
        help="who collects the training data: mc (targets: best rollout returns) or the "
        "default planner (thts + h_add + risk; targets: its MaxUCT Q)",
    )
    p.add_argument("--train-greedy", type=int, default=None, help="default: 6 toolbox, 4 delivery")
    p.add_argument("--train-explore", type=int, default=None, help="default: 3 toolbox, 2 delivery")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--max-states", type=int, default=200_000)
    p.add_argument("--only", default=None, help="comma-separated test sizes (e.g. 5x5,6x6)")
    p.add_argument(
        "--train-sizes",
        default=None,
        help="comma-separated training sizes instead of the family's (e.g. 2x6x2,4x12x4)",
    )
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results-data" / "transfer")
    p.add_argument("--figure", type=Path, default=None)
    p.add_argument(
        "--replot", action="store_true", help="redraw the figure from the run's JSON in --out"
    )
    args = p.parse_args(argv)
    if args.replot:
        stem = stem_of(args)
        result = json.loads((args.out / f"{stem}.json").read_text())
        figure(result, args.figure or ROOT / "docs" / "figures" / stem)
        return 0
    if args.rollouts is None:
        args.rollouts = {"thts": 100, "mc": 50, "default": DEFAULT.rollouts}[args.planner]
    if args.depth is None:
        args.depth = 10 if args.planner == "mc" else TREE_DEPTH
    explore, greedy = TRAIN_EPISODES[args.family]
    args.train_explore = explore if args.train_explore is None else args.train_explore
    args.train_greedy = greedy if args.train_greedy is None else args.train_greedy
    module, train_sizes, test_sizes, size_label = FAMILIES[args.family]
    if args.only:
        test_sizes = [s for s in test_sizes if label(s) in args.only.split(",")]
    if args.train_sizes:
        train_sizes = [tuple(int(x) for x in s.split("x")) for s in args.train_sizes.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    data = args.out / f"train-{args.family}{data_tag(args, with_hash=False)}.jsonl"
    t0 = time.perf_counter()
    if not data.exists():
        stats = collect_training(module, train_sizes, data, args)
        print(
            f"collected {stats.records} states on {len(train_sizes)} instances "
            f"({stats.successes} of {stats.episodes} episodes reached the goal) "
            f"in {time.perf_counter() - t0:.0f} s"
        )
    ds = read_dataset(data)
    models = {}
    fits = {}
    weights: list[float | None] = [None]
    if args.learned_weights:
        if args.planner != "default":
            p.error("--learned-weights mixes with the default planner's h_add: --planner default")
        weights = [None if w == "own" else float(w) for w in args.learned_weights.split(",")]
    for kind in (FeatureKind(k) for k in args.kinds.split(",")):
        base = args.out / (f"model-{args.family}-{kind.value}" + data_tag(args))
        res = fit_model(
            ds,
            kind,
            seed=args.seed,
            drop_unreached=has_success_counts(ds),  # mc's data; thts's Q need no dropping
            iterations=args.iterations,
            wl_hash=args.hash,
        )
        save_model(res.model, base)
        model = load_model(base)
        for w in weights:
            name = f"ridge-{kind.value}" + ("" if w is None else f" w{w:g}")
            models[name] = (model, f"ridge-{kind.value}", w)
        info = res.model.meta.training
        fits[kind.value] = {
            "columns": res.model.meta.n_features,
            "lambda": res.model.meta.lam,
            "chi_train": info.chi_train,
            "chi_cv": info.chi_cv,
            "rows": info.rows,
        }
        print(f"{kind.value}: {res.model.meta.n_features} colours, χ_cv {info.chi_cv:.3f}")
    result: dict = {
        "family": args.family,
        "size_label": size_label,
        "train": [label(s) for s in train_sizes],
        "train_records": len(ds),
        "train_planner": args.train_planner,
        "fits": fits,
        "planner": args.planner,
        "setting": setting(args),
        "iterations": args.iterations,
        "wl_hash": args.hash,
        "rollouts": args.rollouts,
        "depth": 0 if args.planner == "thts" and args.init == "heuristic" else args.depth,
        "init": args.init if args.planner == "thts" else None,
        "episodes": args.episodes,
        "seed": args.seed,
        "cpu": cpu_name(),
        "load_at_start": os.getloadavg()[0],
        "learned_weights": weights,
        "heuristics": list(models),
        "test": [],
    }
    for size in test_sizes:
        task = task_of(module, size)
        row = {"size": label(size), "facts": task.n_facts, "runs": {}}
        row["runs"]["none"] = run(task, None, args)
        progress(label(size), "none", row["runs"]["none"])
        for name, (model, hname, w) in models.items():
            row["runs"][name] = run(task, LiftedRidgeHeuristic(model, task, hname), args, w)
            progress(label(size), name, row["runs"][name])
        row["exact"] = exact(task, args.max_states)
        result["test"].append(row)
        print(
            f"{label(size)}: "
            + "; ".join(
                f"{n} {100 * r['success']:.0f}% "
                f"{'-' if r['steps_mean'] is None else round(r['steps_mean'], 1)} steps "
                f"{r['cpu_ms_per_decision']:.0f} CPU ms"
                for n, r in row["runs"].items()
            ),
            flush=True,
        )
    stem = stem_of(args)
    (args.out / f"{stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    (args.out / f"{stem}.md").write_text(table(result) + "\n")
    fig = args.figure or ROOT / "docs" / "figures" / stem
    figure(result, fig)
    print(table(result))
    print(f"CPU: {result['cpu']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
