"""Plant each of issue 11's named bugs (and those of 13 and 15), one at a time, in a temporary copy
of this checkout and report which tests fail (docs/testing.md records the result):

    python benchmarks/planted.py            # every bug
    python benchmarks/planted.py grounder   # some

Each bug replaces one exact piece of source text (it must occur exactly once) and runs
the test directories that should catch it. A bug no test catches is reported as such and
the script exits 1. The checkout itself is never touched.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutation import copy_checkout  # noqa: E402


@dataclass(frozen=True)
class Bug:
    name: str
    what: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]


BUGS = {
    b.name: b
    for b in (
        Bug(
            "grounder",
            "a negated static precondition's test flipped",
            "relplan/ground/grounder.py",
            "if self.is_static(lit) and self._key(lit, sub) in self.static_true:",
            "if self.is_static(lit) and self._key(lit, sub) not in self.static_true:",
            ("tests/ground",),
        ),
        Bug(
            "outcome-accumulation",
            "an outcome's cumulative probability not accumulated",
            "relplan/sim/outcomes.py",
            "        acc += p\n",
            "        acc = p\n",
            ("tests/sim/test_outcomes.py", "tests/plan/test_exact.py"),
        ),
        Bug(
            "merge-accumulation",
            "merged outcome probabilities overwritten instead of summed",
            "relplan/sim/outcomes.py",
            "merged[(m2, t2)] = merged.get((m2, t2), 0.0) + p * q",
            "merged[(m2, t2)] = p * q",
            ("tests/sim/test_outcomes.py", "tests/plan/test_exact.py"),
        ),
        Bug(
            "mc-backup",
            "mc's max and mean backups swapped",
            "relplan/plan/mc.py",
            'q = best if backup == "max" else mean',
            'q = mean if backup == "max" else best',
            ("tests/plan/test_mc.py",),
        ),
        Bug(
            "ridge-centring",
            "ridge's primal Gram matrix not centred",
            "relplan/learn/ridge.py",
            "G = _dense(Xu.T @ Xu) - n * np.outer(xm, xm)",
            "G = _dense(Xu.T @ Xu)",
            ("tests/learn/test_ridge.py",),
        ),
        Bug(
            "diagnostic-column",
            "every AST span's column one too far right",
            "relplan/lang/parse.py",
            'column=getattr(m, "column", 0) or 0,',
            'column=(getattr(m, "column", 0) or 0) + 1,',
            ("tests/lang", "tests/cli/test_validate.py"),
        ),
        Bug(
            "cli-raise",
            "a CLI error path raises instead of exiting 1",
            "relplan/cli/common.py",
            "        print_diagnostics(result)\n        raise typer.Exit(1)\n",
            '        print_diagnostics(result)\n        raise RuntimeError("planted")\n',
            ("tests/cli/test_errors.py",),
        ),
        # issue 15: random durations
        Bug(
            "duration-uniform",
            "the numpy engine's uniform lengths skewed, u -> u * u",
            "relplan/ground/durations.py",
            "out[uni] = a[uni] + u[uni] * (b[uni] - a[uni])",
            "out[uni] = a[uni] + u[uni] * u[uni] * (b[uni] - a[uni])",
            ("tests/sim/test_durations.py", "tests/cli/test_simulate_durations.py"),
        ),
        Bug(
            "duration-draw",
            "the numpy engine draws a length from the next fact's slot",
            "relplan/sim/engine.py",
            "u = np.asarray(draws.lengths(uniq // n_facts, uniq % n_facts))",
            "u = np.asarray(draws.lengths(uniq // n_facts, uniq % n_facts + 1))",
            ("tests/sim/test_durations.py",),
        ),
        Bug(
            "duration-kernel",
            "the compiled kernel's uniform lengths skewed, u -> u * u",
            "relplan/sim/step.py",
            "return st.dist_a[k] + u * (st.dist_b[k] - st.dist_a[k])",
            "return st.dist_a[k] + u * u * (st.dist_b[k] - st.dist_a[k])",
            ("tests/sim/test_durations.py", "tests/cli/test_simulate_durations.py"),
        ),
        Bug(
            "duration-solver",
            "the exact solver keeps a discrete duration at its mean",
            "relplan/sim/outcomes.py",
            "    if not laws:\n",
            "    if True:\n",
            ("tests/plan/test_exact_durations.py",),
        ),
        Bug(
            "duration-support",
            "the checker misses an empty discrete support",
            "relplan/lang/check.py",
            "        if not d.args:\n",
            "        if False:\n",
            ("tests/lang/test_durations.py",),
        ),
        Bug(
            "parallel-rule",
            "every batch of two rows per thread goes to the parallel region, whatever its work",
            "relplan/sim/kernel.py",
            "and rows * per_row >= PARALLEL_MIN_WORK",
            "and rows * per_row >= 0",
            ("tests/sim/test_kernel.py",),
        ),
        Bug(
            "region-choice-keeps-slower",
            "the kernel switches to the way whose probe was slower",
            "relplan/sim/kernel.py",
            "        if c < self.cost[self.best] or math.isnan(self.cost[self.best]):",
            "        if c > self.cost[self.best] or math.isnan(self.cost[self.best]):",
            ("tests/sim/test_kernel_threads.py",),
        ),
        Bug(
            "region-choice-one-probe",
            "one lucky probe switches the kernel's way",
            "relplan/sim/kernel.py",
            "            if self.won or math.isnan(self.cost[self.best]):",
            "            if True:",
            ("tests/sim/test_kernel_threads.py",),
        ),
        Bug(
            "region-choice-fixed-gap",
            "the kernel re-times the losing way every few batches, however often it lost",
            "relplan/sim/kernel.py",
            "            self.gap = min(2 * self.gap, PROBE_LAST)",
            "            self.gap = PROBE_FIRST",
            ("tests/sim/test_kernel_threads.py",),
        ),
        Bug(
            "jit-internal-wrapper",
            "an internal compiled function gets its Python entry point all the same",
            "relplan/sim/jit.py",
            "numba.njit(**kwargs, no_cpython_wrapper=True)(f)",
            "numba.njit(**kwargs)(f)",
            ("tests/sim/test_jit.py",),
        ),
        Bug(
            "stale-cache",
            "relplan.sim.jit no longer checks numba's cache against the sources",
            "relplan/sim/jit.py",
            "            refresh_cache(cache_dir, source.co_filename)",
            "            pass",
            ("tests/sim/test_jit.py",),
        ),
        Bug(
            "thts-step-counter",
            "the tree search steps a node at counter steps instead of steps + 1",
            "relplan/plan/thts/step.py",
            "S.step(st, words, timers, d, key, steps + 1, sc)",
            "S.step(st, words, timers, d, key, steps, sc)",
            ("tests/plan/test_thts.py",),
        ),
        # issue 15 in the tree search: random durations
        Bug(
            "thts-random-length",
            "the tree search's step does not count a random-length start as a chance outcome",
            "relplan/plan/thts/step.py",
            "        random = starts_random(st, st.dec_eff0[d])",
            "        random = False",
            ("tests/plan/test_thts_durations.py", "tests/plan/test_planners_durations.py"),
        ),
        Bug(
            "thts-grid-key",
            "the tree search keys continuous draws on exact timers whatever the grid",
            "relplan/plan/thts/tree.py",
            "    if grid <= 0.0:\n        return state_hash(words, timers)",
            "    if True:\n        return state_hash(words, timers)",
            ("tests/plan/test_thts_durations.py",),
        ),
        Bug(
            "thts-grid-root",
            "the kept root of a grid cell keeps the cell's first state, not the one reached",
            "relplan/plan/thts/planner.py",
            "                self.tree.timers[self.root] = timers\n",
            "",
            ("tests/plan/test_thts_durations.py",),
        ),
        # issue 14: deadline activities in the initialisation
        Bug(
            "thts-ends-deadline",
            "the initial samples wait until no activity runs, a deadline's end too",
            "relplan/plan/thts/init.py",
            "before[s] <= soonest + EPS",
            "True",
            ("tests/plan/test_thts_deadline.py",),
        ),
    )
}


def plant(bug: Bug) -> tuple[list[str], str]:
    """The failing tests' ids with ``bug`` planted, and pytest's last line."""
    work = Path(tempfile.mkdtemp(prefix=f"relplan-planted-{bug.name}-"))
    try:
        copy_checkout(work)
        path = work / bug.file
        text = path.read_text("utf-8")
        if text.count(bug.old) != 1:
            raise SystemExit(f"{bug.name}: the text to replace occurs {text.count(bug.old)}x")
        path.write_text(text.replace(bug.old, bug.new), "utf-8")
        run = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf", *bug.tests],
            cwd=work,
            env={**os.environ, "PYTHONPATH": str(work)},  # subprocesses import the copy too
            capture_output=True,
            text=True,
        )
        failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", run.stdout, re.MULTILINE)
        last = run.stdout.strip().splitlines()[-1] if run.stdout.strip() else run.stderr[-300:]
        return failed, last
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("bugs", nargs="*", help=f"some of: {', '.join(BUGS)} (default: all)")
    args = ap.parse_args()
    unknown = [n for n in args.bugs if n not in BUGS]
    if unknown:
        raise SystemExit(f"unknown bug(s) {', '.join(unknown)}; known: {', '.join(BUGS)}")
    missed = []
    for name in args.bugs or list(BUGS):
        bug = BUGS[name]
        failed, last = plant(bug)
        print(f"{name} ({bug.what}, {bug.file}): {len(failed)} failing; {last}")
        for test in failed:
            print(f"  {test}")
        sys.stdout.flush()
        if not failed:
            missed.append(name)
    if missed:
        raise SystemExit(f"no test caught: {', '.join(missed)}")


if __name__ == "__main__":
    main()
