"""The command-line interface: a thin typer layer over the library.

Each command module registers itself on :data:`relplan.cli.app.app` when imported.
"""

from __future__ import annotations

import importlib
import sys

from relplan.cli.app import app

COMMANDS = [
    "validate",
    "ground",
    "simulate",
    "fmt",
    "run",
    "collect",
    "fit",
    "evaluate",
    "experiment",
    "import_rai",
    "solve",
    "export_pddl",
]

for _name in COMMANDS:
    importlib.import_module(f"relplan.cli.{_name}")


def is_interrupt(exc: BaseException) -> bool:
    """``exc`` is, or was caused by, a KeyboardInterrupt.

    numba's dispatcher turns an exception raised while it calls back into Python into a
    SystemError ("returned a result with an exception set") chained to it, so a Ctrl-C that
    lands inside a rollout kernel call arrives as such a SystemError."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def main() -> None:
    try:
        app()
    except (KeyboardInterrupt, SystemError) as exc:
        if not is_interrupt(exc):
            raise
        sys.stderr.write("interrupted\n")
        sys.exit(130)


__all__ = ["app", "main"]
