"""LSP ranges from relplan locations (1-based, end exclusive) and back."""

from __future__ import annotations

from lsprotocol import types as T

from relplan.lsp.index import Location


def lsp_range(loc: Location) -> T.Range:
    return T.Range(
        T.Position(loc.line - 1, loc.column - 1), T.Position(loc.end_line - 1, loc.end_column - 1)
    )


def contains(pos: T.Position, r: T.Range) -> bool:
    return (
        (r.start.line, r.start.character)
        <= (pos.line, pos.character)
        <= (
            r.end.line,
            r.end.character,
        )
    )
