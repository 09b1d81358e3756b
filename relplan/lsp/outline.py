"""The outline of a file (LSP document symbols)."""

from __future__ import annotations

from lsprotocol import types as T

from relplan.lang import ast as A
from relplan.lsp.index import Index, Symbol
from relplan.lsp.positions import contains, lsp_range

_SYMBOL_KIND = {
    "type": T.SymbolKind.Class,
    "object": T.SymbolKind.Constant,
    "predicate": T.SymbolKind.Function,
    "activity": T.SymbolKind.Event,
    "rule": T.SymbolKind.Method,
}


def outline(rf: A.RulesFile, index: Index) -> list[T.DocumentSymbol]:
    """The outline of one file: its blocks, with the declarations inside."""
    out: list[T.DocumentSymbol] = []
    mine = {
        (s.where.line, s.where.column): s
        for syms in index.symbols.values()
        for s in syms
        if s.where.path == index.path
    }

    def rng(span: A.Span) -> T.Range:
        line, col = max(span.line, 1) - 1, max(span.column, 1) - 1
        end_line = max(span.end_line, span.line, 1) - 1
        end_col = max(span.end_column - 1, 0) if span.end_line else col + 1
        if (end_line, end_col) < (line, col):
            end_line, end_col = line, col
        return T.Range(T.Position(line, col), T.Position(end_line, end_col))

    def leaf(sym: Symbol, kind: T.SymbolKind) -> T.DocumentSymbol:
        whole = lsp_range(sym.whole)
        sel = lsp_range(sym.where)
        if not (contains(sel.start, whole) and contains(sel.end, whole)):
            whole = sel
        return T.DocumentSymbol(
            name=sym.name, kind=kind, range=whole, selection_range=sel, detail=sym.detail
        )

    def children_of(span: A.Span) -> list[T.DocumentSymbol]:
        return [
            leaf(s, _SYMBOL_KIND[s.kind])
            for (line, _), s in sorted(mine.items())
            if span.line <= line <= span.end_line and s.kind != "rule"
        ]

    for item in rf.items:
        r = rng(item.span)
        sel = T.Range(r.start, r.start)
        match item:
            case A.DomainName() | A.ProblemName():
                out.append(
                    T.DocumentSymbol(
                        name=f"{item.kind} {item.name}",
                        kind=T.SymbolKind.Namespace,
                        range=r,
                        selection_range=sel,
                    )
                )
            case A.Include():
                out.append(
                    T.DocumentSymbol(
                        name=f'include "{item.path}"',
                        kind=T.SymbolKind.File,
                        range=r,
                        selection_range=sel,
                    )
                )
            case A.TypesBlock() | A.ObjectsBlock() | A.PredicatesBlock():
                out.append(
                    T.DocumentSymbol(
                        name=item.kind,
                        kind=T.SymbolKind.Namespace,
                        range=r,
                        selection_range=sel,
                        children=children_of(item.span),
                    )
                )
            case A.RuleItem():
                rule = item.rule
                name = rule.name or f"Rule at line {rule.span.line}"
                kind = "DecisionRule" if rule.kind == "decision" else "Rule"
                out.append(
                    T.DocumentSymbol(
                        name=name,
                        kind=T.SymbolKind.Method,
                        range=r,
                        selection_range=sel,
                        detail=kind,
                    )
                )
            case _:
                out.append(
                    T.DocumentSymbol(
                        name=item.kind, kind=T.SymbolKind.Struct, range=r, selection_range=sel
                    )
                )
    return out
