"""`relplan lsp` without the `lsp` extra: a clear error, not a traceback."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import sys
sys.modules["pygls"] = None  # as if pygls were not installed
sys.argv = ["relplan", "lsp"]
from relplan.cli import main
main()
"""


def test_missing_extra_is_a_clear_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        "error: relplan lsp needs pygls and lsprotocol (pygls is not installed)",
        "    hint: install the extra: pip install 'relplan[lsp]'",
    ]
