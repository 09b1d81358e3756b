"""Start-up time of the CLI: `relplan --help` and `relplan validate domains/toolbox.rules`,
against a baseline checkout (another commit) measured in the same run.

    python benchmarks/bench_startup.py [--baseline REV] [--repeat 7]

Each command runs ``--repeat`` times in a fresh interpreter, alternating with the baseline
(``git archive REV`` unpacked to a temporary folder and put first on ``PYTHONPATH``; the
default REV is the commit before lazy command loading). Reported per command: the median
wall time and the median CPU time (user + system of the child), and the ratios baseline /
this checkout. On a shared machine the wall time mostly measures the neighbours; the CPU
time is what the command costs.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "361c578"  # main before the CLI loaded its commands lazily (issue 13 item 5)

COMMANDS = {
    "relplan --help": ["--help"],
    "relplan validate toolbox": ["validate", str(ROOT / "domains" / "toolbox.rules")],
}


def export(rev: str, into: Path) -> Path:
    """The tree of ``rev`` unpacked into ``into`` (the package and its grammar)."""
    archive = into / "tree.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev], stdout=f, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    return into / "tree"


def run_once(source: Path, argv: list[str]) -> tuple[float, float]:
    """(wall s, child CPU s) of one `relplan ARGV` from ``source``'s package."""
    env = dict(os.environ, PYTHONPATH=str(source))
    code = "import sys; from relplan.cli import main; sys.argv[0] = 'relplan'; main()"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], env=env, capture_output=True, text=True, cwd=source
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{source}: relplan {' '.join(argv)} failed:\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare against")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    cpu_model = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    print(f"CPU: {cpu_model}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        base = export(args.baseline, Path(tmp))
        print(f"baseline: {args.baseline}; this checkout: {ROOT}")
        print(
            f"{'command':28} {'wall s':>8} {'base':>8} {'ratio':>6} {'CPU s':>7} {'base':>7}"
            f" {'ratio':>6}"
        )
        for name, argv in COMMANDS.items():
            ours, theirs = [], []
            for _ in range(args.repeat):
                theirs.append(run_once(base, argv))
                ours.append(run_once(ROOT, argv))
            w, c = (statistics.median(x[i] for x in ours) for i in (0, 1))
            bw, bc = (statistics.median(x[i] for x in theirs) for i in (0, 1))
            print(f"{name:28} {w:8.2f} {bw:8.2f} {bw / w:6.1f} {c:7.2f} {bc:7.2f} {bc / c:6.1f}")


if __name__ == "__main__":
    main()
