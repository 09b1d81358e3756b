"""The shape every user-fixable error of the library shares: a message and a hint.

``message`` says what went wrong and where, ``hint`` how to fix it; the CLI prints both
and exits 1. Each layer keeps its own subclass (``LearnError``, ``SolverError``,
``ConfigError``, ...) so that callers catch exactly the errors of the layer they call.
"""

from __future__ import annotations

from typing import ClassVar


class RelplanError(Exception):
    # Whether str() appends " (hint: ...)": the planning and learning errors do, so that a
    # library caller who only prints the exception still sees how to fix it.
    show_hint: ClassVar[bool] = False

    def __init__(self, message: str, hint: str = ""):
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        if self.show_hint and self.hint:
            return f"{self.message} (hint: {self.hint})"
        return self.message
