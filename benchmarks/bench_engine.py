"""Random-rollout throughput of the compiled and the numpy engine against the reference interpreter.

    python benchmarks/bench_engine.py            # full run (about a minute)
    python benchmarks/bench_engine.py --quick    # fewer repetitions
    python benchmarks/bench_engine.py --json out.json

Decision steps per second on domains/toolbox-horizon.rules (episodes run to the goal or
the 100-decision horizon): the compiled engine (:func:`relplan.sim.kernel.random_episodes`:
the per-state step of :mod:`relplan.sim.step` on bit-word states, one counter-based stream
per episode, serial and on all threads; what ``relplan simulate`` runs when numba is
installed), the numpy fast engine at batch 1, 64 and 1024 and the reference interpreter,
both through the batch protocol (ReferenceBatch, as a planner would drive it) and as a
bare loop over reference.step, all in one run, so that the ratios compare like with like on
a noisy shared machine. A decision step is one row taking one
decision; the time includes the random policy (applicable(), a uniform choice) and
step(). Throughput is reported per wall second and per CPU second of this process (the
latter is steadier when other processes compete for the cores). BLAS is pinned to one
thread before numpy loads: the targets are for one core (the default engine does not
call BLAS; the dense variant does).

Also measured: the applicability kernels the engine could use (sparse int8 CSR product,
dense float32 BLAS product, uint64 bitsets), the dense-product engine variant, and the
peak memory of each configuration (tracemalloc, a separate short pass).

Targets (issue 3): >= 1,000,000 steps/s at batch 1024, and >= 50x the reference. The
ratio is reported against both reference figures: the batch protocol carries per-row
conversions that the bare loop does not.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: "on one core"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from relplan.ground import GroundTask, ground  # noqa: E402
from relplan.lang.load import load_file  # noqa: E402
from relplan.sim import reference as R  # noqa: E402
from relplan.sim.batch import ReferenceBatch, Simulator  # noqa: E402
from relplan.sim.engine import ConjunctionMatrix, FastEngine  # noqa: E402
from relplan.sim.episodes import random_decisions  # noqa: E402
from relplan.sim.kernel import HAVE_NUMBA, random_episodes  # noqa: E402
from relplan.sim.streams import stream_keys  # noqa: E402

DOMAINS = Path(__file__).resolve().parents[1] / "domains"
TARGET_STEPS = 1_000_000
TARGET_RATIO = 50.0


def rates(steps: int, wall: float, cpu: float) -> dict[str, float]:
    """Decisions per wall second and per CPU second of a timed run."""
    return {
        "steps": steps,
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / max(cpu, 1e-9),
    }


def rollouts(sim: Simulator, batch: int, min_steps: int, seed: int = 0) -> dict[str, float]:
    """Whole random episodes in batches of ``batch`` until ``min_steps`` decision steps."""
    rng = np.random.default_rng(seed)
    steps = 0
    wall, cpu = time.perf_counter(), time.process_time()
    while steps < min_steps:
        bs = sim.reset(batch, rng)
        while not bs.done.all():
            live = int((~bs.done).sum())
            sim.step(bs, random_decisions(sim.applicable(bs), rng), rng)
            steps += live
    return rates(steps, time.perf_counter() - wall, time.process_time() - cpu)


def compiled(engine: FastEngine, min_steps: int, parallel: bool) -> dict[str, float]:
    """The compiled engine's random episodes (loaded or compiled first, not timed)."""
    random_episodes(engine, stream_keys(1, 16), parallel)
    steps, base = 0, 2
    wall, cpu = time.perf_counter(), time.process_time()
    while steps < min_steps:
        steps += int(random_episodes(engine, stream_keys(base, 4096), parallel).decisions.sum())
        base += 1
    return rates(steps, time.perf_counter() - wall, time.process_time() - cpu)


def direct_reference(task: GroundTask, min_steps: int, seed: int = 0) -> dict[str, float]:
    """The reference interpreter without the batch protocol: a loop over reference.step on
    State objects, the random policy drawn from the same generator."""
    rng = np.random.default_rng(seed)
    draws = R.RngDraws(rng)
    steps = 0
    wall, cpu = time.perf_counter(), time.process_time()
    while steps < min_steps:
        state = R.reset(task, draws)
        done = False
        while not done:
            app = R.applicable(task, state)
            result = R.step(task, state, app[int(rng.random() * len(app))], draws)
            state, done = result.state, result.done
            steps += 1
    return rates(steps, time.perf_counter() - wall, time.process_time() - cpu)


def peak_memory(sim: Simulator, batch: int) -> float:
    """Peak traced allocation (MiB) of one batch of episodes."""
    rng = np.random.default_rng(1)
    tracemalloc.start()
    bs = sim.reset(batch, rng)
    for _ in range(20):
        if bs.done.all():
            break
        sim.step(bs, random_decisions(sim.applicable(bs), rng), rng)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def timeit(f: Callable[[], object], reps: int) -> float:
    f()
    t = time.process_time()
    for _ in range(reps):
        f()
    return (time.process_time() - t) / reps


