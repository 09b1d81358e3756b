"""When a batch of rollouts is worth a parallel region: serial against all threads, measured.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_threads.py           # full run (~2 min)
    NUMBA_NUM_THREADS=2 python benchmarks/bench_threads.py --quick
    NUMBA_NUM_THREADS=2 python benchmarks/bench_threads.py --load-only   # part 3 (~2 min)
    python benchmarks/bench_threads.py --json out.json

Two parts, both in this one run so that the ratios compare like with like on a loaded
machine:

1. **The decision rule's input**: :class:`relplan.sim.kernel.RolloutKernel` on
   domains/toolbox-horizon.rules, batches of 1 .. 1,024 rows from the start state played
   to the end (and to depth 5), each size run serially and in the parallel region
   (``parallel=False`` / ``True``), alternating, repeated. Per call: the decisions
   simulated, wall and CPU milliseconds (CPU of the process: every thread, spinning
   included), and the ratios parallel / serial. The crossover, where the parallel region
   starts to pay in wall time without costing more CPU than it saves, is what
   :data:`relplan.sim.kernel.PARALLEL_MIN_WORK` is set from.
2. **The command**: ``relplan run domains/toolbox-horizon.rules --planner mc --rollouts
   N --episodes E`` through the real entry point in child processes with
   ``NUMBA_NUM_THREADS=1`` and ``=2`` (N = 10 and 100), wall and CPU (the child's
   rusage) per decision with start-up, the planner's own wall time per decision (the
   command's ``seconds_per_decision``), and the ratio 2 threads / 1 thread. The
   acceptance line (issue 13): 2 threads never slower than 1.
3. **Under load** (``--load``, or alone with ``--load-only``): mc at N = 100 on
   toolbox-horizon in this process, the kernel forced serial, forced parallel and left to
   choose (:class:`relplan.sim.kernel.RegionChoice`), interleaved, first as the machine is,
   then with one core kept busy by a spin loop this benchmark starts (and stops): wall and
   CPU ms per decision and the ratios to serial in the same condition. The target: the
   choice never more than ~10 % slower than serial under load, and faster than serial
   when the machine is quiet.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.sim.engine import FastEngine
from relplan.sim.kernel import PARALLEL_MIN_WORK, RolloutKernel, get_num_threads
from relplan.sim.streams import stream_keys

DOMAINS = Path(__file__).resolve().parents[1] / "domains"
SIZES = (1, 2, 4, 8, 16, 32, 64, 128, 256, 1024)


def cpu_name() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
        return re.search(r"model name\s*:\s*(.*)", text).group(1)  # type: ignore[union-attr]
    except (OSError, AttributeError):
        return platform.processor() or "unknown"


def kernel_sizes(reps: int, depth: int | None) -> list[dict[str, float]]:
    engine = FastEngine(ground(load_file(DOMAINS / "toolbox-horizon.rules").domain))
    kernels = {p: RolloutKernel(engine, parallel=p) for p in (False, True)}
    root = engine.reset(1, np.random.default_rng(0))
    for k in kernels.values():  # load / compile both
        k.run(root.take(np.zeros(16, dtype=np.int64)), stream_keys(1, 16), None, depth, 0)
    rows_out = []
    for n in SIZES:
        wall = {False: 0.0, True: 0.0}
        cpu = {False: 0.0, True: 0.0}
        simulated = 0
        for r in range(reps):
            keys = stream_keys(r + 7, n)
            for p in (False, True) if r % 2 == 0 else (True, False):
                batch = root.take(np.zeros(n, dtype=np.int64))
                w0, c0 = time.perf_counter(), time.process_time()
                res = kernels[p].run(batch, keys, None, depth, 0)
                wall[p] += time.perf_counter() - w0
                cpu[p] += time.process_time() - c0
                if p:
                    simulated += res.simulated
        row = {
            "rows": n,
            "decisions_per_call": simulated / reps,
            "serial_wall_ms": 1000 * wall[False] / reps,
            "parallel_wall_ms": 1000 * wall[True] / reps,
            "serial_cpu_ms": 1000 * cpu[False] / reps,
            "parallel_cpu_ms": 1000 * cpu[True] / reps,
        }
        row["wall_ratio"] = row["parallel_wall_ms"] / max(row["serial_wall_ms"], 1e-9)
        row["cpu_ratio"] = row["parallel_cpu_ms"] / max(row["serial_cpu_ms"], 1e-9)
        rows_out.append(row)
        print(
            f"  {n:5d} rows {row['decisions_per_call']:9.0f} decisions/call  "
            f"serial {row['serial_wall_ms']:8.3f} ms wall {row['serial_cpu_ms']:8.3f} ms cpu  "
            f"parallel {row['parallel_wall_ms']:8.3f} / {row['parallel_cpu_ms']:8.3f}  "
            f"ratio wall {row['wall_ratio']:.2f} cpu {row['cpu_ratio']:.2f}",
            flush=True,
        )
    return rows_out


def run_command(threads: int, n: int, episodes: int) -> dict[str, float]:
    """``relplan run ... --planner mc`` in a child with ``threads`` numba threads."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    cmd = [
        sys.executable,
        "-c",
        "from relplan.cli import main; main()",
        "run",
        str(DOMAINS / "toolbox-horizon.rules"),
        "--planner",
        "mc",
        "--rollouts",
        str(n),
        "--episodes",
        str(episodes),
        "--format",
        "json",
    ]
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    summary = json.loads(out.stdout)
    decisions = sum(e["steps"] for e in summary["episodes"])
    return {
        "threads": threads,
        "rollouts": n,
        "decisions": decisions,
        "wall_ms_per_decision": 1000 * wall / decisions,
        "cpu_ms_per_decision": 1000 * cpu / decisions,
        # the planner's own wall time per decision (the command's report, warm code)
        "planning_ms_per_decision": 1000 * summary["seconds_per_decision"],
    }


