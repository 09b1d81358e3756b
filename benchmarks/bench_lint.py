"""Time of the lints on every shipped domain, against loading (parse + check) the same file.

    python benchmarks/bench_lint.py

For each file under domains/: the best of 5 runs of `load_file` (the baseline, measured
in the same process) and of `lint_domain` on the loaded domain, in seconds and as a ratio.
The target (issue 17) is under 0.2 s of lint time on each shipped domain.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

from relplan.lang import load_file
from relplan.lint import lint_domain

ROOT = Path(__file__).resolve().parents[1]
REPEAT = 5


def best(fn) -> float:
    times = []
    for _ in range(REPEAT):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    print(f"cpu: {cpu_name()}")
    print(f"{'file':45} {'load s':>8} {'lint s':>8} {'lint/load':>9}")
    worst = 0.0
    for path in sorted((ROOT / "domains").rglob("*.rules")):
        result = load_file(path)
        assert result.domain is not None, path
        domain = result.domain
        t_load = best(lambda p=path: load_file(p))
        t_lint = best(lambda d=domain: lint_domain(d))
        worst = max(worst, t_lint)
        name = str(path.relative_to(ROOT))
        print(f"{name:45} {t_load:8.4f} {t_lint:8.4f} {t_lint / t_load:9.2f}")
    print(f"slowest lint: {worst:.4f} s (target < 0.2 s)")


if __name__ == "__main__":
    main()
