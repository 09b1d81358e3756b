"""`relplan lsp`: a language server for `.rules` files (pygls, over stdio).

Diagnostics come from the same checker and lints as `relplan validate`, computed in a
worker thread after a short pause in typing (debounced), so a long check never blocks
hover or completion; only the newest text of a document is checked, and a result for an
older version is dropped. Open buffers of included files are used instead of the files
on disk, and a change in one re-checks every open document that includes it.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from lsprotocol import types as T
from pygls.lsp.server import LanguageServer
from pygls.uris import from_fs_path, to_fs_path

from relplan import __version__
from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, RulesError
from relplan.lang.format import formatted
from relplan.lang.parse import parse_rules_file
from relplan.lint import lint_text
from relplan.lsp.explain import CODE, explain
from relplan.lsp.index import KEYWORDS, LITERAL_WORDS, Index, Location, Symbol

log = logging.getLogger("relplan.lsp")
DEBOUNCE_S = 0.15
F = TypeVar("F", bound=Callable[..., Any])


def _safe(default: Any = None) -> Callable[[F], F]:
    """A handler that logs an internal error and answers ``default`` instead of failing."""

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def inner(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except Exception:  # the server must survive any input
                log.exception("relplan lsp: %s failed", fn.__name__)
                return default

        return inner  # type: ignore[return-value]

    return wrap


@dataclass
class _Doc:
    uri: str
    path: Path
    version: int = 0
    checking: bool = False  # a check of this document is running
    again: bool = False  # the text changed while it ran
    timer: asyncio.TimerHandle | None = None
    published: int = -1  # the version whose diagnostics were last published
    index: Index | None = None
    index_version: int = -1
    diagnostics: tuple[T.Diagnostic, ...] = ()
    includes: frozenset[Path] = frozenset()  # the files the last check read, recursively


class RulesServer(LanguageServer):
    def __init__(self) -> None:
        super().__init__("relplan", __version__)
        self.docs: dict[str, _Doc] = {}
        self.checker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="relplan-check")
        self.debounce = DEBOUNCE_S
        self.shut_down = False  # the client sent `shutdown`

    # -- documents ------------------------------------------------------------------
    def text(self, uri: str) -> str:
        return self.workspace.get_text_document(uri).source

    def overlay(self, skip: str | None = None) -> dict[Path, str]:
        return {d.path: self.text(u) for u, d in self.docs.items() if u != skip}

    def index(self, uri: str) -> Index | None:
        """The index of an open document: rebuilt when its text changed, the last good
        one while it does not parse."""
        doc = self.docs.get(uri)
        if doc is None:
            return None
        if doc.index_version != doc.version:
            fresh = Index.build(self.text(uri), doc.path, self.overlay(skip=uri))
            doc.index_version = doc.version
            if fresh is not None:
                doc.index = fresh
        return doc.index

    def opened(self, uri: str, version: int) -> None:
        path = Path(to_fs_path(uri) or uri).resolve()
        self.docs[uri] = _Doc(uri, path, version)
        self.schedule(uri, delay=0.0)

    def changed(self, uri: str, version: int) -> None:
        doc = self.docs.get(uri)
        if doc is None:
            return
        doc.version = version
        self.schedule(uri)
        for other in self.docs.values():  # documents that include this one
            if other.uri != uri and doc.path in other.includes:
                self.schedule(other.uri)

    def closed(self, uri: str) -> None:
        doc = self.docs.pop(uri, None)
        if doc is not None and doc.timer is not None:
            doc.timer.cancel()
        self.text_document_publish_diagnostics(T.PublishDiagnosticsParams(uri=uri, diagnostics=[]))

    # -- checking -------------------------------------------------------------------
    def schedule(self, uri: str, delay: float | None = None) -> None:
        doc = self.docs[uri]
        if doc.timer is not None:
            doc.timer.cancel()
        loop = asyncio.get_running_loop()
        doc.timer = loop.call_later(self.debounce if delay is None else delay, self.start, uri)

    def start(self, uri: str) -> None:
        doc = self.docs.get(uri)
        if doc is None:
            return
        doc.timer = None
        if doc.checking:
            doc.again = True
            return
        doc.checking = True
        version, text, overlay = doc.version, self.text(uri), self.overlay(skip=uri)
        loop = asyncio.get_running_loop()
        future = loop.run_in_executor(self.checker, check_text, text, doc.path, overlay)
        future.add_done_callback(functools.partial(self.finished, uri, version))

    def finished(self, uri: str, version: int, future: asyncio.Future) -> None:
        doc = self.docs.get(uri)
        if doc is None:
            return
        doc.checking = False
        try:
            diags, includes = future.result()
        except Exception:
            log.exception("relplan lsp: checking %s failed", uri)
            diags, includes = [], doc.includes
        doc.includes = includes
        if version == doc.version:
            doc.diagnostics = tuple(diags)
            doc.published = version
            self.text_document_publish_diagnostics(
                T.PublishDiagnosticsParams(uri=uri, version=version, diagnostics=list(diags))
            )
        if doc.again or version != doc.version:
            doc.again = False
            self.start(uri)

    def uri_of(self, path: Path) -> str:
        for u, d in self.docs.items():
            if d.path == path:
                return u
        return from_fs_path(str(path)) or path.as_uri()


# -- diagnostics ------------------------------------------------------------------------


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


# -- conversions ------------------------------------------------------------------------


def _range(loc: Location) -> T.Range:
    return T.Range(
        T.Position(loc.line - 1, loc.column - 1), T.Position(loc.end_line - 1, loc.end_column - 1)
    )


def _in(pos: T.Position, r: T.Range) -> bool:
    return (
        (r.start.line, r.start.character)
        <= (pos.line, pos.character)
        <= (
            r.end.line,
            r.end.character,
        )
    )


def _symbol_markdown(sym: Symbol, index: Index) -> str:
    parts = [f"```rules\n{sym.detail}\n```"]
    if sym.doc:
        parts.append(sym.doc)
    if sym.kind == "rule":
        text = index.texts.get(sym.whole.path, "").split("\n")
        body = "\n".join(text[sym.whole.line - 1 : sym.whole.end_line])
        parts = [f"```rules\n{body}\n```"]
    if sym.kind == "object":
        typ = sym.detail.split(":")[-1].strip()
        chain = _type_chain(index, typ)
        if len(chain) > 1:
            parts.append("type " + " < ".join(chain))
    where = sym.where.path.name
    parts.append(f"declared in `{where}` line {sym.where.line}")
    return "\n\n".join(parts)


def _type_chain(index: Index, typ: str) -> list[str]:
    chain = [typ]
    while chain[-1] != A.ROOT_TYPE and len(chain) < 64:
        syms = [s for s in index.symbols.get(chain[-1], []) if s.kind == "type"]
        if not syms:
            chain.append(A.ROOT_TYPE)
            break
        parent = syms[0].detail.split(":")[-1].strip()
        if parent in chain:
            break
        chain.append(parent)
    return chain


_SYMBOL_KIND = {
    "type": T.SymbolKind.Class,
    "object": T.SymbolKind.Constant,
    "predicate": T.SymbolKind.Function,
    "activity": T.SymbolKind.Event,
    "rule": T.SymbolKind.Method,
}
_COMPLETION_KIND = {
    "type": T.CompletionItemKind.Class,
    "object": T.CompletionItemKind.Constant,
    "predicate": T.CompletionItemKind.Function,
    "activity": T.CompletionItemKind.Event,
    "rule": T.CompletionItemKind.Method,
}


def _item_symbols(rf: A.RulesFile, index: Index) -> list[T.DocumentSymbol]:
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
        whole = _range(sym.whole)
        sel = _range(sym.where)
        if not (_in(sel.start, whole) and _in(sel.end, whole)):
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


# -- the server -------------------------------------------------------------------------


def build_server() -> RulesServer:
    server = RulesServer()

    @server.feature(T.SHUTDOWN)
    def shutdown(ls: RulesServer, params: None) -> None:
        ls.shut_down = True

    @server.feature(T.TEXT_DOCUMENT_DID_OPEN)
    @_safe()
    def did_open(ls: RulesServer, params: T.DidOpenTextDocumentParams) -> None:
        ls.opened(params.text_document.uri, params.text_document.version)

    @server.feature(T.TEXT_DOCUMENT_DID_CHANGE)
    @_safe()
    def did_change(ls: RulesServer, params: T.DidChangeTextDocumentParams) -> None:
        ls.changed(params.text_document.uri, params.text_document.version)

    @server.feature(T.TEXT_DOCUMENT_DID_SAVE)
    @_safe()
    def did_save(ls: RulesServer, params: T.DidSaveTextDocumentParams) -> None:
        doc = ls.docs.get(params.text_document.uri)
        if doc is not None:
            ls.changed(doc.uri, doc.version)

    @server.feature(T.TEXT_DOCUMENT_DID_CLOSE)
    @_safe()
    def did_close(ls: RulesServer, params: T.DidCloseTextDocumentParams) -> None:
        ls.closed(params.text_document.uri)

    @server.feature(T.TEXT_DOCUMENT_HOVER)
    @_safe()
    def hover(ls: RulesServer, params: T.HoverParams) -> T.Hover | None:
        uri, pos = params.text_document.uri, params.position
        parts: list[str] = []
        index = ls.index(uri)
        hit = None
        if index is not None:
            hit = index.word_at(index.path, pos.line + 1, pos.character + 1)
            found = index.lookup(index.path, pos.line + 1, pos.character + 1)
            if found is not None:
                name, decl = found
                if isinstance(decl, A.Variable):
                    parts.append(f"```rules\n{name}: {decl.type or A.ROOT_TYPE}\n```\n\nvariable")
                else:
                    parts.append(_symbol_markdown(decl, index))
            elif hit is not None and CODE.fullmatch(hit[0]):
                parts.append(explain(hit[0]) or "")
        doc = ls.docs.get(uri)
        for d in doc.diagnostics if doc is not None else ():
            if _in(pos, d.range) and isinstance(d.code, str):
                parts.append(explain(d.code) or f"**{d.code}**")
        parts = [p for p in parts if p]
        if not parts:
            return None
        rng = _range(hit[1]) if hit is not None else None
        return T.Hover(
            contents=T.MarkupContent(kind=T.MarkupKind.Markdown, value="\n\n---\n\n".join(parts)),
            range=rng,
        )

    @server.feature(T.TEXT_DOCUMENT_DEFINITION)
    @_safe()
    def definition(ls: RulesServer, params: T.DefinitionParams) -> list[T.Location] | None:
        index = ls.index(params.text_document.uri)
        if index is None:
            return None
        pos = params.position
        found = index.lookup(index.path, pos.line + 1, pos.character + 1)
        if found is None:
            return None
        name, decl = found
        if isinstance(decl, A.Variable):
            s = decl.span
            loc = Location(index.path, s.line, s.column, s.line, s.column + len(name))
            return [T.Location(uri=params.text_document.uri, range=_range(loc))]
        return [
            T.Location(uri=ls.uri_of(s.where.path), range=_range(s.where))
            for s in index.symbols[name]
        ]

    @server.feature(T.TEXT_DOCUMENT_REFERENCES)
    @_safe()
    def references(ls: RulesServer, params: T.ReferenceParams) -> list[T.Location] | None:
        index = ls.index(params.text_document.uri)
        if index is None:
            return None
        pos = params.position
        found = index.lookup(index.path, pos.line + 1, pos.character + 1)
        if found is None or isinstance(found[1], A.Variable):
            return None
        name, sym = found
        decls = {(s.where.path, s.where.line, s.where.column) for s in index.symbols[name]}
        out = []
        for loc in index.references(name):
            if not params.context.include_declaration and (
                (loc.path, loc.line, loc.column) in decls
            ):
                continue
            out.append(T.Location(uri=ls.uri_of(loc.path), range=_range(loc)))
        return out

    @server.feature(T.TEXT_DOCUMENT_COMPLETION, T.CompletionOptions(trigger_characters=["(", " "]))
    @_safe()
    def completion(ls: RulesServer, params: T.CompletionParams) -> T.CompletionList | None:
        uri, pos = params.text_document.uri, params.position
        lines = ls.text(uri).split("\n")
        before = lines[pos.line][: pos.character] if pos.line < len(lines) else ""
        index = ls.index(uri)
        return T.CompletionList(is_incomplete=False, items=complete(index, before, pos.line + 1))

    @server.feature(T.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    @_safe()
    def document_symbol(
        ls: RulesServer, params: T.DocumentSymbolParams
    ) -> list[T.DocumentSymbol] | None:
        index = ls.index(params.text_document.uri)
        if index is None:
            return None
        return _item_symbols(index.files[index.path], index)

    @server.feature(T.TEXT_DOCUMENT_FORMATTING)
    @_safe()
    def formatting(ls: RulesServer, params: T.DocumentFormattingParams) -> list[T.TextEdit] | None:
        uri = params.text_document.uri
        text = ls.text(uri)
        new = format_source(text)
        if new is None or new == text:
            return [] if new is not None else None
        lines = text.split("\n")
        end = T.Position(len(lines) - 1, len(lines[-1]))
        return [T.TextEdit(range=T.Range(T.Position(0, 0), end), new_text=new)]

    return server


def format_source(text: str) -> str | None:
    """`relplan fmt` of a text, or None when it does not parse or the formatter would
    change its meaning or comments (RP005)."""
    try:
        return formatted(text, "<string>")
    except RulesError:
        return None


def complete(index: Index | None, before: str, line: int) -> list[T.CompletionItem]:
    """What can be typed at the end of ``before`` (the line up to the cursor)."""
    import re

    m = re.search(r"\(\s*(Terminate\s+)?([A-Za-z_][A-Za-z0-9_\-]*\s+)*([A-Za-z0-9_\-]*)$", before)
    items: list[T.CompletionItem] = []

    def add(label: str, kind: T.CompletionItemKind, detail: str = "") -> None:
        items.append(T.CompletionItem(label=label, kind=kind, detail=detail or None))

    syms = index.names() if index is not None else []
    if m is not None:
        head = before[m.start() :].lstrip("(").split()
        typed_last = not before.endswith((" ", "("))
        n_words = len(head) - (1 if typed_last else 0)
        if m.group(1) and n_words == 1:  # `(Terminate |`
            for s in syms:
                if s.kind == "activity":
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
        elif n_words == 0:  # `(|`: a predicate or activity name
            for s in syms:
                if s.kind in ("predicate", "activity"):
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
            add(A.TERMINATE, T.CompletionItemKind.Keyword)
        else:  # an argument: the rule's variables, the objects, ANY
            if index is not None:
                rule = index.rule_at(index.path, line)
                for v in rule.variables if rule is not None else ():
                    add(v.name, T.CompletionItemKind.Variable, f"{v.name}: {v.type or 'thing'}")
            for s in syms:
                if s.kind == "object":
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
            add(A.WILDCARD, T.CompletionItemKind.Keyword)
        return items
    for k in KEYWORDS:
        add(k, T.CompletionItemKind.Keyword)
    for w in LITERAL_WORDS:
        add(w, T.CompletionItemKind.Keyword)
    for s in syms:
        add(s.name, _COMPLETION_KIND[s.kind], s.detail)
    return items


def serve() -> None:
    """Serve over stdin/stdout until the client exits.

    Leaves at once when the client says exit, even with checks running or queued (their
    results are of no use any more; joining the worker thread would keep the editor
    waiting)."""
    logging.basicConfig(level=logging.WARNING)
    server = build_server()
    server.start_io()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # pygls closes stdout on exit
            pass
    os._exit(0 if server.shut_down else 1)  # as LSP asks: 1 for an exit without shutdown
