"""The checker's and the lints' diagnostics of a document, as LSP diagnostics."""

from __future__ import annotations

from pathlib import Path

from lsprotocol import types as T

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, RulesError
from relplan.lang.parse import parse_rules_file
from relplan.lint import lint_text


def check_text(
    text: str, path: Path, overlay: dict[Path, str]
) -> tuple[list[T.Diagnostic], frozenset[Path]]:
    """The checker's and the lints' diagnostics of a document, as LSP diagnostics, and
    the files it includes (recursively).

    A problem in an included file is shown on the document's `include` line."""
    result = lint_text(text, str(path), base_dir=path.parent, overlay=overlay)
    includes = frozenset(Path(f).resolve() for f in result.sources if not f.startswith("<")) - {
        path
    }
    lines = text.split("\n")
    include_lines = _include_lines(text, path)
    out: list[T.Diagnostic] = []
    for d in result.diagnostics:
        file = Path(d.span.file).resolve() if not d.span.file.startswith("<") else path
        if file == path:
            out.append(lsp_diagnostic(d, lines))
            continue
        line = include_lines.get(file) or next(iter(include_lines.values()), 1)
        src = lines[line - 1] if 0 < line <= len(lines) else ""
        where = f"{d.span.file}:{d.span.line}:{d.span.column}"
        out.append(
            T.Diagnostic(
                range=T.Range(T.Position(line - 1, 0), T.Position(line - 1, len(src))),
                severity=_severity(d),
                code=d.code,
                source="relplan",
                message=f"in {where}: {d.message}" + (f"\nhint: {d.hint}" if d.hint else ""),
            )
        )
    return out, includes


def _include_lines(text: str, path: Path) -> dict[Path, int]:
    try:
        rf = parse_rules_file(text, str(path))
    except RulesError:
        return {}
    return {
        (path.parent / i.path).resolve(): i.span.line for i in rf.items if isinstance(i, A.Include)
    }


def _severity(d: Diagnostic) -> T.DiagnosticSeverity:
    return T.DiagnosticSeverity.Error if d.is_error else T.DiagnosticSeverity.Warning


def lsp_diagnostic(d: Diagnostic, lines: list[str]) -> T.Diagnostic:
    s = d.span
    line = max(s.line, 1) - 1
    col = max(s.column, 1) - 1
    if s.end_line == s.line and s.end_column > s.column:
        end = T.Position(line, s.end_column - 1)
    else:
        # No end, or several lines (a whole rule): mark the rest of the first line.
        text = lines[line] if line < len(lines) else ""
        end = T.Position(line, max(len(text), col + 1))
    return T.Diagnostic(
        range=T.Range(T.Position(line, col), end),
        severity=_severity(d),
        code=d.code,
        source="relplan",
        message=d.message + (f"\nhint: {d.hint}" if d.hint else ""),
    )
