"""The default planner against the exact optimum on many small random tasks.

    python benchmarks/bench_random_tasks.py                 # 32 tasks, 100 episodes each
    python benchmarks/bench_random_tasks.py --tasks 8 --episodes 30 --setting mc
    python benchmarks/bench_random_tasks.py --json out.json --markdown out.md
    python benchmarks/bench_random_tasks.py --optimal       # also the optimal policy, same draws

The tasks are ``relplan.gen.random_tasks.solvable_tasks(--tasks, --seed)``: random tasks
the exact solver solves within their horizon, with an optimal success probability P* of
at least 0.5. On each, ``--episodes`` episodes of the planner setting (``default``:
``relplan run FILE``'s default, :data:`relplan.plan.defaults.DEFAULT`; ``mc``: the thesis's
planner; ``mc-mean``, ``thts``) run with seed 0, and the ratio success / P* is reported per
task with its standard error sqrt(s (1 - s) / n) / P*, then the distribution over tasks:
mean, worst, quartiles, and how many reach 95 % and 80 % of P*. The success rate of a
finite number of episodes is noisy: with 100 episodes and P* = 0.7 one standard error of
the ratio is about 0.065 for a planner as good as the optimum.

``--optimal`` also plays the exact solver's optimal policy
(:class:`relplan.plan.exact_policy.ExactPolicyPlanner`) through the same episodes, seed 0:
the world's draws are keyed by the episode, not by the planner, so both meet the same
luck, and the ratio of the two success rates (success / optimal policy's success) is
reported next to success / P*. Where the optimum itself fails often, P* over ``n``
episodes is mostly the world's luck; the ratio of the two rates takes it out only while
both policies take the same decisions (after the first different one, the same draws
meet different states).

The decisions themselves, each against Q*, are ``bench_regret.py``'s (regret per
episode: the optimum's expected return minus the planner's, with far less noise than a
success rate).

``--figure STEM`` draws success / P* per task, sorted, with one standard error (and the
optimal policy's own success / P* with ``--optimal``) to STEM.png and STEM.svg.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from relplan.gen.random_tasks import solvable_tasks
from relplan.ground import ground
from relplan.lang import load_text
from relplan.plan.defaults import DEFAULT, PlannerSetting, build_planner
from relplan.plan.episode import run_episodes
from relplan.plan.exact_policy import ExactPolicyPlanner
from relplan.plan.heuristic import HeuristicRequest, make_heuristic

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_suite import cpu_name, save_figure  # noqa: E402

SETTINGS: dict[str, PlannerSetting] = {
    "default": DEFAULT,
    # the default at its minimum budget, whatever the task's size (before the effort)
    "default-fixed": dataclasses.replace(DEFAULT, effort=None),
    "default-prior": dataclasses.replace(DEFAULT, init_prior="random"),
    "mc": PlannerSetting("mc"),
    "mc-mean": PlannerSetting(
        "mc", backup="mean", first_action="round-robin", rollout_horizon="remaining"
    ),
    "thts": PlannerSetting("thts", backup="maxuct"),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--tasks", type=int, default=32)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first task seed")
    p.add_argument("--setting", choices=list(SETTINGS), default="default")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--markdown", type=Path, default=None)
    p.add_argument(
        "--optimal",
        action="store_true",
        help="also run the optimal policy on the same episodes (success / its success)",
    )
    p.add_argument("--figure", type=Path, default=None, help="STEM: write STEM.png and STEM.svg")
    args = p.parse_args(argv)
    setting = SETTINGS[args.setting]
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"CPU: {cpu_name()}, load average {load}; setting {args.setting}: {setting.describe()}",
        flush=True,
    )
    rows = []
    t_start = time.perf_counter()
    for st in solvable_tasks(args.tasks, args.seed):
        domain = load_text(st.text, name=f"random-{st.seed}.rules").domain
        assert domain is not None
        task = ground(domain)
        h = None
        if setting.heuristic != "none":
            h = make_heuristic(setting.heuristic, HeuristicRequest(task=task, quiet=True))
        planner = build_planner(task, setting, h)
        summary = run_episodes(task, planner, args.episodes, seed=0)
        s, n, ps = summary.success_rate, summary.n, st.success_probability
        row = {
            "seed": st.seed,
            "states": st.states,
            "p_star": ps,
            "success": s,
            "ratio": s / ps,
            "se": math.sqrt(s * (1 - s) / n) / ps,
            "ms_per_decision": 1000 * summary.seconds_per_decision,
        }
        extra = ""
        if args.optimal:
            best = run_episodes(task, ExactPolicyPlanner(task), args.episodes, seed=0)
            so = best.success_rate
            row["optimal_success"] = so
            row["optimal_ratio"] = s / so if so > 0 else math.nan
            extra = f", optimal policy {so:.2f} (ratio {row['optimal_ratio']:.3f})"
        rows.append(row)
        print(
            f"task {st.seed:4d}: {st.states:5d} states, P* = {ps:.3f}, success {s:.2f}, "
            f"ratio {row['ratio']:.3f} ± {row['se']:.3f}{extra}, "
            f"{row['ms_per_decision']:.1f} ms/decision",
            flush=True,
        )
    ratios = np.array([r["ratio"] for r in rows])
    q1, med, q3 = np.percentile(ratios, [25, 50, 75])
    worst = min(rows, key=lambda r: r["ratio"])
    summary_text = (
        f"{len(rows)} random tasks ({min(r['states'] for r in rows)}-"
        f"{max(r['states'] for r in rows)} states, P* {min(r['p_star'] for r in rows):.2f}-"
        f"{max(r['p_star'] for r in rows):.2f}), {args.episodes} episodes each, setting "
        f"{args.setting} ({setting.describe()}):\n"
        f"success / P*: mean {ratios.mean():.3f}, worst {ratios.min():.3f} (task "
        f"{worst['seed']}, ± {worst['se']:.3f}), quartiles {q1:.3f} / {med:.3f} / {q3:.3f}; "
        f"{int((ratios >= 0.95).sum())} of {len(rows)} reach 95 % of P*, "
        f"{int((ratios >= 0.8).sum())} reach 80 %; "
        f"{time.perf_counter() - t_start:.0f} s wall, load average at the end "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    if args.optimal:
        opt = np.array([r["optimal_ratio"] for r in rows])
        w = min(rows, key=lambda r: r["optimal_ratio"])
        summary_text += (
            f"\nsuccess / the optimal policy's success on the same episodes: mean "
            f"{np.nanmean(opt):.3f}, worst {np.nanmin(opt):.3f} (task {w['seed']}: "
            f"{w['success']:.2f} against {w['optimal_success']:.2f}); "
            f"{int((opt >= 0.95).sum())} of {len(rows)} reach 95 %, "
            f"{int((opt >= 0.8).sum())} reach 80 %"
        )
    print(summary_text, flush=True)
    if args.figure is not None:
        figure(rows, args.figure, f"{args.setting}, {args.episodes} episodes per task")
    if args.json is not None:
        tmp = args.json.with_name(f".{args.json.name}.tmp")
        tmp.write_text(json.dumps({"setting": args.setting, "tasks": rows}, indent=1))
        tmp.replace(args.json)
    if args.markdown is not None:
        lines = [
            summary_text.replace("\n", " "),
            "",
            "| task | states | P* | success | success / P* | ms / decision |"
            + (" optimal policy | success / its |" if args.optimal else ""),
            "| ---: | ---: | ---: | ---: | ---: | ---: |"
            + (" ---: | ---: |" if args.optimal else ""),
        ]
        for r in rows:
            lines.append(
                f"| {r['seed']} | {r['states']} | {r['p_star']:.3f} | {r['success']:.2f} "
                f"| {r['ratio']:.3f} ± {r['se']:.3f} | {r['ms_per_decision']:.1f} |"
                + (
                    f" {r['optimal_success']:.2f} | {r['optimal_ratio']:.3f} |"
                    if args.optimal
                    else ""
                )
            )
        tmp = args.markdown.with_name(f".{args.markdown.name}.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(args.markdown)
    return 0


def figure(rows: list[dict], stem: Path, title: str) -> None:
    """Success / P* per task, sorted, with one standard error; the optimal policy's own
    success / P* beside it where it was played."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = sorted(rows, key=lambda r: r["ratio"])
    x = np.arange(len(order))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.28 * len(order) + 2), 3.6))
    ax.errorbar(
        x,
        [r["ratio"] for r in order],
        yerr=[r["se"] for r in order],
        fmt="o",
        ms=4,
        capsize=2,
        label="planner: success / P*",
    )
    if "optimal_success" in order[0]:
        ax.plot(
            x,
            [r["optimal_success"] / r["p_star"] for r in order],
            "x",
            color="grey",
            label="optimal policy, same episodes: success / P*",
        )
    ax.axhline(0.8, color="red", lw=0.8, ls="--", label="80 %")
    ax.axhline(0.95, color="orange", lw=0.8, ls=":", label="95 %")
    ax.set_xticks(x, [str(r["seed"]) for r in order], rotation=90, fontsize=7)
    ax.set_xlabel("random task (seed), sorted by success / P*")
    ax.set_ylabel("success / P*")
    ax.set_title(f"random tasks: {title}", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, stem)


if __name__ == "__main__":
    raise SystemExit(main())
