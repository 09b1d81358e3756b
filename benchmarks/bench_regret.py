"""Where a planner setting loses against the optimum: each decision's regret under Q*.

    python benchmarks/bench_regret.py --tasks 32 --episodes 10          # random tasks 0..
    python benchmarks/bench_regret.py --tasks 16 --first 500 --episodes 50 --no-regret
    python benchmarks/bench_regret.py --files domains/crossing.rules --episodes 100
    python benchmarks/bench_regret.py --seeds 27 --episodes 3 -v --setting '{"init_samples": 32}'

For each task (random tasks of ``relplan.gen.random_tasks.solvable_tasks``, given seeds, or
``.rules`` files), the exact solver solves it within its horizon; then ``--episodes``
episodes of the setting (``relplan.plan.defaults.DEFAULT`` with the ``--setting`` JSON's
fields replaced) run with seed 0. For every decision taken, the regret
``max_a Q*(s, a) - Q*(s, taken)`` is summed by the decision's name: the table says which
decisions lose the return (``-v`` prints each such decision with the planner's own
estimates). Printed per task: P*, success, success / P*, the mean return against the
optimal expected return, regret per episode, CPU milliseconds per decision
(``time.process_time``, the planning and the episode's own steps); at the end the
distribution of success / P* (over the tasks whose goal can be reached: P* > 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from relplan.gen.random_tasks import random_task, solvable_tasks
from relplan.ground import GroundTask, ground
from relplan.lang import load_text
from relplan.lang.load import load_file
from relplan.plan.defaults import DEFAULT, PlannerSetting, build_planner
from relplan.plan.episode import run_episode
from relplan.plan.exact import Solution, solve
from relplan.plan.heuristic import HeuristicError, HeuristicRequest, make_heuristic


def regret_run(
    task: GroundTask,
    setting: PlannerSetting,
    episodes: int,
    sol: Solution | None,
    verbose: bool = False,
) -> tuple[float, float, dict[str, float], float, float]:
    """(success rate, regret per episode, regret by decision name, CPU ms per decision,
    mean return)."""
    h = None
    if setting.heuristic != "none":
        try:
            h = make_heuristic(setting.heuristic, HeuristicRequest(task=task, quiet=True))
        except HeuristicError:  # as `relplan run` does: plan without it (e.g. no goal)
            setting = dataclasses.replace(setting, heuristic="none", depth=None, init="none")
    planner = build_planner(task, setting, h)
    names = [d.name for d in task.decisions]
    successes, regret, decisions, returns = 0, 0.0, 0, 0.0
    lost: dict[str, float] = {}
    t0 = time.process_time()
    for e in range(episodes):
        r = run_episode(task, planner, 0, e, keep_records=sol is not None)
        successes += r.success
        decisions += r.steps
        returns += r.return_
        for rec in r.records if sol is not None else []:
            q = sol.q_values(rec.state)
            if not q:
                continue
            best = max(q.values())
            loss = best - q[rec.action]
            if loss <= 1e-6:
                continue
            regret += loss
            lost[names[rec.action]] = lost.get(names[rec.action], 0.0) + loss
            if verbose:
                d = rec.decision
                optimal = [
                    (names[a], round(float(d.q[a]), 2), int(d.visits[a]))
                    for a in q
                    if q[a] >= best - 1e-6
                ]
                print(
                    f"  episode {e} step {rec.step}: took {names[rec.action]} "
                    f"(Q* {q[rec.action]:.2f}, best {best:.2f}; planner's q "
                    f"{d.q[rec.action]:.2f}); optimal: {optimal}"
                )
    cpu = 1000 * (time.process_time() - t0) / max(decisions, 1)
    return successes / episodes, regret / episodes, lost, cpu, returns / episodes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--tasks", type=int, default=8, help="random tasks from --first on")
    p.add_argument("--first", type=int, default=0, help="first random-task seed")
    p.add_argument("--seeds", type=int, nargs="*", help="these random tasks instead")
    p.add_argument("--files", nargs="*", help=".rules files instead")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--setting", default="{}", help="JSON: PlannerSetting fields to replace")
    p.add_argument("--max-states", type=int, default=50_000)
    p.add_argument("--no-regret", action="store_true", help="success only (faster)")
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(argv)
    setting = dataclasses.replace(DEFAULT, **json.loads(args.setting))
    print(setting.describe(), flush=True)
    if args.files:
        items = [(Path(f).stem, ground(load_file(f).domain)) for f in args.files]
    else:
        texts = (
            [(s, random_task(s)) for s in args.seeds]
            if args.seeds
            else [(st.seed, st.text) for st in solvable_tasks(args.tasks, args.first)]
        )
        items = [(s, ground(load_text(t, name=f"random-{s}.rules").domain)) for s, t in texts]
    ratios = []
    for name, task in items:
        sol = solve(task, include_horizon=True, max_states=args.max_states)
        ps = sol.success_probability
        rate, reg, lost, cpu, ret = regret_run(
            task, setting, args.episodes, None if args.no_regret else sol, args.verbose
        )
        if ps > 0:  # a goal-less task (or one whose goal is unreachable) has no ratio
            ratios.append(rate / ps)
        ratio = f"{rate / ps:.3f}" if ps > 0 else "- (no reachable goal)"
        top = sorted(lost.items(), key=lambda kv: -kv[1])[:3]
        print(
            f"task {name}: P* {ps:.3f}, success {rate:.2f}, success / P* {ratio}, "
            f"return {ret:.2f} (optimum {sol.expected_return:.2f}), "
            f"regret / episode {reg:.2f}, {cpu:.1f} CPU ms / decision; most lost by "
            + ", ".join(f"{k} {v / args.episodes:.2f}" for k, v in top),
            flush=True,
        )
    r = np.array(ratios)
    if not len(r):
        return 0
    print(
        f"success / P*: mean {r.mean():.3f}, worst {r.min():.3f}; {(r >= 0.95).sum()} of {len(r)}"
        f" >= 95 %, {(r >= 0.8).sum()} >= 80 %"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
