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
from relplan.lang.diagnostics import RulesError
from relplan.lang.format import formatted
from relplan.lsp.complete import complete
from relplan.lsp.diagnostics import check_text
from relplan.lsp.explain import CODE, explain
from relplan.lsp.hover import symbol_markdown
from relplan.lsp.index import Index, Location
from relplan.lsp.outline import outline
from relplan.lsp.positions import contains, lsp_range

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
                    parts.append(symbol_markdown(decl, index))
            elif hit is not None and CODE.fullmatch(hit[0]):
                parts.append(explain(hit[0]) or "")
        doc = ls.docs.get(uri)
        for d in doc.diagnostics if doc is not None else ():
            if contains(pos, d.range) and isinstance(d.code, str):
                parts.append(explain(d.code) or f"**{d.code}**")
        parts = [p for p in parts if p]
        if not parts:
            return None
        rng = lsp_range(hit[1]) if hit is not None else None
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
            return [T.Location(uri=params.text_document.uri, range=lsp_range(loc))]
        return [
            T.Location(uri=ls.uri_of(s.where.path), range=lsp_range(s.where))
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
            out.append(T.Location(uri=ls.uri_of(loc.path), range=lsp_range(loc)))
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
        return outline(index.files[index.path], index)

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
