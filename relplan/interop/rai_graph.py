"""A reader for rai's graph-file syntax (the `.g` / `.fol` files of rai's FOL_World).

rai stores everything -- symbols, facts, rules, parameters -- as nodes of one graph
(``rai/Core/graph.cpp``, ``Graph::readNode``). A node is

    keys...  [ '(' parents... ')' ]  [ value ]

* keys are words on one line (``Rule activate_grasping``, ``START_STATE``, ``67``);
  a newline ends the keys, so ``X`` on a line of its own is a node of its own;
* parents are the words inside ``( ... )`` (they may span lines): ``(grasped X Y)``;
* the value follows on the same line: ``{ ... }`` a subgraph, ``!`` the boolean false,
  ``= 1.5`` / ``: 1.5`` a number, ``='file'`` a path, ``="text"`` a string,
  ``=[.9 .1]`` an array, ``=(a b)`` a list of node references, a bare word
  (``hasWait=false``); no value means the boolean true.

Nodes are separated by whitespace and an optional ``,`` or ``;``; ``#`` starts a comment
that runs to the end of the line. This module only reads the syntax into
:class:`GraphNode` trees (with line and column); :mod:`relplan.interop.rai` gives the
nodes their FOL_World meaning.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal as Lit

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, error, warning

ValueKind = Lit["true", "false", "number", "string", "file", "array", "word", "graph", "refs"]

# Characters that end a key or a parent word (rai's stop set, plus the closers and `#`).
_WORD_STOP = set(" \t\n\r,;()[]{}=:!'\"#<>")
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
MAX_INCLUDE_DEPTH = 32


@dataclass(frozen=True)
class Word:
    """A word of the source with its position."""

    text: str
    span: A.Span


@dataclass
class GraphNode:
    keys: list[Word]
    parents: list[Word] | None  # None: no `( ... )` part
    kind: ValueKind
    value: object = None  # number: float; string/file/word: str; array: list; refs: list[Word]
    children: list[GraphNode] = field(default_factory=list)  # kind == "graph"
    span: A.Span = A.NO_SPAN

    @property
    def key_texts(self) -> list[str]:
        return [k.text for k in self.keys]

    @property
    def head(self) -> str:
        return self.keys[0].text if self.keys else ""

    def describe(self) -> str:
        """The node as a reader would name it: `START_STATE {...}`, `(grasped X Y)`."""
        text = " ".join(self.key_texts)
        if self.parents is not None:
            text += "(" + " ".join(p.text for p in self.parents) + ")"
        if self.kind == "graph":
            text += " {...}"
        return text.strip() or "{...}"


class GraphSyntaxError(Exception):
    def __init__(self, diagnostic: Diagnostic):
        self.diagnostic = diagnostic
        super().__init__(diagnostic.headline())


class _Reader:
    def __init__(self, text: str, file: str):
        self.text = text
        self.file = file
        self.pos = 0
        self.line_starts = [0] + [m.end() for m in re.finditer("\n", text)]

    # -- positions --------------------------------------------------------------------
    def span_at(self, start: int, end: int | None = None) -> A.Span:
        line, col = self._line_col(start)
        end_line, end_col = self._line_col(end if end is not None else start + 1)
        return A.Span(file=self.file, line=line, column=col, end_line=end_line, end_column=end_col)

    def _line_col(self, pos: int) -> tuple[int, int]:
        i = bisect.bisect_right(self.line_starts, pos) - 1
        return i + 1, pos - self.line_starts[i] + 1

    def fail(self, message: str, start: int, hint: str = "") -> GraphSyntaxError:
        return GraphSyntaxError(error("RAI002", message, self.span_at(start), hint))

    # -- characters -----------------------------------------------------------------
    def peek(self) -> str:
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def skip_inline(self) -> None:
        """Spaces, tabs and a trailing comment -- never the newline."""
        t = self.text
        while self.pos < len(t):
            c = t[self.pos]
            if c in " \t\r":
                self.pos += 1
            elif c == "#":
                end = t.find("\n", self.pos)
                self.pos = len(t) if end < 0 else end
            else:
                return

    def skip_all(self) -> None:
        """Whitespace, newlines and comments."""
        while True:
            self.skip_inline()
            if self.peek() == "\n":
                self.pos += 1
            else:
                return

    def word(self) -> Word | None:
        start = self.pos
        t = self.text
        while self.pos < len(t) and t[self.pos] not in _WORD_STOP:
            self.pos += 1
        if self.pos == start:
            return None
        return Word(t[start : self.pos], self.span_at(start, self.pos))

    # -- the grammar ----------------------------------------------------------------
    def graph(self, opened_at: int | None) -> list[GraphNode]:
        """Nodes up to the matching `}` (or the end of the text at the top level)."""
        nodes: list[GraphNode] = []
        while True:
            self.skip_all()
            c = self.peek()
            if c == "":
                if opened_at is not None:
                    line, _ = self._line_col(opened_at)
                    raise self.fail(
                        f"the `{{` opened at line {line} is never closed",
                        opened_at,
                        "add the missing `}`",
                    )
                return nodes
            if c in ",;":
                self.pos += 1
                continue
            if c == "}":
                if opened_at is None:
                    raise self.fail("`}` without a matching `{`", self.pos, "remove it")
                self.pos += 1
                return nodes
            nodes.append(self.node())

    def node(self) -> GraphNode:
        start = self.pos
        keys: list[Word] = []
        while True:
            self.skip_inline()
            w = self.word()
            if w is None:
                break
            keys.append(w)
        self.skip_inline()
        parents: list[Word] | None = None
        if self.peek() == "(":
            parents = self.parents()
            self.skip_inline()
        c = self.peek()
        kind: ValueKind = "true"
        value: object = None
        children: list[GraphNode] = []
        if c in "=:":
            self.pos += 1
            self.skip_inline()
            kind, value, children = self.value()
        elif c in "{![\"'<":
            kind, value, children = self.value()
        elif not keys and parents is None:
            shown = {"": "the end of the file", "\n": "a line break"}.get(c, f"`{c}`")
            raise self.fail(
                f"unexpected {shown}: expected a symbol, a fact `(...)` or a block `{{...}}`",
                self.pos,
            )
        node = GraphNode(keys, parents, kind, value, children, self.span_at(start, self.pos))
        return node

    def parents(self) -> list[Word]:
        open_pos = self.pos
        self.pos += 1
        out: list[Word] = []
        while True:
            self.skip_all()
            c = self.peek()
            if c == ",":
                self.pos += 1
                continue
            if c == ")":
                self.pos += 1
                return out
            if c == "" or c in "({}":
                line, _ = self._line_col(open_pos)
                raise self.fail(
                    f"the `(` opened at line {line} is not closed before "
                    + ("the end of the file" if c == "" else f"`{c}`"),
                    self.pos if c else open_pos,
                    "add the missing `)`",
                )
            w = self.word()
            if w is None:
                raise self.fail(f"unexpected `{c}` inside `( ... )`", self.pos)
            out.append(w)

    def value(self) -> tuple[ValueKind, object, list[GraphNode]]:
        c = self.peek()
        start = self.pos
        if c == "{":
            self.pos += 1
            return "graph", None, self.graph(start)
        if c == "!":
            self.pos += 1
            return "false", None, []
        if c in "'\"<":
            close = {"'": "'", '"': '"', "<": ">"}[c]
            end = self.text.find(close, self.pos + 1)
            if end < 0:
                raise self.fail(f"the `{c}` is never closed", start, f"add the closing `{close}`")
            text = self.text[self.pos + 1 : end]
            self.pos = end + 1
            return ("file" if c == "'" else "string"), text, []
        if c == "[":
            end = self.text.find("]", self.pos + 1)
            if end < 0:
                raise self.fail("the `[` is never closed", start, "add the closing `]`")
            items = self.text[self.pos + 1 : end].replace(",", " ").split()
            self.pos = end + 1
            values: list[float | str] = []
            for item in items:
                values.append(float(item) if _NUMBER.fullmatch(item) else item)
            return "array", values, []
        if c == "(":
            return "refs", self.parents(), []
        m = _NUMBER.match(self.text, self.pos)
        if m:
            self.pos = m.end()
            return "number", float(m.group()), []
        w = self.word()
        if w is not None:
            return "word", w.text, []
        shown = "the end of the line" if c in "\n" else f"`{c}`"
        raise self.fail(f"expected a value after `=`, found {shown}", start)


def read_graph(text: str, file: str) -> list[GraphNode]:
    """Parse graph-file text into its top-level nodes; raises :class:`GraphSyntaxError`."""
    return _Reader(text, file).graph(None)


@dataclass
class GraphFile:
    """The nodes of a file with its includes spliced in, plus what reading said."""

    nodes: list[GraphNode]
    diagnostics: list[Diagnostic]
    sources: dict[str, str]  # display name -> text, for rendering diagnostics


def read_source(
    path: Path, display: str, where: A.Span | None = None
) -> tuple[str | None, Diagnostic | None]:
    span = where or A.Span(file=display)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, error("RAI001", f"file `{display}` does not exist", span, "check the path")
    except IsADirectoryError:
        return None, error("RAI001", f"`{display}` is a directory, not a rai file", span)
    except OSError as exc:
        return None, error("RAI001", f"cannot read `{display}`: {exc.strerror}", span)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = data.decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes every byte
            return None, error("RAI001", f"`{display}` is not a text file", span)
    return text.lstrip("\ufeff"), None


def load_graph_file(path: str | Path) -> GraphFile:
    """Read a rai file and, in place of each ``Include = '...'`` node, the file it names
    (relative to the including file, as rai reads it). A missing include is a warning."""
    p = Path(path)
    diags: list[Diagnostic] = []
    sources: dict[str, str] = {}

    def load(
        fp: Path, display: str, stack: tuple[Path, ...], where: A.Span | None
    ) -> list[GraphNode]:
        text, problem = read_source(fp, display, where)
        if problem is not None:
            diags.append(problem)
            return []
        sources[display] = text
        try:
            nodes = read_graph(text, display)
        except GraphSyntaxError as exc:
            diags.append(exc.diagnostic)
            return []
        out: list[GraphNode] = []
        for node in nodes:
            if node.key_texts == ["Include"] and node.kind in ("file", "string"):
                target = (fp.parent / str(node.value)).resolve()
                shown = str(Path(display).parent / str(node.value))
                if target in stack:
                    diags.append(
                        warning(
                            "RAI003",
                            f"include cycle: `{node.value}` is already being read; skipped",
                            node.span,
                        )
                    )
                elif len(stack) >= MAX_INCLUDE_DEPTH:
                    diags.append(
                        warning(
                            "RAI003", f"includes nest deeper than {MAX_INCLUDE_DEPTH}", node.span
                        )
                    )
                elif not target.is_file():
                    diags.append(
                        warning(
                            "RAI003",
                            f"included file `{node.value}` does not exist (looked for {shown}); "
                            "skipped, so its symbols and rules are missing",
                            node.span,
                            "copy the file next to the including one if its rules matter",
                        )
                    )
                else:
                    out.extend(load(target, shown, (*stack, target), node.span))
                continue
            out.append(node)
        return out

    resolved = p.resolve()
    nodes = load(p, str(path), (resolved,), None)
    return GraphFile(nodes, diags, sources)
