"""What the language server knows about a document: its declarations and their uses.

Pure Python over the typed AST (no LSP types), so it is tested without a server. An
:class:`Index` is built from a document's text and the texts of the files it includes
(recursively); it answers "which name is at this position", "where is it declared",
"where is it used" and "what can be typed here". Positions are 1-based (line, column)
like :class:`relplan.lang.ast.Span`; the server converts to the 0-based LSP positions.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from relplan.lang import ast as A
from relplan.lang.diagnostics import RulesError
from relplan.lang.parse import ITEM_KEYWORDS, parse_rules_file

NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")
MAX_INCLUDED_FILES = 64

# Section keywords, and `reward` (a term inside `rewards`).
KEYWORDS = (*ITEM_KEYWORDS, "reward")
LITERAL_WORDS = (A.TERMINATE, A.WILDCARD)


@dataclass(frozen=True)
class Location:
    """A range in a file: 1-based line and column, end exclusive (as a Span)."""

    path: Path
    line: int
    column: int
    end_line: int
    end_column: int


@dataclass(frozen=True)
class Symbol:
    """A declared name: a predicate, activity, type, object or rule."""

    kind: str  # "predicate", "activity", "type", "object", "rule"
    name: str
    where: Location  # the name itself
    whole: Location  # the whole declaration (a rule's body, a signature)
    detail: str  # one line: `(grasping agent object)`, `Handle : object`, ...
    doc: str = ""  # the comment on the declaration's line, if any


@dataclass
class Index:
    """Declarations of a document and its includes, by name, and the files' texts."""

    path: Path
    texts: dict[Path, str] = field(default_factory=dict)
    files: dict[Path, A.RulesFile] = field(default_factory=dict)
    symbols: dict[str, list[Symbol]] = field(default_factory=dict)
    rules: list[tuple[Path, A.Rule]] = field(default_factory=list)
    conditions: list[tuple[Path, A.Condition]] = field(default_factory=list)
    includes: set[Path] = field(default_factory=set)  # every file included, recursively

    # -- building -------------------------------------------------------------------
    @classmethod
    def build(
        cls, text: str, path: Path, overlay: Mapping[Path, str] | None = None
    ) -> Index | None:
        """The index of ``text`` (the document at ``path``) or None on a syntax error.

        Included files are read from ``overlay`` (open editor buffers) or from disk; one
        that is missing or broken is left out (the diagnostics say why)."""
        overlay = overlay or {}
        index = cls(path=path)
        try:
            rf = parse_rules_file(text, str(path))
        except RulesError:
            return None
        index._add(path, text, rf)
        todo = [(path, rf)]
        while todo and len(index.files) < MAX_INCLUDED_FILES:
            base, current = todo.pop()
            for item in current.items:
                if not isinstance(item, A.Include):
                    continue
                target = (base.parent / item.path).resolve()
                if target in index.files:
                    continue
                inc_text = overlay.get(target)
                if inc_text is None:
                    try:
                        inc_text = target.read_text("utf-8") if target.is_file() else None
                    except (OSError, UnicodeDecodeError):
                        inc_text = None
                if inc_text is None:
                    continue
                try:
                    inc = parse_rules_file(inc_text, str(target))
                except RulesError:
                    continue
                index.includes.add(target)
                index._add(target, inc_text, inc)
                todo.append((target, inc))
        return index

    def _add(self, path: Path, text: str, rf: A.RulesFile) -> None:
        self.texts[path] = text
        self.files[path] = rf
        lines = text.split("\n")
        for item in rf.items:
            match item:
                case A.TypesBlock():
                    for t in item.types:
                        parent = t.parent or A.ROOT_TYPE
                        self._symbol(
                            "type", t.name, path, t.span, t.span, f"type {t.name} : {parent}", lines
                        )
                case A.ObjectsBlock():
                    for o in item.objects:
                        self._symbol(
                            "object", o.name, path, o.span, o.span, f"{o.name} : {o.type}", lines
                        )
                case A.PredicatesBlock():
                    kind = "activity" if item.kind == "activities" else "predicate"
                    for p in item.predicates:
                        sig = "(" + " ".join((p.name, *p.arg_types)) + ")"
                        self._symbol(kind, p.name, path, p.span, p.span, f"{kind} {sig}", lines)
                case A.RuleItem():
                    r = item.rule
                    self.rules.append((path, r))
                    if r.name:
                        kind = "DecisionRule" if r.kind == "decision" else "Rule"
                        self._symbol(
                            "rule", r.name, path, r.span, r.span, f"{kind} {r.name}", lines
                        )
                case A.DeadEndBlock():
                    self.conditions.append((path, item.condition))
                case A.RewardsBlock():
                    self.conditions.extend((path, t.condition) for t in item.terms)

    def _symbol(
        self, kind: str, name: str, path: Path, at: A.Span, whole: A.Span, detail: str, lines
    ) -> None:
        where = _name_in(lines, at, name) or _loc(path, at)
        where = Location(path, where.line, where.column, where.end_line, where.end_column)
        doc = ""
        if 0 < at.line <= len(lines):
            line = lines[at.line - 1]
            if "#" in line and '"' not in line:
                doc = line[line.index("#") + 1 :].strip()
        sym = Symbol(kind, name, where, _loc(path, whole), detail, doc)
        self.symbols.setdefault(name, []).append(sym)

    # -- queries --------------------------------------------------------------------
    def word_at(self, path: Path, line: int, column: int) -> tuple[str, Location] | None:
        """The name under (or just before) a 1-based position in a file, outside comments."""
        text = self.texts.get(path)
        if text is None:
            return None
        lines = text.split("\n")
        if not 0 < line <= len(lines):
            return None
        src = _code(lines[line - 1])
        for m in NAME.finditer(src):
            if m.start() + 1 <= column <= m.end() + 1:
                return m.group(), Location(path, line, m.start() + 1, line, m.end() + 1)
        return None

    def variable_at(self, path: Path, line: int, name: str) -> A.Variable | None:
        """The variable ``name`` of the rule or condition that encloses ``line``, if any."""
        for p, owner in (*self.rules, *self.conditions):
            s = owner.span
            if p == path and s.line <= line <= s.end_line:
                for v in owner.variables:
                    if v.name == name:
                        return v
        return None

    def rule_at(self, path: Path, line: int) -> A.Rule | None:
        for p, r in self.rules:
            if p == path and r.span.line <= line <= r.span.end_line:
                return r
        return None

    def lookup(self, path: Path, line: int, column: int) -> tuple[str, Symbol | A.Variable] | None:
        """The declaration of the name at a position: a symbol, or a rule's variable."""
        hit = self.word_at(path, line, column)
        if hit is None:
            return None
        name, _ = hit
        var = self.variable_at(path, line, name)
        if var is not None:
            return name, var
        syms = self.symbols.get(name)
        if syms:
            return name, syms[0]
        return None

    def references(self, name: str) -> Iterator[Location]:
        """Every use of a declared name in the indexed files (declarations included),
        leaving out rule variables of the same name."""
        for path, text in self.texts.items():
            for i, raw in enumerate(text.split("\n"), start=1):
                src = _code(raw)
                if name not in src:
                    continue
                for m in NAME.finditer(src):
                    if m.group() != name:
                        continue
                    if self.variable_at(path, i, name) is not None:
                        continue
                    yield Location(path, i, m.start() + 1, i, m.end() + 1)

    def names(self, kinds: tuple[str, ...] | None = None) -> list[Symbol]:
        return [s[0] for s in self.symbols.values() if kinds is None or s[0].kind in kinds]


def _code(line: str) -> str:
    """A source line with its comment and strings blanked (same length)."""
    out = []
    in_string = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_string = not in_string
            out.append(" ")
        elif in_string:
            out.append(" ")
        elif ch == "#":
            out.append(" " * (len(line) - i))
            break
        else:
            out.append(ch)
    return "".join(out)


def _loc(path: Path, s: A.Span) -> Location:
    line = max(s.line, 1)
    end_line = max(s.end_line, line)
    col = max(s.column, 1)
    end_col = s.end_column if s.end_line else col + 1
    return Location(path, line, col, end_line, max(end_col, 1))


def _name_in(lines: list[str], at: A.Span, name: str) -> Location | None:
    """The first whole-word occurrence of ``name`` from the start of a span."""
    if not 0 < at.line <= len(lines):
        return None
    for i in range(at.line, min(at.end_line or at.line, len(lines)) + 1):
        src = _code(lines[i - 1])
        start = at.column - 1 if i == at.line else 0
        for m in NAME.finditer(src, max(start, 0)):
            if m.group() == name:
                return Location(Path(), i, m.start() + 1, i, m.end() + 1)
    return None
