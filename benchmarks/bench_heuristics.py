"""Heuristic speed: states per second of goal count, h_max, h_add and h_FF (the delete
relaxation of the all-outcomes determinisation, relplan.plan.relaxation) on toolbox, on the
suite's durative delivery domain (442 facts) and on the toolbox family's 12x12 instance
(4,104 facts), against goal count and (on toolbox) the exact solver's table lookup,
measured in the same run.

    python benchmarks/bench_heuristics.py            # toolbox, delivery, toolbox-family 12x12
    python benchmarks/bench_heuristics.py --quick    # fewer states, no 12x12
    NUMBA_DISABLE_JIT=1 python benchmarks/bench_heuristics.py --quick   # the plain-Python fallback
    python benchmarks/bench_heuristics.py --json out.json

States are those of random episodes (the random policy on the fast engine), evaluated as
one batch through ``relaxed_values`` (numba when importable) and through the registry's
``Heuristic.state_values`` (which adds the value conversion), and one at a time through the
njit per-state functions called from compiled code (what a compiled tree search does).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from relplan.gen.toolbox_family import whole_text
from relplan.ground import ground
from relplan.lang.load import load_file, load_text
from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.relaxation import (
    HAVE_NUMBA,
    KIND_CODES,
    compile_relaxed,
    goal_count_one,
    h_add_one,
    h_ff_one,
    h_max_one,
    njit,
    relaxed_values,
)
from relplan.sim.batch import BatchState, RngBatchDraws
from relplan.sim.engine import FastEngine

DOMAINS = Path(__file__).resolve().parents[1] / "domains"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def random_states(task, n: int, seed: int = 0) -> BatchState:
    """``n`` live states met by random episodes (start states included)."""
    engine = FastEngine(task)
    rng = np.random.default_rng(seed)
    draws = RngBatchDraws(rng)
    kept: list[BatchState] = []
    total = 0
    while total < n:
        bs = engine.reset(256, draws)
        for _ in range(task.options.horizon):
            live = np.flatnonzero(~bs.done)
            if len(live) == 0:
                break
            kept.append(bs.take(live))
            total += len(live)
            app = engine.applicable(bs)
            u = rng.random(app.shape)
            choice = np.argmax(np.where(app, u, -1.0), axis=1)
            engine.step(bs, choice, draws)
    facts = np.concatenate([k.facts for k in kept])[:n]
    timers = np.concatenate([k.timers for k in kept])[:n]
    out = BatchState.empty(len(facts), task.n_facts)
    out.facts[:] = facts
    out.timers[:] = timers
    return out


@njit(cache=True, nogil=True)
def _loop_one(t, facts, timers, kind):  # pragma: no cover - compiled
    total = 0.0
    for b in range(facts.shape[0]):
        if kind == 0:
            h = goal_count_one(t, facts[b], timers[b])
        elif kind == 1:
            h = h_max_one(t, facts[b], timers[b])
        elif kind == 2:
            h = h_add_one(t, facts[b], timers[b])
        else:
            h = h_ff_one(t, facts[b], timers[b])
        if np.isfinite(h):
            total += h
    return total


def rate(fn, n_states: int, min_seconds: float = 0.5) -> float:
    """States per CPU second of ``fn`` (repeated until ``min_seconds`` of CPU time)."""
    fn()  # warm up (compile or load the cache)
    reps, spent = 0, 0.0
    while spent < min_seconds:
        t0 = time.process_time()
        fn()
        spent += time.process_time() - t0
        reps += 1
    return reps * n_states / spent


def bench_task(label: str, task, n: int, exact: bool) -> list[dict]:
    bs = random_states(task, n)
    app = np.ones((len(bs), task.n_decisions), dtype=bool)
    tables = compile_relaxed(task)
    rows: list[dict] = []
    base = rate(lambda: relaxed_values(tables, bs.facts, bs.timers, "goal-count"), len(bs))
    print(
        f"\n{label}: {task.n_facts} facts, {task.n_decisions} decisions, "
        f"{len(task.world_rules)} world-rule instances; {len(bs)} states of random episodes"
    )
    print(f"  {'heuristic':<34} {'states/CPU-s':>14} {'x goal count':>13}")

    def report(name: str, r: float) -> None:
        rows.append(
            {"domain": label, "what": name, "states_per_cpu_s": r, "x_goal_count": r / base}
        )
        print(f"  {name:<34} {r:>14,.0f} {r / base:>13.3f}")

    report("goal-count (batch)", base)
    for kind in ("hmax", "hadd", "hff"):
        report(
            f"{kind} (batch)",
            rate(lambda k=kind: relaxed_values(tables, bs.facts, bs.timers, k), len(bs)),
        )
    for kind, code in KIND_CODES.items():
        report(
            f"{kind} (per state, compiled loop)",
            rate(lambda c=code: _loop_one(tables, bs.facts, bs.timers, c), len(bs)),
        )
    for kind in ("hmax", "hff"):
        h = make_heuristic(kind, HeuristicRequest(task=task))
        report(
            f"{kind} state_values (with the value)",
            rate(lambda h=h: h.state_values(bs, app), len(bs)),
        )
    if exact:
        h = make_heuristic("exact", HeuristicRequest(task=task))
        report("exact (solver table lookup)", rate(lambda: h.state_values(bs, app), len(bs)))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    n = 500 if args.quick else 2000
    compiled = HAVE_NUMBA and os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
    print(f"CPU: {cpu_name()}; numba: {'yes' if compiled else 'no (plain Python)'}")
    toolbox = ground(load_file(DOMAINS / "toolbox.rules").domain)
    rows = bench_task("toolbox", toolbox, n, exact=True)
    delivery = DOMAINS / "delivery.rules"
    if delivery.exists():
        rows += bench_task("delivery", ground(load_file(delivery).domain), n, exact=False)
    if not args.quick:
        task = ground(load_text(whole_text(12, 12), "toolbox-12x12.rules").domain)
        rows += bench_task("toolbox-family 12x12", task, n // 4, exact=False)
    if args.json:
        args.json.write_text(
            json.dumps({"cpu": cpu_name(), "numba": compiled, "rows": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
