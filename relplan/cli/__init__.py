"""The command-line interface: a thin typer layer over the library.

Each command module registers itself on :data:`relplan.cli.app.app` when imported; the
root group imports it when its command is used (see :data:`relplan.cli.app.COMMANDS`).
"""

from __future__ import annotations

import sys

from relplan.cli.app import COMMANDS, app
from relplan.cli.common import is_interrupt


def main() -> None:
    try:
        app()
    except (KeyboardInterrupt, SystemError) as exc:
        if not is_interrupt(exc):
            raise
        sys.stderr.write("interrupted\n")
        sys.exit(130)


__all__ = ["COMMANDS", "app", "is_interrupt", "main"]
