"""Mutation testing of the core modules with mutmut (pip install -e '.[mutation]'): does each test
directory catch small bugs planted in the code it guards?

    python benchmarks/mutation.py                 # every target, one after the other
    python benchmarks/mutation.py ridge outcomes  # some targets
    python benchmarks/mutation.py --list          # the targets

Each target mutates one module (or some functions of it) and runs only its own test
directory against each mutant, so a target takes minutes, not hours. The run happens in
a temporary copy of this checkout (tracked and untracked files, ignored ones aside) with
a `[tool.mutmut]` section for the target appended to the copy's pyproject.toml; the
checkout itself is never touched. Prints, per target, the mutants killed / survived /
timed out / without a test, the kill rate, and the diff of every survivor
(`--timeout S` stops a target after S seconds and reports the mutants checked so far)
(`--results DIR` also writes them as DIR/TARGET.json). docs/testing.md lists the
survivors of the last full run and what became of each.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Target:
    name: str
    module: str  # the file mutated
    tests: tuple[str, ...]  # the tests run against each mutant
    functions: tuple[str, ...] = ()  # mutmut name globs; empty: every function of the module


def _in(module: str, *functions: str) -> tuple[str, ...]:
    """mutmut's name globs for some functions (``Class.method`` for a method)."""
    out = []
    for f in functions:
        cls, _, name = f.rpartition(".")
        mangled = f"x\u01c1{cls}\u01c1{name}" if cls else f"x_{name}"
        out.append(f"{module}.{mangled}__mutmut_*")
    return tuple(out)


TARGETS = {
    t.name: t
    for t in (
        Target(
            "grounder",
            "relplan/ground/grounder.py",
            ("tests/ground",),
            _in(
                "relplan.ground.grounder",
                "Grounder.prepare",
                "Grounder.substitutions",
                "Grounder.static_ok",
                "Grounder._effect",
                "Grounder.goal",
                "Grounder.conditions",
                "Grounder.ground",
            ),
        ),
        Target(
            "outcomes",
            "relplan/sim/outcomes.py",
            ("tests/sim/test_outcomes.py",),
            _in(
                "relplan.sim.outcomes",
                "outcome_probabilities",
                "_apply",
                "OutcomeModel._chain",
                "OutcomeModel.after_decision",
                "OutcomeModel._wait",
                "OutcomeModel.transitions",
            ),
        ),
        Target(
            "mc-backup",
            "relplan/plan/mc.py",
            ("tests/plan/test_mc.py", "tests/plan/test_backups.py"),
            _in("relplan.plan.mc", "decision_from_returns"),
        ),
        Target(
            "uct-backup",
            "relplan/plan/uct.py",
            # test_planners_durations: uct's timer grid for continuous durations
            (
                "tests/plan/test_uct.py",
                "tests/plan/test_backups.py",
                "tests/plan/test_planners_durations.py",
            ),
            _in("relplan.plan.uct", "UCTPlanner._wave"),
        ),
        Target(
            "ridge",
            "relplan/learn/ridge.py",
            ("tests/learn/test_ridge.py", "tests/learn/test_ridge_edges.py"),
            _in(
                "relplan.learn.ridge",
                "RidgePath.__init__",
                "RidgePath.coef",
                "RidgePath._coef_used",
                "_shift",
                "sample_variance",
                "chi",
            ),
        ),
    )
}

# mutmut's words for a mutant's fate; killed and timeout count as caught
CAUGHT = ("killed", "timeout")
COUNTED = ("killed", "timeout", "survived", "no tests", "suspicious", "segfault")


def files_of_checkout() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def copy_checkout(dst: Path) -> None:
    for rel in files_of_checkout():
        target = dst / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def mutmut_section(t: Target) -> str:
    def arr(items) -> str:
        return "[" + ", ".join(json.dumps(x) for x in items) + "]"

    return (
        "\n[tool.mutmut]\n"
        'source_paths = ["relplan/"]\n'
        'also_copy = ["domains", "experiments", "grammar", "docs", "benchmarks"]\n'
        f"only_mutate = {arr([t.module])}\n"
        f"pytest_add_cli_args_test_selection = {arr(t.tests)}\n"
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-x", "-q"]\n'
    )


def parse_results(text: str) -> dict[str, str]:
    """`mutmut results --all true` lines: `    relplan.x.y__mutmut_3: survived`."""
    fates = {}
    for line in text.splitlines():
        name, sep, fate = line.strip().rpartition(": ")
        if sep and "__mutmut_" in name:
            fates[name] = fate.strip()
    return fates


