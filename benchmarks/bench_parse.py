"""Parse-and-check throughput over generated rules files of 10 to 10,000 rules.

    python benchmarks/bench_parse.py [--repeat 3] [--sizes 10 100 1000 10000]

Each file is a valid domain: N/2 decision rules that start an activity and N/2 world
rules that end one, over N/10 + 1 predicates. The time is the best of ``--repeat`` runs
of `load_text` (Lark LALR parse, AST, merge, full check). Growth per 10x more rules must
stay at or below 12x (linear with some slack); the script exits 1 when it does not.
Times are CPU seconds of this process (best of several runs), since the machine is
shared and wall-clock times mostly measure the neighbours.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time

from relplan.lang import load_text
from relplan.lang.parse import parser

MAX_GROWTH = 12.0


def generate(n_rules: int) -> str:
    n_acts = max(1, n_rules // 20)
    n_preds = max(1, n_rules // 10)
    lines = [f"# generated: {n_rules} rules", "domain bench", "", "types { agent, item }", ""]
    lines += ["objects {", "  A1, A2, A3 : agent", "  I1, I2, I3, I4 : item", "}", ""]
    lines.append("predicates {")
    lines += [f"  (p{i} agent item)" for i in range(n_preds)]
    lines += ["  (busy thing)", "}", "", "activities {"]
    lines += [f"  (act{i} agent item)" for i in range(n_acts)]
    lines += ["}", ""]
    for r in range(n_rules):
        a = r % n_acts
        p, q = r % n_preds, (r * 7 + 3) % n_preds
        if r % 2 == 0:
            lines += [
                f"DecisionRule start{r} {{",
                "  X: agent, Y: item",
                f"  {{ (p{p} X Y) (p{q} X Y)! (busy X)! (act{a} X Y)! }}",
                f"  {{ (act{a} X Y)={1 + r % 3}.0 (busy X) (p{p} X Y)! }}",
                "}",
                "",
            ]
        else:
            lines += [
                f"Rule end{r} {{",
                "  X: agent, Y: item",
                f"  {{ (Terminate act{a} X Y) }}",
                f"  {{ (Terminate act{a} X Y)! (act{a} X Y)! (busy X)! (p{q} X Y) }}",
                f"  {{ (Terminate act{a} X Y)! (act{a} X Y)! (busy X)! (p{p} X Y) }}   # slipped",
                "  p=[.9 .1]",
                "}",
                "",
            ]
    lines += ["start { (p0 A1 I1) }", "", "goal { (p0 A2 I2) }", ""]
    return "\n".join(lines)


def measure(text: str, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        gc.collect()  # start each run from a clean heap, so runs are comparable
        # CPU time of this process: the machine is shared, and wall-clock time would
        # mostly measure the neighbours.
        t0 = time.process_time()
        result = load_text(text, "bench.rules")
        best = min(best, time.process_time() - t0)
        if not result.ok:
            raise SystemExit("generated file is invalid:\n" + str(result.errors[:3]))
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    args = ap.parse_args()
    t0 = time.perf_counter()
    parser()  # build the LALR tables once, outside the measurements
    print(f"parser construction: {time.perf_counter() - t0:.3f} s (once per process)")
    print(f"{'rules':>7} {'lines':>8} {'KiB':>8} {'CPU s':>9} {'rules/s':>9} {'x per 10x':>10}")
    ok = True
    previous: tuple[int, float] | None = None
    for n in args.sizes:
        text = generate(n)
        # Small files are measured more often: their times are short and noisy.
        secs = measure(text, max(args.repeat, min(100, 2000 // n)))
        growth = ""
        if previous is not None:
            factor = n / previous[0]
            # Growth normalised to a 10x step in size.
            g = (secs / previous[1]) ** (1 / max(1e-9, math.log10(factor)))
            growth = f"{g:.2f}"
            # Below ~100 rules fixed costs dominate and the ratio says little.
            if previous[0] >= 100 and g > MAX_GROWTH:
                ok = False
        print(
            f"{n:>7} {text.count(chr(10)):>8} {len(text) / 1024:>8.0f} {secs:>9.4f} "
            f"{n / secs:>9.0f} {growth:>10}"
        )
        previous = (n, secs)
    print(f"growth per 10x: {'ok' if ok else 'TOO FAST-GROWING'} (limit {MAX_GROWTH:g}x)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
