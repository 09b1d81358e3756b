"""The compiled engine against its baselines, all measured in one run.

    python benchmarks/bench_kernel.py                  # full run (several minutes)
    python benchmarks/bench_kernel.py --quick          # fewer decisions
    python benchmarks/bench_kernel.py --old-ref REF    # the previous kernel from git REF
    python benchmarks/bench_kernel.py --json out.json

On domains/toolbox-horizon.rules (and toolbox.rules for mc), in this one process or its
children, so that the ratios compare like with like on a loaded machine:

1. random-policy decisions per second (wall and CPU of the process, all threads counted)
   of whole episodes from the start state: the compiled engine on one thread and on all
   threads, the previous kernel (the PCG64-reproducing one, from ``--old-ref``, run in a
   child process on a ``git archive`` of that commit: rollouts of the same length from
   the start state), the numpy engine at batch 1,024 and the reference interpreter
   through the batch protocol;
2. mc at N = 100: planning milliseconds per decision over real episodes, with the rollouts
   in the compiled engine (all threads and one), in the previous kernel (child process)
   and in the numpy loop;
3. ``relplan simulate domains/toolbox-horizon.rules --policy random --episodes 20000``
   through the real entry point, wall time start-up included, against the same command of
   the ``--old-ref`` checkout.

Every figure is printed with its ratio to the baselines of the same run. Targets
(issue 13): >= 3,000,000 decisions per wall second for the simulate command, <= 2 ms per
mc decision at N = 100 on toolbox-horizon.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import make_simulator_for
from relplan.sim.batch import ReferenceBatch
from relplan.sim.engine import FastEngine
from relplan.sim.episodes import run_random_episodes
from relplan.sim.kernel import HAVE_NUMBA, random_episodes
from relplan.sim.streams import stream_keys

ROOT = Path(__file__).resolve().parents[1]
DOMAINS = ROOT / "domains"
OLD_REF = "361c578"  # main before the counter-based contract and the bit-word kernel
TARGET_SIMULATE = 3_000_000
TARGET_MC_MS = 2.0


def task_of(name: str):
    return ground(load_file(DOMAINS / name).domain)


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def since(t: tuple[float, float]) -> tuple[float, float]:
    return time.perf_counter() - t[0], time.process_time() - t[1]


def compiled_rate(engine: FastEngine, episodes: int, parallel: bool) -> dict[str, float]:
    random_episodes(engine, stream_keys(1, 16), parallel)  # load / compile first
    t = clock()
    res = random_episodes(engine, stream_keys(2, episodes), parallel)
    wall, cpu = since(t)
    n = int(res.decisions.sum())
    return {"decisions": n, "per_wall_s": n / wall, "per_cpu_s": n / cpu}


def numpy_rate(sim, episodes: int) -> dict[str, float]:
    t = clock()
    res = run_random_episodes(sim, episodes, seed=2, compiled=False)
    wall, cpu = since(t)
    n = sum(e.decisions for e in res)
    return {"decisions": n, "per_wall_s": n / wall, "per_cpu_s": n / cpu}


# -- the previous kernel, in a child process on a checkout of --old-ref -----------------------

_OLD_ROLLOUTS = """
import json, sys, time
import numpy as np
from pathlib import Path
from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.sim.engine import FastEngine
from relplan.sim.kernel import RolloutKernel
task = ground(load_file(Path({path!r})).domain)
engine = FastEngine(task)
kernel = RolloutKernel(engine)
rng = np.random.default_rng(0)
root = engine.reset(1, rng)
kernel.run(root.take(np.zeros(16, dtype=np.int64)), rng, None, None, 0, 0.5)  # compile
done, t0, c0 = 0, time.perf_counter(), time.process_time()
while done < {decisions}:
    batch = root.take(np.zeros({batch}, dtype=np.int64))
    done += kernel.run(batch, rng, None, None, 0, 0.5).simulated
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({{"decisions": done, "per_wall_s": done / wall, "per_cpu_s": done / cpu}}))
"""

_OLD_MC = """
import json, time
from pathlib import Path
from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import make_simulator_for
task = ground(load_file(Path({path!r})).domain)
planner = MCPlanner(task, MCOptions(rollouts={n}), engine="numba")
sim = make_simulator_for(task, "fast")
run_episode(task, planner, 0, 999, simulator=sim, keep_records=False)  # compile
done, seconds, e, c0 = 0, 0.0, 0, time.process_time()
while done < {decisions}:
    res = run_episode(task, planner, 0, e, simulator=sim, keep_records=False)
    done, seconds, e = done + res.steps, seconds + res.seconds, e + 1
