"""Planning speed: time per decision of `mc` (and `uct`) on the compiled engine, the numpy
engine and the reference; the first-call compile times of mc and thts.

    python benchmarks/bench_planner.py            # full run (a few minutes on 2 shared cores)
    python benchmarks/bench_planner.py --quick    # fewer decisions, smaller N on the reference
    python benchmarks/bench_planner.py --json out.json

Measured, in one run so that the ratios compare like with like on a noisy machine:

- mc at N = 10, 100, 1000 rollouts per decision on toolbox-horizon.rules (rollouts run to
  the goal or the 100-decision horizon, as the C++ original) and on toolbox.rules (rollouts
  also stop at dead ends), with the rollouts in the compiled engine
  (:mod:`relplan.sim.kernel` on the per-state step of :mod:`relplan.sim.step`, bit-word
  states, counter-based streams, rows on all threads when the batch is worth it;
  ``engine="numba"``, what ``auto`` uses when numba is installed) and in the numpy loop on
  the fast engine (``engine="fast"``, the same streams), and the speed-up;
- the first planning call of mc and of thts, separately: compiling into an empty cache and
  loading the cached code, each in child processes with their own NUMBA_CACHE_DIR (CPU
  seconds: what the compile notice of :data:`relplan.sim.kernel.COMPILE_SECONDS` says);
- the same planner driven by the reference interpreter (smaller N), and the ratio;
- uct at N = 100 on toolbox.rules (per-simulation Python tree code, batched in waves);
- 100 episodes of mc at N = 100 on toolbox.rules, wall time, with the kernel and without.

Decisions are those of real episodes (planning time only, the real steps excluded), so
the states are the ones a planner meets. Targets (issue 4): at most 5 ms per decision at
N = 100, and 100 episodes at N = 100 in under 30 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.episode import run_episode, run_episodes
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import make_simulator_for
from relplan.plan.uct import UCTOptions, UCTPlanner
from relplan.sim.kernel import HAVE_NUMBA

DOMAINS = Path(__file__).resolve().parents[1] / "domains"
TARGET_MS_N100 = 5.0
TARGET_EPISODES_S = 30.0


def per_decision(task, planner, engine: str, min_decisions: int, seed: int = 0) -> dict:
    """Planning seconds per decision over whole episodes until ``min_decisions`` were made."""
    sim = make_simulator_for(task, engine)
    decisions, seconds, episodes = 0, 0.0, 0
    while decisions < min_decisions:
        res = run_episode(task, planner, seed, episodes, simulator=sim, keep_records=False)
        decisions += res.steps
        seconds += res.seconds
        episodes += 1
    return {"ms_per_decision": 1000 * seconds / decisions, "decisions": decisions}


_FIRST_CALL = """
import time, numpy as np
from pathlib import Path
from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.thts import THTSOptions, THTSPlanner
task = ground(load_file(Path({path!r})).domain)
if {planner!r} == "mc":
    planner = MCPlanner(task, MCOptions(rollouts=10), engine="numba")
else:
    planner = THTSPlanner(task, THTSOptions(rollouts=10))