def mc_modes(episodes: int, rounds: int) -> dict[str, dict[str, float]]:
    """mc N=100 on toolbox-horizon, kernel serial / parallel / choosing, interleaved by
    round; wall and CPU ms per decision of each (the planner's own time)."""
    from relplan.plan.episode import run_episode
    from relplan.plan.mc import MCOptions, MCPlanner

    task = ground(load_file(DOMAINS / "toolbox-horizon.rules").domain)
    modes = {"serial": False, "parallel": True, "choice": None}
    planners = {}
    for name, parallel in modes.items():
        planner = MCPlanner(task, MCOptions(rollouts=100))
        assert planner.rollouts.kernel is not None, "needs numba"
        planner.rollouts.kernel.parallel = parallel
        run_episode(task, planner, 99, 0, keep_records=False)  # load the kernel, time both ways
        planners[name] = planner
    sums = {m: [0.0, 0.0, 0] for m in modes}
    for r in range(rounds):
        for name in modes if r % 2 == 0 else reversed(list(modes)):
            w0, c0 = time.perf_counter(), time.process_time()
            for e in range(episodes):
                res = run_episode(task, planners[name], 7, r * episodes + e, keep_records=False)
                sums[name][2] += res.steps
            sums[name][0] += time.perf_counter() - w0
            sums[name][1] += time.process_time() - c0
    out = {}
    for name, (wall, cpu, decisions) in sums.items():
        out[name] = {
            "wall_ms": 1000 * wall / decisions,
            "cpu_ms": 1000 * cpu / decisions,
            "decisions": decisions,
        }
    choice = planners["choice"].rollouts.kernel.choices
    out["choice"]["parallel_now"] = float(all(c.best == 1 for c in choice.values()))
    out["choice"]["switches"] = float(sum(c.switches for c in choice.values()))
    return out


