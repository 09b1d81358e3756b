"""Where a cold compile goes: CPU seconds per compiled function, on an empty numba cache.

    python benchmarks/bench_compile.py           # relplan run domains/toolbox.rules -e 5
    python benchmarks/bench_compile.py -- warmup # any relplan command after --
    python benchmarks/bench_compile.py --json out.json -- run domains/delivery.rules -e 1
    python benchmarks/bench_compile.py --cache /tmp/c -- warmup   # then the same --cache
    python benchmarks/bench_compile.py --cache /tmp/c            # : what warmup left out

Runs the relplan command in this process with ``NUMBA_CACHE_DIR`` set to a new empty
directory (so nothing is loaded from any cache, this worktree's or another's) and
``NUMBA_NUM_THREADS=1``, and wraps numba's ``Dispatcher.compile`` to time every compile
(CPU, ``time.process_time``): per function and signature, **exclusive** of the callees it
compiles on the way (a caller types its callees, which compiles them first), and the
whole command's CPU. The load average before and after is printed beside it: CPU seconds
grow with load on a shared machine (caches, frequency), wall seconds far more.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _install_timer(rows: dict[str, dict[str, Any]]) -> None:
    from numba.core.dispatcher import Dispatcher

    original = Dispatcher.compile
    stack: list[float] = []  # callee CPU seconds accumulated under each open compile

    def timed(self: Any, sig: Any) -> Any:
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        start = time.process_time()
        stack.append(0.0)
        try:
            return original(self, sig)
        finally:
            inner = stack.pop()
            total = time.process_time() - start
            if stack:
                stack[-1] += total
            if total - inner > 0.05 or name in rows:  # cache hits and lookups are ~0
                row = rows.setdefault(name, {"exclusive": 0.0, "inclusive": 0.0, "sigs": []})
                row["exclusive"] += total - inner
                row["inclusive"] += total
                if str(sig) not in row["sigs"]:  # later calls with a compiled sig are lookups
                    row["sigs"].append(str(sig))

    Dispatcher.compile = timed  # type: ignore[method-assign]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" in argv:
        cut = argv.index("--")
        own, command = argv[:cut], argv[cut + 1 :]
    else:
        own, command = argv, ["run", str(ROOT / "domains/toolbox.rules"), "-e", "5"]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write the figures here")
    ap.add_argument("--top", type=int, default=25, help="functions listed")
    ap.add_argument(
        "--cache", type=Path, help="this numba cache directory instead of a new empty one"
    )
    args = ap.parse_args(own)

    cache = str(args.cache) if args.cache else tempfile.mkdtemp(prefix="relplan-nbcache-")
    os.environ["NUMBA_CACHE_DIR"] = cache
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    load0 = os.getloadavg()
    rows: dict[str, dict[str, Any]] = {}
    start = time.process_time()
    _install_timer(rows)  # imports numba (after NUMBA_CACHE_DIR: numba reads it at import)
    from typer.main import get_command

    from relplan.cli.app import app

    try:
        get_command(app).main(command, prog_name="relplan", standalone_mode=False)
    except SystemExit as e:  # pragma: no cover - a command's own exit
        if e.code:
            raise
    cpu = time.process_time() - start
    load1 = os.getloadavg()
    compiled = sum(r["exclusive"] for r in rows.values())
    print(f"\n`relplan {' '.join(command)}` (numba cache {cache})")
    print(
        f"CPU {cpu:.1f} s in all, {compiled:.1f} s compiling; load {load0[0]:.2f} -> {load1[0]:.2f}"
    )
    print(f"{'function':64s} {'excl s':>7s} {'incl s':>7s} sigs")
    for name, r in sorted(rows.items(), key=lambda kv: -kv[1]["exclusive"])[: args.top]:
        print(f"{name:64s} {r['exclusive']:7.1f} {r['inclusive']:7.1f} {len(r['sigs']):4d}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "command": command,
                    "cpu_s": cpu,
                    "compile_s": compiled,
                    "load": [load0[0], load1[0]],
                    "functions": rows,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