def kernels(task: GroundTask, batch: int, reps: int) -> dict[str, float]:
    """CPU microseconds to evaluate every decision's precondition for ``batch`` rows."""
    eng = FastEngine(task)
    rng = np.random.default_rng(2)
    bs = eng.reset(batch, rng)
    for _ in range(8):
        eng.step(bs, random_decisions(eng.applicable(bs), rng), rng)
    facts = bs.facts
    conj = [(d.pre_pos, d.pre_neg) for d in task.decisions]
    sparse = ConjunctionMatrix(task.n_facts, conj)
    dense = ConjunctionMatrix(task.n_facts, conj, dense=True)

    words = (task.n_facts + 63) // 64

    def pack(x: np.ndarray) -> np.ndarray:
        b = np.packbits(x, axis=1, bitorder="little")
        out = np.zeros((x.shape[0], words * 8), dtype=np.uint8)
        out[:, : b.shape[1]] = b
        return out.view(np.uint64)

    pos = np.zeros((len(conj), task.n_facts), dtype=bool)
    neg = np.zeros_like(pos)
    for i, (p, n) in enumerate(conj):
        pos[i, list(p)] = True
        neg[i, list(n)] = True
    pos_bits, neg_bits = pack(pos), pack(neg)

    def bitsets() -> np.ndarray:
        f = pack(facts)[:, None, :]
        return (((f & pos_bits) == pos_bits) & ((f & neg_bits) == 0)).all(2)

    assert np.array_equal(sparse(facts), dense(facts))
    assert np.array_equal(sparse(facts), bitsets())
    return {
        "sparse int8 CSR (chosen)": timeit(lambda: sparse(facts), reps) * 1e6,
        "dense float32 BLAS": timeit(lambda: dense(facts), reps) * 1e6,
        "uint64 bitsets": timeit(bitsets, max(reps // 10, 3)) * 1e6,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps per configuration")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    scale = 0.25 if args.quick else 1.0

    task = ground(load_file(DOMAINS / "toolbox-horizon.rules").domain)
    print(
        f"toolbox-horizon: {task.n_facts} facts, {task.n_decisions} decisions, "
        f"{len(task.world_rules)} world-rule instances; BLAS threads "
        f"{os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    configs: list[tuple[str, Simulator, int, int]] = [
        ("reference", ReferenceBatch(task), 64, int(20_000 * scale)),
        ("fast", FastEngine(task), 1, int(20_000 * scale)),
        ("fast", FastEngine(task), 64, int(300_000 * scale)),
        ("fast", FastEngine(task), 1024, int(3_000_000 * scale)),
        ("fast, dense BLAS", FastEngine(task, dense=True), 1024, int(1_000_000 * scale)),
    ]
    rows = []
    for name, sim, batch, steps in configs:
        r = rollouts(sim, batch, steps)
        r |= {"engine": name, "batch": batch, "peak_mib": peak_memory(sim, batch)}
        rows.append(r)
    direct = direct_reference(task, int(40_000 * scale))
    tracemalloc.start()
    direct_reference(task, 500)
    bare_peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    direct |= {"engine": "reference, bare", "batch": 1, "peak_mib": bare_peak}
    rows.insert(1, direct)
    if HAVE_NUMBA:
        engine = FastEngine(task)
        for parallel in (False, True):
            r = compiled(engine, int(8_000_000 * scale), parallel)
            name = "compiled, all thr" if parallel else "compiled, 1 thr"
            rows.append(r | {"engine": name, "batch": 4096, "peak_mib": float("nan")})
    ref = rows[0]
    print()
    print(
        f"{'engine':<18}{'batch':>6}{'steps':>11}{'steps/s':>13}{'steps/CPU-s':>13}"
        f"{'x ref':>9}{'x ref CPU':>11}{'peak MiB':>10}"
    )
    for r in rows:
        r["ratio"] = r["steps_per_s"] / ref["steps_per_s"]
        r["ratio_cpu"] = r["steps_per_cpu_s"] / ref["steps_per_cpu_s"]
        print(
            f"{r['engine']:<18}{r['batch']:>6}{r['steps']:>11,}{r['steps_per_s']:>13,.0f}"
            f"{r['steps_per_cpu_s']:>13,.0f}{r['ratio']:>9.1f}{r['ratio_cpu']:>11.1f}"
            f"{r['peak_mib']:>10.1f}"
        )

    k = kernels(task, 1024, int(400 * scale) or 1)
    print("\napplicability of all 40 decisions for 1024 rows (CPU us per call):")
    for name, us in k.items():
        print(f"  {name:<26}{us:>9.0f}")

    best = next(r for r in rows if r["engine"] == "fast" and r["batch"] == 1024)
    ok_steps = best["steps_per_cpu_s"] >= TARGET_STEPS
    ok_ratio = best["ratio_cpu"] >= TARGET_RATIO
    print(
        f"\ntarget >= {TARGET_STEPS:,} steps/s at batch 1024: "
        f"{best['steps_per_s']:,.0f} per wall s, {best['steps_per_cpu_s']:,.0f} per CPU s "
        f"-> {'met' if ok_steps else 'NOT met'} (per CPU s)"
    )
    print(
        f"target >= {TARGET_RATIO:.0f}x reference: {best['ratio']:.0f}x wall, "
        f"{best['ratio_cpu']:.0f}x CPU -> {'met' if ok_ratio else 'NOT met'} "
        "(against ReferenceBatch, the protocol the engine replaces)"
    )
    d_ratio = best["steps_per_cpu_s"] / direct["steps_per_cpu_s"]
    print(
        f"against the bare reference loop (no batch protocol): {d_ratio:.0f}x CPU "
        f"-> {'met' if d_ratio >= TARGET_RATIO else 'NOT met'}"
    )
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps({"rollouts": rows, "kernels_us": k}, indent=2))
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