cpu = time.process_time() - c0
print(json.dumps({{"ms_per_decision": 1000 * seconds / done, "decisions": done,
                  "cpu_ms_per_decision": 1000 * cpu / done}}))
"""


def old_checkout(ref: str, into: Path) -> Path | None:
    """``git archive`` of ``ref``'s package into ``into`` (None when git cannot)."""
    tar = into / "old.tar"
    try:
        with tar.open("wb") as f:
            subprocess.run(
                ["git", "-C", str(ROOT), "archive", ref, "relplan", "grammar"], stdout=f, check=True
            )
    except (OSError, subprocess.CalledProcessError):
        return None
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    return into


def run_old(code: str, old: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(old)}
    env.pop("NUMBA_CACHE_DIR", None)
    # run from the checkout: ``python -c`` puts the working directory first on the path
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=old, env=env, capture_output=True, text=True
    )
    if out.returncode != 0:
        raise RuntimeError(f"the previous kernel's run failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def mc_ms(task, engine: str, n: int, decisions: int, parallel: bool | None = None) -> dict:
    planner = MCPlanner(task, MCOptions(rollouts=n), engine=engine)
    if planner.rollouts.kernel is not None:
        planner.rollouts.kernel.parallel = parallel
    sim = make_simulator_for(task, "fast")
    run_episode(task, planner, 0, 999, simulator=sim, keep_records=False)  # warm
    done, seconds, e, c0 = 0, 0.0, 0, time.process_time()
    while done < decisions:
        res = run_episode(task, planner, 0, e, simulator=sim, keep_records=False)
        done += res.steps
        seconds += res.seconds
        e += 1
    cpu = time.process_time() - c0
    return {
        "ms_per_decision": 1000 * seconds / done,
        "decisions": done,
        "cpu_ms_per_decision": 1000 * cpu / done,  # whole episodes, every thread
    }


def simulate_command(cwd: Path, env: dict[str, str], episodes: int) -> dict[str, float]:
    """The CLI through its real entry point, wall time start-up included."""
    cmd = [
        sys.executable,
        "-c",
        "from relplan.cli import main; main()",
        "simulate",
        str(DOMAINS / "toolbox-horizon.rules"),
        "--policy",
        "random",
        "--episodes",
        str(episodes),
    ]
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    total = int(out.stdout.strip().splitlines()[-1].rsplit(" ", 1)[-1])
    return {"decisions": total, "wall_s": wall, "per_wall_s": total / wall, "cpu_s": cpu}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer decisions")
    ap.add_argument("--old-ref", default=OLD_REF, help="git ref of the previous kernel")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    if not HAVE_NUMBA:
        print("numba is not installed: nothing to measure")
        return 1
    cpu = "unknown CPU"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                cpu = line.split(":", 1)[1].strip()
    except OSError:
        pass
    print(f"CPU: {cpu}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}")
    q = args.quick
    figures: dict[str, object] = {"cpu": cpu, "load": os.getloadavg()[0]}
    horizon = task_of("toolbox-horizon.rules")
    engine = FastEngine(horizon)
    episodes = 4000 if q else 20000

    with tempfile.TemporaryDirectory() as tmp:
        old = old_checkout(args.old_ref, Path(tmp))
        print(
            f"\n1. random decisions on toolbox-horizon (whole episodes), old kernel {args.old_ref}"
        )
        rates = {
            "compiled, all threads": compiled_rate(engine, episodes, True),
            "compiled, one thread": compiled_rate(engine, episodes, False),
        }
        if old is not None:
            code = _OLD_ROLLOUTS.format(
                path=str(DOMAINS / "toolbox-horizon.rules"),
                decisions=200_000 if q else 1_000_000,
                batch=1024,
            )
            rates["previous kernel (batch 1,024)"] = run_old(code, old)
        rates["numpy engine (batch 1,024)"] = numpy_rate(engine, episodes // 10)
        rates["reference (ReferenceBatch)"] = numpy_rate(ReferenceBatch(horizon), 64 if q else 200)
        base = rates["numpy engine (batch 1,024)"]["per_cpu_s"]
        prev = rates.get("previous kernel (batch 1,024)", {}).get("per_cpu_s")
        print(f"{'engine':34} {'per wall s':>12} {'per CPU s':>12} {'x numpy':>8} {'x prev':>8}")
        for name, r in rates.items():
            x_prev = f"{r['per_cpu_s'] / prev:8.1f}" if prev else ""
            print(
                f"{name:34} {r['per_wall_s']:12,.0f} {r['per_cpu_s']:12,.0f} "
                f"{r['per_cpu_s'] / base:8.1f} {x_prev}"
            )
        figures["random"] = rates

        print("\n2. mc at N = 100, planning ms per decision (real episodes)")
        mc: dict[str, dict[str, float]] = {}
        decisions = 60 if q else 200
        for name in ("toolbox-horizon.rules", "toolbox.rules"):
            task = horizon if name == "toolbox-horizon.rules" else task_of(name)
            row = {
                "compiled, all threads": mc_ms(task, "numba", 100, decisions, None),
                "compiled, one thread": mc_ms(task, "numba", 100, decisions, False),
            }
            if old is not None:
                code = _OLD_MC.format(path=str(DOMAINS / name), n=100, decisions=decisions)
                row["previous kernel"] = run_old(code, old)
            row["numpy loop"] = mc_ms(task, "fast", 100, max(20, decisions // 5))
            numpy_ms = row["numpy loop"]["ms_per_decision"]
            prev_ms = row.get("previous kernel", {}).get("ms_per_decision")
            prev_cpu = row.get("previous kernel", {}).get("cpu_ms_per_decision")
            for label, r in row.items():
                ms = r["ms_per_decision"]
                extra = f"  prev/this {prev_ms / ms:5.1f}x" if prev_ms else ""
                c = r["cpu_ms_per_decision"]
                extra += f"  CPU {c:7.2f} ms"
                if prev_cpu:
                    extra += f" (prev/this {prev_cpu / c:4.1f}x)"
                print(
                    f"  {name:22} {label:22} {ms:8.2f} ms  numpy/this {numpy_ms / ms:6.1f}x{extra}"
                )
            mc[name] = row
        figures["mc_n100"] = mc

        print("\n3. relplan simulate toolbox-horizon --episodes 20000, start-up included")
        env = dict(os.environ)
        sim_new = simulate_command(ROOT, env, 20000)
        sim_new = simulate_command(ROOT, env, 20000)  # the first may compile
        runs = {"this checkout": sim_new}
        if old is not None:
            old_env = {**env, "PYTHONPATH": str(old)}
            simulate_command(old, old_env, 20000)
            runs["previous (" + args.old_ref + ")"] = simulate_command(old, old_env, 20000)
        for label, r in runs.items():
            ratio = r["per_wall_s"] / runs[next(reversed(runs))]["per_wall_s"]
            print(
                f"  {label:22} {r['wall_s']:6.2f} s wall  {r['per_wall_s']:12,.0f} decisions/s"
                f"  x previous {ratio:5.1f}  ({r['cpu_s']:.2f} s CPU)"
            )
        figures["simulate"] = runs
    ok = sim_new["per_wall_s"] >= TARGET_SIMULATE
    ms = mc["toolbox-horizon.rules"]["compiled, all threads"]["ms_per_decision"]
    print(
        f"\ntargets: simulate {sim_new['per_wall_s']:,.0f}/s (>= {TARGET_SIMULATE:,}: "
        f"{'met' if ok else 'not met'}); mc N=100 toolbox-horizon {ms:.2f} ms "
        f"(<= {TARGET_MC_MS}: {'met' if ms <= TARGET_MC_MS else 'not met'}); load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