def run_target(
    t: Target, max_children: int, results: Path | None, timeout: float | None = None
) -> dict:
    work = Path(tempfile.mkdtemp(prefix=f"relplan-mutation-{t.name}-"))
    try:
        copy_checkout(work)
        with open(work / "pyproject.toml", "a", encoding="utf-8") as f:
            f.write(mutmut_section(t))
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        start = time.perf_counter()
        # its own process group, so that a timeout stops mutmut's forked workers too
        proc = subprocess.Popen(
            ["mutmut", "run", "--max-children", str(max_children), *t.functions],
            cwd=work,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        partial = False
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGTERM)
            stdout, stderr = proc.communicate()
            partial = True
        seconds = time.perf_counter() - start
        listed = subprocess.run(
            ["mutmut", "results", "--all", "true"],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
        )
        fates = parse_results(listed.stdout)
        if t.functions:
            from fnmatch import fnmatchcase

            fates = {n: f for n, f in fates.items() if any(fnmatchcase(n, g) for g in t.functions)}
        if (proc.returncode != 0 and not partial) or not fates:
            sys.stderr.write(stdout[-4000:] + stderr[-4000:])
            raise SystemExit(f"mutmut failed on target {t.name} (exit {proc.returncode})")
        survivors = {}
        for name, fate in sorted(fates.items()):
            if fate not in CAUGHT and fate in COUNTED:
                shown = subprocess.run(
                    ["mutmut", "show", name], cwd=work, env=env, capture_output=True, text=True
                )
                survivors[name] = {"fate": fate, "diff": shown.stdout}
        counts = {k: sum(f == k for f in fates.values()) for k in sorted(set(fates.values()))}
        counted = sum(counts.get(k, 0) for k in COUNTED)
        caught = sum(counts.get(k, 0) for k in CAUGHT)
        report = {
            "target": t.name,
            "module": t.module,
            "tests": list(t.tests),
            "functions": list(t.functions),
            "counts": counts,
            "kill_rate": caught / counted if counted else float("nan"),
            "seconds": round(seconds, 1),
            "partial": partial,  # stopped by --timeout: "not checked" mutants remain
            "survivors": survivors,
        }
        if results is not None:
            results.mkdir(parents=True, exist_ok=True)
            tmp = results / f".{t.name}.json.tmp"
            tmp.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
            tmp.replace(results / f"{t.name}.json")
        return report
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("targets", nargs="*", help=f"some of: {', '.join(TARGETS)} (default: all)")
    ap.add_argument("--list", action="store_true", help="list the targets and stop")
    ap.add_argument("--max-children", type=int, default=2, help="mutants tested in parallel")
    ap.add_argument("--results", type=Path, help="write TARGET.json files into this folder")
    ap.add_argument(
        "--timeout",
        type=float,
        help="stop a target's run after this many seconds and report what was checked",
    )
    args = ap.parse_args()
    if args.list:
        for t in TARGETS.values():
            scope = ", ".join(t.functions) or "every function"
            print(f"{t.name}: {t.module} ({scope}) against {' '.join(t.tests)}")
        return
    unknown = [n for n in args.targets if n not in TARGETS]
    if unknown:
        raise SystemExit(f"unknown target(s) {', '.join(unknown)}; known: {', '.join(TARGETS)}")
    if shutil.which("mutmut") is None:
        raise SystemExit("mutmut is not installed: pip install mutmut")
    total_caught = total_counted = 0
    for name in args.targets or list(TARGETS):
        r = run_target(TARGETS[name], args.max_children, args.results, args.timeout)
        counted = sum(r["counts"].get(k, 0) for k in COUNTED)
        caught = sum(r["counts"].get(k, 0) for k in CAUGHT)
        total_caught, total_counted = total_caught + caught, total_counted + counted
        print(
            f"{name}: {caught}/{counted} mutants caught ({100 * r['kill_rate']:.1f} %), "
            f"{r['seconds']:.0f} s{' (stopped by --timeout)' if r['partial'] else ''}; "
            f"{r['counts']}"
        )
        for mutant, s in r["survivors"].items():
            print(f"  {s['fate']}: {mutant}")
            print("    " + s["diff"].strip().replace("\n", "\n    "))
        sys.stdout.flush()
    if total_counted:
        rate = 100 * total_caught / total_counted
        print(f"all: {total_caught}/{total_counted} caught ({rate:.1f} %)")


if __name__ == "__main__":
    main()
