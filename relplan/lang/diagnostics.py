"""Diagnostics: what went wrong, where, and how to fix it.

Every problem relplan finds in a `.rules` file is a :class:`Diagnostic` with a stable
code (documented in docs/diagnostics.md). Library calls that cannot continue raise
:class:`RulesError`, the one exception type of the language layer, which carries the
full list (errors and warnings) so that a caller can report all of them at once.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import StrEnum

from pydantic import BaseModel, ConfigDict

from relplan.lang.ast import NO_SPAN, Span


class Severity(StrEnum):
    ERROR = "error"
    WARNING = "warning"


class Diagnostic(BaseModel):
    model_config = ConfigDict(frozen=True)

    code: str
    severity: Severity
    message: str
    span: Span = NO_SPAN
    hint: str = ""

    @property
    def is_error(self) -> bool:
        return self.severity is Severity.ERROR

    def headline(self) -> str:
        s = self.span
        where = f"{s.file}:{s.line}:{s.column}" if s.line else s.file
        return f"{where}: {self.severity.value} {self.code}: {self.message}"

    def to_json(self) -> dict[str, object]:
        s = self.span
        return {
            "code": self.code,
            "severity": self.severity.value,
            "line": s.line,
            "column": s.column,
            "end_line": s.end_line,
            "end_column": s.end_column,
            "message": self.message,
            "hint": self.hint,
        }


def error(code: str, message: str, span: Span = NO_SPAN, hint: str = "") -> Diagnostic:
    return Diagnostic(code=code, severity=Severity.ERROR, message=message, span=span, hint=hint)


def warning(code: str, message: str, span: Span = NO_SPAN, hint: str = "") -> Diagnostic:
    return Diagnostic(code=code, severity=Severity.WARNING, message=message, span=span, hint=hint)


def sort_diagnostics(diags: Iterable[Diagnostic]) -> list[Diagnostic]:
    """Errors before warnings (a warning is often a consequence of an error, such as an
    "unused" predicate whose only use is misspelled), each in source order."""
    return sorted(
        diags, key=lambda d: (not d.is_error, d.span.file, d.span.line, d.span.column, d.code)
    )


class RulesError(Exception):
    """Raised when a `.rules` text cannot be turned into a valid domain.

    ``diagnostics`` holds every problem found (errors first in source order, then
    warnings); ``str(err)`` is the headline of each error, one per line.
    """

    def __init__(self, diagnostics: Iterable[Diagnostic]):
        self.diagnostics: list[Diagnostic] = sort_diagnostics(diagnostics)
        errors = [d for d in self.diagnostics if d.is_error] or self.diagnostics
        super().__init__("\n".join(d.headline() for d in errors))

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.is_error]


def render(diag: Diagnostic, source: str | None) -> str:
    """The diagnostic as a compiler would print it: headline, source line, caret, hint."""
    lines = [diag.headline()]
    s = diag.span
    if source is not None and s.line:
        src_lines = source.splitlines()
        if 0 < s.line <= len(src_lines):
            text = src_lines[s.line - 1].expandtabs(1)
            if len(text) > 200:
                text = text[:200] + " ..."
            lines.append(f"    {text}")
            start = max(s.column, 1)
            end = s.end_column if s.end_line == s.line and s.end_column > start else start + 1
            end = min(end, len(text) + 2)
            lines.append("    " + " " * (start - 1) + "^" * max(1, end - start))
    if diag.hint:
        lines.append(f"    hint: {diag.hint}")
    return "\n".join(lines)
