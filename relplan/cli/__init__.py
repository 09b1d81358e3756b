"""The command-line interface: a thin typer layer over the library.

Each command module registers itself on :data:`relplan.cli.app.app` when imported.
"""

from __future__ import annotations

import importlib
import sys

from relplan.cli.app import app
from relplan.cli.common import is_interrupt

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
    "lsp",
]

for _name in COMMANDS:
    importlib.import_module(f"relplan.cli.{_name}")


def main() -> None:
    try:
        app()
    except (KeyboardInterrupt, SystemError) as exc:
        if not is_interrupt(exc):
            raise
        sys.stderr.write("interrupted\n")
        sys.exit(130)


__all__ = ["app", "is_interrupt", "main"]
