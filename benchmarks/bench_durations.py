"""Rollout speed on fixed-duration domains before and after random durations (issue 15).

    python benchmarks/bench_durations.py --old-ref REF [--episodes N] [--repeats K]

Random durations add a branch to the compiled step (``st.has_random``) and to the numpy
engine's effects (``effects.random``); a task without them must not get slower. This runs
the same child program on this checkout and on a ``git archive`` of ``--old-ref`` (the
commit before random durations), alternately ``--repeats`` times, on
``domains/toolbox-horizon.rules`` and ``domains/toolbox.rules``: random-policy episodes
from the start state in the compiled engine on one thread and in the numpy engine, each
timed by the child's CPU time (``time.process_time``, all threads). It prints the CPU
decisions per second of each and the median ratio new / old over the repeats, and checks
that both trees simulate the same number of decisions (the same episodes).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_kernel import ROOT, old_checkout

CHILD = """
import json, time
from pathlib import Path
from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.sim.engine import FastEngine
from relplan.sim.episodes import run_random_episodes
from relplan.sim.kernel import random_episodes
from relplan.sim.streams import stream_keys
out = {{}}
for name in ("toolbox-horizon.rules", "toolbox.rules"):
    task = ground(load_file(Path({domains!r}) / name).domain)
    engine = FastEngine(task)
    random_episodes(engine, stream_keys(1, 16), False)  # load / compile first
    c = time.process_time()
    res = random_episodes(engine, stream_keys(2, {episodes}), False)
    cpu = time.process_time() - c
    n = int(res.decisions.sum())
    out[name + " compiled"] = {{"decisions": n, "per_cpu_s": n / cpu}}
    c = time.process_time()
    eps = run_random_episodes(engine, {numpy_episodes}, seed=2, compiled=False)
    cpu = time.process_time() - c
    n = sum(e.decisions for e in eps)
    out[name + " numpy"] = {{"decisions": n, "per_cpu_s": n / cpu}}
print(json.dumps(out))
"""


def run_child(tree: Path, episodes: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_NUM_THREADS": "1"}
    code = CHILD.format(
        domains=str(ROOT / "domains"), episodes=episodes, numpy_episodes=max(episodes // 50, 64)
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True
    )
    if res.returncode != 0:
        raise RuntimeError(f"the run in {tree} failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old-ref", required=True, help="git ref before random durations")
    ap.add_argument("--episodes", type=int, default=20000, help="compiled episodes per run")
    ap.add_argument("--repeats", type=int, default=3, help="alternating runs per tree")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = old_checkout(args.old_ref, Path(tmp))
        if old is None:
            print(f"cannot check out {args.old_ref}", file=sys.stderr)
            return 1
        runs: dict[str, list[dict]] = {"new": [], "old": []}
        for _ in range(args.repeats):
            runs["new"].append(run_child(ROOT, args.episodes))
            runs["old"].append(run_child(old, args.episodes))
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"load average during the run: {' '.join(load)}; NUMBA_NUM_THREADS=1; CPU time")
    report = {"old_ref": args.old_ref, "load": load, "rows": {}}
    for key in runs["new"][0]:
        new = [r[key]["per_cpu_s"] for r in runs["new"]]
        old_ = [r[key]["per_cpu_s"] for r in runs["old"]]
        same = {r[key]["decisions"] for r in runs["new"] + runs["old"]}
        ratio = statistics.median(n / o for n, o in zip(new, old_, strict=True))
        med_new, med_old = statistics.median(new), statistics.median(old_)
        print(
            f"  {key:<32} new {med_new:>12,.0f}  old {med_old:>12,.0f} decisions/CPU s"
            f"   new/old {ratio:.3f}   same episodes: {len(same) == 1}"
        )
        report["rows"][key] = {"new": new, "old": old_, "ratio": ratio, "same": len(same) == 1}
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