def under_load(episodes: int, rounds: int) -> dict[str, object]:
    """:func:`mc_modes` as the machine is, then with one core kept busy."""
    out: dict[str, object] = {}
    for condition in ("as is", "one core busy"):
        spin = None
        if condition == "one core busy":
            # at the same niceness as this process: a job of the same standing on that core
            nice = os.nice(0)
            spin = subprocess.Popen(
                [sys.executable, "-c", f"import os; os.nice({nice}); exec('while True: pass')"]
            )
            time.sleep(0.5)
        try:
            load = os.getloadavg()[0]
            res = mc_modes(episodes, rounds)
        finally:
            if spin is not None:
                spin.kill()
                spin.wait()
        ser = res["serial"]
        print(f"mc N=100 on toolbox-horizon, {condition} (load average {load:.2f}):")
        for name, r in res.items():
            extra = ""
            if name == "choice":
                way = "parallel" if r["parallel_now"] else "serial"
                extra = f"; ends {way}, {r['switches']:.0f} switches"
            print(
                f"  {name:8s} {r['wall_ms']:6.2f} ms wall {r['cpu_ms']:6.2f} ms cpu per decision"
                f"  / serial: wall {r['wall_ms'] / ser['wall_ms']:.2f}"
                f" cpu {r['cpu_ms'] / ser['cpu_ms']:.2f}{extra}",
                flush=True,
            )
        out[condition] = {"load": load, **res}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and episodes")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--load", action="store_true", help="also part 3: mc under load")
    ap.add_argument("--load-only", action="store_true", help="part 3 alone")
    args = ap.parse_args()
    reps = 6 if args.quick else 20
    episodes = 3 if args.quick else 10
    print(
        f"CPU: {cpu_name()}, {os.cpu_count()} cores, load average "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}; numba threads {get_num_threads()}; "
        f"PARALLEL_MIN_WORK = {PARALLEL_MIN_WORK}"
    )
    out: dict[str, object] = {"cpu": cpu_name(), "load_before": os.getloadavg()}
    if args.load or args.load_only:
        out["under_load"] = under_load(2 if args.quick else 5, 2 if args.quick else 4)
    if args.load_only:
        if args.json:
            args.json.write_text(json.dumps(out, indent=2))
        return 0
    for depth in (None, 5):
        print(f"rollout kernel, toolbox-horizon, depth {depth or 'to the end'}:")
        out[f"kernel_depth_{depth}"] = kernel_sizes(reps, depth)
    print("relplan run --planner mc on toolbox-horizon, per decision (start-up included):")
    runs = []
    for n in (10, 100):
        pair = {}
        for threads in (1, 2, 1, 2):
            r = run_command(threads, n, episodes)
            prev = pair.get(threads)
            if prev is not None:  # two runs each, interleaved: keep the sums
                for k in (
                    "decisions",
                    "wall_ms_per_decision",
                    "cpu_ms_per_decision",
                    "planning_ms_per_decision",
                ):
                    r[k] = (r[k] + prev[k]) / 2 if k != "decisions" else r[k] + prev[k]
            pair[threads] = r
        for t in (1, 2):
            r = pair[t]
            print(
                f"  N={n:3d} threads={t}: {r['wall_ms_per_decision']:7.2f} ms wall, "
                f"{r['cpu_ms_per_decision']:7.2f} ms cpu per decision, start-up included; "
                f"planning {r['planning_ms_per_decision']:6.2f} ms wall per decision "
                f"({r['decisions']} decisions)"
            )
        print(
            f"  N={n:3d} 2 threads / 1 thread: wall "
            f"{pair[2]['wall_ms_per_decision'] / pair[1]['wall_ms_per_decision']:.2f}, cpu "
            f"{pair[2]['cpu_ms_per_decision'] / pair[1]['cpu_ms_per_decision']:.2f}"
        )
        runs += [pair[1], pair[2]]
    out["command"] = runs
    out["load_after"] = os.getloadavg()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
