"""The compiled tree search (`thts`) against the Python `uct`: planning time per decision.

    python benchmarks/bench_thts.py            # N = 100 on three domains (a few minutes)
    python benchmarks/bench_thts.py --quick    # fewer decisions
    python benchmarks/bench_thts.py --json out.json

Both planners run in the same process, one after the other on each domain, with the same
budget (N = 100 simulations per decision) and the same leaf evaluation (a random rollout
to the end of the episode), each with its defaults otherwise: uct in waves of
round(sqrt(N)) = 10 simulations, thts sequential with the mean backup. Times are planning
seconds per decision over whole episodes (the real steps excluded), so the states are the
ones a planner meets; thts's compiled code is loaded (or compiled) before timing. The
ratio uct / thts is printed per domain; the issue's target is at least 20x at N = 100.
The machine is shared: compare the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.episode import run_episode
from relplan.plan.protocol import make_simulator_for
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.uct import UCTOptions, UCTPlanner

DOMAINS = Path(__file__).resolve().parents[1] / "domains"
CASES = ["toolbox.rules", "toolbox-horizon.rules", "delivery-family/delivery-2x4x2.rules"]
TARGET = 20.0


def per_decision(task, planner, min_decisions: int) -> dict:
    """Planning seconds per decision over whole episodes until ``min_decisions`` were made."""
    sim = make_simulator_for(task)
    decisions, seconds, episodes, successes = 0, 0.0, 0, 0
    while decisions < min_decisions:
        res = run_episode(task, planner, 0, episodes, simulator=sim, keep_records=False)
        decisions += res.steps
        seconds += res.seconds
        episodes += 1
        successes += res.success
    return {
        "ms_per_decision": 1000 * seconds / decisions,
        "decisions": decisions,
        "episodes": episodes,
        "success_rate": successes / episodes,
    }


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer decisions per measurement")
    ap.add_argument("--rollouts", type=int, default=100)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    n = args.rollouts
    uct_decisions = 20 if args.quick else 60
    thts_decisions = 100 if args.quick else 400
    rows = []
    print(f"CPU: {cpu_name()}; N = {n} simulations per decision")
    print(f"{'domain':40s} {'uct ms':>9s} {'thts ms':>9s} {'uct/thts':>9s}  success uct / thts")
    for name in CASES:
        task = ground(load_file(DOMAINS / name).domain)
        thts = THTSPlanner(task, THTSOptions(rollouts=n))
        t = time.perf_counter()
        thts.plan(
            make_simulator_for(task).reset(1, np.random.default_rng(0)), np.random.default_rng(0)
        )
        load_s = time.perf_counter() - t
        uct = per_decision(task, UCTPlanner(task, UCTOptions(rollouts=n)), uct_decisions)
        fast = per_decision(task, thts, thts_decisions)
        ratio = uct["ms_per_decision"] / fast["ms_per_decision"]
        rows.append({"domain": name, "uct": uct, "thts": fast, "ratio": ratio, "load_s": load_s})
        print(
            f"{name:40s} {uct['ms_per_decision']:9.2f} {fast['ms_per_decision']:9.3f} "
            f"{ratio:8.1f}x  {uct['success_rate']:.2f} / {fast['success_rate']:.2f}",
            flush=True,
        )
    worst = min(r["ratio"] for r in rows)
    verdict = "meets" if worst >= TARGET else "misses"
    print(f"slowest ratio {worst:.1f}x: {verdict} the {TARGET:.0f}x target at N = {n}")
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu_name(), "rollouts": n, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