sim = planner.rollouts.sim if {planner!r} == "mc" else planner.sim
row = sim.reset(1, np.random.default_rng(0))
t, c = time.perf_counter(), time.process_time()
planner.plan(row, np.random.default_rng(0))
print(time.perf_counter() - t, time.process_time() - c)
"""


def _child(code: str, env: dict[str, str]) -> list[float]:
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    )
    return [float(x) for x in out.stdout.split()[-2:]]


def first_call_seconds(path: Path) -> dict[str, float]:
    """The first planning call of mc (the rollout kernel) and of thts (the tree search, the
    step and the rollout it calls), each compiled into an empty cache and then loaded from
    it, in child processes with their own NUMBA_CACHE_DIR: wall and CPU seconds."""
    figures: dict[str, float] = {}
    for planner in ("mc", "thts"):
        code = _FIRST_CALL.format(path=str(path), planner=planner)
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache, "NUMBA_NUM_THREADS": "1"}
            wall, cpu = _child(code, env)  # compiles
            figures[f"{planner}_compile_s"], figures[f"{planner}_compile_cpu_s"] = wall, cpu
            wall, cpu = _child(code, env)  # loads
            figures[f"{planner}_cached_s"], figures[f"{planner}_cached_cpu_s"] = wall, cpu
    return figures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer decisions, smaller reference N")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args()
    quick = args.quick
    rows: list[dict] = []

    def report(row: dict) -> None:
        rows.append(row)
        ratio = f"  x{row['ratio']:.1f} vs fast" if "ratio" in row else ""
        if "ratio_numba" in row:
            ratio += f", x{row['ratio_numba']:.0f} vs numba"
        if "speedup" in row:
            ratio = f"  {row['speedup']:.1f}x faster than fast"
        print(
            f"{row['domain']:<16} {row['planner']:<4} N={row['rollouts']:<5} {row['engine']:<9} "
            f"{row['ms_per_decision']:9.2f} ms/decision  ({row['decisions']} decisions){ratio}",
            flush=True,
        )

    first_call: dict[str, float] = {}
    if HAVE_NUMBA:
        first_call = first_call_seconds(DOMAINS / "toolbox.rules")
        for planner in ("mc", "thts"):
            print(
                f"{planner} first call: compiling (empty cache) "
                f"{first_call[f'{planner}_compile_cpu_s']:.1f} s CPU "
                f"({first_call[f'{planner}_compile_s']:.1f} s wall), loading the cache "
                f"{first_call[f'{planner}_cached_cpu_s']:.2f} s CPU; excluded from the rows below",
                flush=True,
            )
    else:
        print("numba cannot be imported: no kernel rows (`relplan info` says why)")
    for name in ("toolbox-horizon", "toolbox"):
        task = ground(load_file(DOMAINS / f"{name}.rules").domain)
        fast: dict[int, float] = {}
        kernel: dict[int, float] = {}
        for n in (10, 100, 1000):
            need = {10: 60, 100: 40, 1000: 14}[n] // (2 if quick else 1)
            planner = MCPlanner(task, MCOptions(rollouts=n), engine="fast")
            r = per_decision(task, planner, "fast", need)
            fast[n] = r["ms_per_decision"]
            report({"domain": name, "planner": "mc", "rollouts": n, "engine": "fast", **r})
            if HAVE_NUMBA:
                planner = MCPlanner(task, MCOptions(rollouts=n), engine="numba")
                r = per_decision(task, planner, "numba", need)
                r["speedup"] = fast[n] / r["ms_per_decision"]
                kernel[n] = r["ms_per_decision"]
                report({"domain": name, "planner": "mc", "rollouts": n, "engine": "numba", **r})
        for n in (10,) if quick else (10, 100):
            planner = MCPlanner(task, MCOptions(rollouts=n), engine="reference")
            r = per_decision(task, planner, "reference", 10 if quick else 20)
            r["ratio"] = r["ms_per_decision"] / fast[n]
            if n in kernel:
                r["ratio_numba"] = r["ms_per_decision"] / kernel[n]
            report({"domain": name, "planner": "mc", "rollouts": n, "engine": "reference", **r})

    toolbox = ground(load_file(DOMAINS / "toolbox.rules").domain)
    for wave in (1, 8):
        planner = UCTPlanner(toolbox, UCTOptions(rollouts=100, wave=wave), engine="fast")
        r = per_decision(toolbox, planner, "fast", 20 if quick else 40)
        report(
            {
                "domain": "toolbox",
                "planner": "uct",
                "rollouts": 100,
                "engine": f"fast w={wave}",
                **r,
            }
        )

    episodes = 20 if quick else 100
    walls: dict[str, dict] = {}
    best = "numba" if HAVE_NUMBA else "fast"  # what engine="auto" runs
    for engine in ("numba", "fast") if HAVE_NUMBA else ("fast",):
        planner = MCPlanner(toolbox, MCOptions(rollouts=100), engine=engine)
        t0 = time.perf_counter()
        summary = run_episodes(toolbox, planner, episodes, seed=0, engine=engine)
        wall = time.perf_counter() - t0
        walls[engine] = {"wall_seconds": wall, "decisions": summary.decisions}
        print(
            f"toolbox          mc   N=100   {engine:<6} {episodes} episodes: {wall:.2f} s wall "
            f"({summary.decisions} decisions, success {summary.success_rate:.0%}, "
            f"mean steps {summary.mean_steps})"
        )
    toolbox_ms = next(
        r["ms_per_decision"]
        for r in rows
        if r["domain"] == "toolbox" and r["planner"] == "mc" and r["rollouts"] == 100
        and r["engine"] == best
    )  # fmt: skip
    scaled = walls[best]["wall_seconds"] * (100 / episodes)
    print(
        f"\ntargets ({best}): mc N=100 on toolbox {toolbox_ms:.2f} ms/decision "
        f"(target <= {TARGET_MS_N100}) {'met' if toolbox_ms <= TARGET_MS_N100 else 'MISSED'}; "
        f"100 episodes {scaled:.1f} s (target < {TARGET_EPISODES_S}) "
        f"{'met' if scaled < TARGET_EPISODES_S else 'MISSED'}"
    )
    if args.json:
        doc = {
            "rows": rows,
            "first_call": first_call,
            "episodes": {"n": episodes, **walls},
            "targets": {
                "engine": best,
                "ms_per_decision_n100": toolbox_ms,
                "episodes_100_seconds": scaled,
            },
        }
        fd, tmp = tempfile.mkstemp(dir=args.json.parent or Path("."), suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=2)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
