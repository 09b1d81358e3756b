"""The canonical pretty printer of `.rules` files (`relplan fmt`).

:func:`format_file` prints a :class:`RulesFile` in the house style of
``domains/toolbox.rules``; parsing its output gives the same AST, spans aside.

Given the source text the AST came from (:func:`format_text` does this), it also

* keeps every ``#`` comment: a comment on a line of its own stays in front of the code
  that follows it (with the blank lines around it), a comment after code stays at the
  end of that code's line, as many spaces after it as in the source (so comments
  aligned in a column stay aligned);
* keeps the author's line breaks inside literal sets (``{ (a) (b) }``), which are the
  one place where a long line is a matter of taste.

Everything else is canonical: indentation, spacing, number spelling, one blank line
between items, declaration lists grouped by type. Without the source there are no
comments and long literal sets wrap at ``width`` columns.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from relplan.lang import ast as A
from relplan.lang.diagnostics import RulesError, error
from relplan.lang.parse import parse_rules_file

INDENT = 2
WIDTH = 100
Pos = tuple[int, int]  # (line, column), 1-based, as in spans


# --- what the formatter needs to know about the source text ---------------------------


@dataclass(frozen=True)
class Comment:
    line: int
    column: int
    text: str  # from `#` to the end of the line, trailing spaces removed
    own_line: bool  # nothing but whitespace before it on its line
    gap: int = 2  # spaces between the code and a trailing comment
    blank_before: bool = False
    blank_after: bool = False

    @property
    def pos(self) -> Pos:
        return (self.line, self.column)


@dataclass
class SourceLayout:
    """Comments and bracket positions of a source text (outside strings and comments)."""

    comments: list[Comment] = field(default_factory=list)
    opens: list[Pos] = field(default_factory=list)  # `{`
    closes: list[Pos] = field(default_factory=list)  # `}`
    brackets: list[Pos] = field(default_factory=list)  # `[`
    blank_lines: set[int] = field(default_factory=set)


def scan(text: str) -> SourceLayout:
    """Find comments and brackets. Strings cannot span lines and `#` only ever starts a
    comment outside a string, so a line-by-line scan is exact."""
    layout = SourceLayout()
    lines = text.split("\n")
    blank = [not ln.strip() for ln in lines]
    layout.blank_lines = {i + 1 for i, b in enumerate(blank) if b}
    for i, ln in enumerate(lines):
        in_string = False
        for j, ch in enumerate(ln):
            if ch == '"':
                in_string = not in_string
            elif in_string:
                continue
            elif ch == "#":
                own = not ln[:j].strip()
                layout.comments.append(
                    Comment(
                        line=i + 1,
                        column=j + 1,
                        text=ln[j:].rstrip(),
                        own_line=own,
                        gap=len(ln[:j]) - len(ln[:j].rstrip()) or 2,
                        blank_before=own and i > 0 and blank[i - 1],
                        blank_after=own and i + 1 < len(lines) and blank[i + 1],
                    )
                )
                break
            elif ch == "{":
                layout.opens.append((i + 1, j + 1))
            elif ch == "}":
                layout.closes.append((i + 1, j + 1))
            elif ch == "[":
                layout.brackets.append((i + 1, j + 1))
    return layout


def comments_of(text: str) -> list[str]:
    """The comments of a text, in order (what `fmt` must preserve)."""
    return [c.text for c in scan(text).comments]


# --- output lines -----------------------------------------------------------------------


@dataclass
class _Line:
    indent: int
    text: str
    pos: Pos | None = None  # source position of the line's first token
    closer: bool = False  # a lone `}`: comments in front of it belong inside the block
    blank: bool = False
    comment: Comment | None = None


def _start(span: A.Span) -> Pos | None:
    return (span.line, span.column) if span.line else None


def _end(span: A.Span) -> Pos | None:
    return (span.end_line, max(span.end_column - 1, 1)) if span.end_line else None


def _num(x: float, duration: bool = False) -> str:
    """A number as NUMBER text; an overflowing literal like `1e999` parsed as infinity,
    which has no decimal spelling, so it is written back as one."""
    if math.isinf(x):
        return "1e999" if x > 0 else "-1e999"
    return A.format_duration(x) if duration else A.format_number(x)


def _lit(lit: A.Literal) -> str:
    """`(pred a b)`, `(act a)=1.0`, `(Terminate act a)!` (Literal.__str__ but with _num)."""
    head = f"{A.TERMINATE} {lit.predicate}" if lit.terminate else lit.predicate
    text = "(" + " ".join((head, *lit.args)) + ")"
    if lit.negated:
        text += "!"
    if isinstance(lit.duration, A.Duration):
        d = lit.duration
        words = [_num(a, duration=True) for a in d.args]
        if d.probabilities is not None:
            words.append("p=[" + " ".join(_prob(p) for p in d.probabilities) + "]")
        text += f"={d.family}({' '.join(words)})"
    elif lit.duration is not None:
        text += "=" + _num(lit.duration, duration=True)
    return text


_prob = A.format_probability


# Settings that are factors rather than amounts keep a decimal point (`discount = 1.0`).
_FACTOR_SETTINGS = {"discount"}


def _value(name: str, v: float | str) -> str:
    if isinstance(v, str):
        return v
    return _num(v, duration=name in _FACTOR_SETTINGS)


def _runs(items: Sequence, key) -> list[list]:
    """Maximal runs of consecutive items with the same key."""
    runs: list[list] = []
    for it in items:
        if runs and key(runs[-1][0]) == key(it):
            runs[-1].append(it)
        else:
            runs.append([it])
    return runs


class _Printer:
    def __init__(self, layout: SourceLayout | None, width: int):
        self.layout = layout
        self.width = width
        self.lines: list[_Line] = []

    def emit(self, indent: int, text: str, pos: Pos | None = None, closer: bool = False) -> None:
        self.lines.append(_Line(indent, text, pos if self.layout else None, closer))

    def blank(self) -> None:
        self.lines.append(_Line(0, "", blank=True))

    # -- pieces -----------------------------------------------------------------------
    def wrapped(self, indent: int, head: str, words: Sequence[str], tail: str, pos) -> None:
        """`head w1 w2 ... tail`, filled greedily up to the width; continuation lines are
        indented one step further. The first word always shares the head's line."""
        done: list[str] = []
        cur, has_word = head, False
        for k, w in enumerate(words):
            candidate = f"{cur} {w}" if cur else w
            ind = indent if not done else indent + INDENT
            room = len(candidate) + (len(tail) if k == len(words) - 1 else 0)
            if has_word and ind + room > self.width:
                done.append(cur)
                cur = w
            else:
                cur = candidate
            has_word = True
        done.append(cur + tail)
        for i, text in enumerate(done):
            self.emit(indent if i == 0 else indent + INDENT, text, pos if i == 0 else None)

    def literal_set(self, indent: int, prefix: str, lits: Sequence[A.Literal], pos: Pos | None):
        """`prefix{ (a) (b) }`; the source's line breaks between its tokens are kept."""
        if not lits:
            self.emit(indent, f"{prefix}{{ }}", pos)
            return
        spans = [lit.span for lit in lits]
        if self.layout is None or not all(s.line for s in spans):
            words = [_lit(lit) for lit in lits]
            self.wrapped(indent, f"{prefix}{{", words, " }", pos)
            return
        first, last = _start(spans[0]), _end(spans[-1])
        assert first is not None and last is not None
        open_pos = max((p for p in self.layout.opens if p < first), default=None)
        close_pos = min((p for p in self.layout.closes if p > last), default=None)
        # Tokens: `{`, each literal, `}`, with the line each starts and ends on.
        tokens: list[tuple[str, int, int, Pos | None]] = []
        tokens.append(("{", *(2 * [open_pos[0] if open_pos else spans[0].line]), open_pos))
        tokens.extend(
            (_lit(lit), s.line, s.end_line, (s.line, s.column))
            for lit, s in zip(lits, spans, strict=True)
        )
        close_line = close_pos[0] if close_pos else spans[-1].end_line
        tokens.append(("}", close_line, close_line, close_pos))
        groups: list[list[tuple[str, int, int, Pos | None]]] = [[tokens[0]]]
        for tok in tokens[1:]:
            if tok[1] > groups[-1][-1][2]:
                groups.append([tok])
            else:
                groups[-1].append(tok)
        for i, group in enumerate(groups):
            text = " ".join(t[0] for t in group)
            if i == 0:
                self.emit(indent, prefix + text, pos)
            elif text == "}":
                self.emit(indent, text, group[0][3], closer=True)
            else:
                self.emit(indent + INDENT, text, group[0][3])

    def variables(self, indent: int, variables: Sequence[A.Variable]) -> None:
        if variables:
            text = ", ".join(f"{v.name}: {v.type}" if v.type else v.name for v in variables)
            self.emit(indent, text, _start(variables[0].span))

    def condition(self, indent: int, head: str, cond: A.Condition, span: A.Span) -> None:
        self.emit(indent, f"{head} {{", _start(span))
        self.variables(indent + INDENT, cond.variables)
        self.literal_set(indent + INDENT, "", cond.literals, self._open_before(cond.literals))
        self.emit(indent, "}", _end(span), closer=True)

    def _open_before(self, lits: Sequence[A.Literal]) -> Pos | None:
        """The `{` of a literal set (the last `{` before its first literal)."""
        if self.layout is None or not lits or not lits[0].span.line:
            return None
        first = _start(lits[0].span)
        assert first is not None
        return max((p for p in self.layout.opens if p < first), default=None)

    def _bracket_after(self, after: Pos | None) -> Pos | None:
        if self.layout is None or after is None:
            return None
        return min((p for p in self.layout.brackets if p > after), default=None)

    def names_block(
        self,
        keyword: str,
        span: A.Span,
        groups: list[tuple[list[str], str | None, Pos | None]],
        inline: bool,
    ) -> None:
        """One group per line; with ``inline``, `types { a, b }` when one group fits.
        Types are few and short (toolbox: `types { agent, object }`); objects are always
        listed one type per line, since instances grow."""
        texts = [", ".join(names) + (f" : {typ}" if typ else "") for names, typ, _ in groups]
        one = f"{keyword} {{ {texts[0]} }}" if len(texts) == 1 and inline else ""
        if not texts or (one and len(one) <= self.width):
            self.emit(0, one or f"{keyword} {{ }}", _start(span))
            return
        self.emit(0, f"{keyword} {{", _start(span))
        for names, typ, pos in groups:
            words = [n + "," for n in names[:-1]] + [names[-1]]
            self.wrapped(INDENT, "", words, f" : {typ}" if typ else "", pos)
        self.emit(0, "}", _end(span), closer=True)

    # -- items --------------------------------------------------------------------------
    def item(self, item: A.Item) -> None:
        match item:
            case A.DomainName() | A.ProblemName():
                self.emit(0, f"{item.kind} {item.name}", _start(item.span))
            case A.Include():
                self.emit(0, f'include "{item.path}"', _start(item.span))
            case A.TypesBlock():
                runs = _runs(item.types, lambda t: t.parent)
                groups = [([t.name for t in r], r[0].parent, _start(r[0].span)) for r in runs]
                self.names_block("types", item.span, groups, inline=True)
            case A.ObjectsBlock():
                runs = _runs(item.objects, lambda o: o.type)
                groups = [([o.name for o in r], r[0].type, _start(r[0].span)) for r in runs]
                self.names_block("objects", item.span, groups, inline=False)
            case A.PredicatesBlock():
                self.block(item.kind, item.span, item.predicates, self.signature)
            case A.OptionsBlock():
                self.block("options", item.span, item.settings, self.setting)
            case A.RewardsBlock():
                entries: list[A.Setting | A.RewardTerm] = [*item.settings, *item.terms]
                if all(e.span.line for e in entries):
                    entries.sort(key=lambda e: (e.span.line, e.span.column))
                self.block("rewards", item.span, entries, self.reward_entry)
            case A.RuleItem():
                self.rule(item.rule)
            case A.StartBlock() | A.GoalBlock():
                self.literal_set(0, f"{item.kind} ", item.literals, _start(item.span))
            case A.DeadEndBlock():
                head = "deadend" + (f" {item.condition.name}" if item.condition.name else "")
                self.condition(0, head, item.condition, item.span)

    def block(self, keyword: str, span: A.Span, entries: Sequence, print_entry) -> None:
        if not entries:
            self.emit(0, f"{keyword} {{ }}", _start(span))
            return
        self.emit(0, f"{keyword} {{", _start(span))
        for e in entries:
            print_entry(INDENT, e)
        self.emit(0, "}", _end(span), closer=True)

    def signature(self, indent: int, p: A.PredicateDecl) -> None:
        self.emit(indent, "(" + " ".join((p.name, *p.arg_types)) + ")", _start(p.span))

    def setting(self, indent: int, s: A.Setting) -> None:
        self.emit(indent, f"{s.name} = {_value(s.name, s.value)}", _start(s.span))

    def reward_entry(self, indent: int, e: A.Setting | A.RewardTerm) -> None:
        if isinstance(e, A.Setting):
            self.setting(indent, e)
        else:
            self.condition(indent, f"reward {_num(e.value)}", e.condition, e.span)

    def rule(self, r: A.Rule) -> None:
        keyword = "DecisionRule" if r.kind == "decision" else "Rule"
        head = f"{keyword} {r.name}" if r.name else keyword
        self.emit(0, f"{head} {{", _start(r.span))
        self.variables(INDENT, r.variables)
        self.literal_set(INDENT, "", r.preconditions, self._open_before(r.preconditions))
        for out in r.outcomes:
            self.literal_set(INDENT, "", out.literals, _start(out.span))
        if r.probabilities is not None:
            last = _end(r.outcomes[-1].span) if r.outcomes else None
            ps = " ".join(_prob(p) for p in r.probabilities)
            self.emit(INDENT, f"p=[{ps}]", self._bracket_after(last))
        self.emit(0, "}", _end(r.span), closer=True)


# --- comments back in, blank lines tidied -----------------------------------------------


def _place_comments(lines: list[_Line], comments: Iterable[Comment]) -> list[_Line]:
    positioned = [(i, ln.pos) for i, ln in enumerate(lines) if ln.pos is not None]
    before: dict[int, list[Comment]] = {}
    tail: list[Comment] = []
    for c in comments:
        if not c.own_line:
            owner = next((i for i, p in reversed(positioned) if p <= c.pos), None)
            if owner is not None and lines[owner].comment is None:
                lines[owner].comment = c
                continue
            # Two trailing comments whose code now shares a line: the second goes on a
            # line of its own, where a second run of the formatter would put it too.
        target = next((i for i, p in positioned if p > c.pos), None)
        if target is None:
            tail.append(c)
        else:
            before.setdefault(target, []).append(c)

    def own(c: Comment, indent: int) -> list[_Line]:
        out = [_Line(0, "", blank=True)] if c.blank_before else []
        out.append(_Line(indent, c.text))
        if c.blank_after:
            out.append(_Line(0, "", blank=True))
        return out

    result: list[_Line] = []
    for i, ln in enumerate(lines):
        indent = ln.indent + INDENT if ln.closer else ln.indent
        for c in before.get(i, []):
            result.extend(own(c, indent))
        result.append(ln)
    for c in tail:
        result.extend(own(c, 0))
    return result


def _render(lines: list[_Line]) -> str:
    out: list[str] = []
    for ln in lines:
        if ln.blank:
            # One blank line at most, never at the top, after `{` or before `}`.
            if out and out[-1] != "" and not out[-1].endswith("{"):
                out.append("")
            continue
        if ln.closer and out and out[-1] == "":
            out.pop()
        text = " " * ln.indent + ln.text
        if ln.comment is not None:
            text += " " * ln.comment.gap + ln.comment.text
        out.append(text.rstrip())
    while out and out[-1] == "":
        out.pop()
    return "\n".join(out) + "\n"


_HEADER_ITEMS = (A.DomainName, A.ProblemName, A.Include)


def _separated(a: A.Item, b: A.Item, layout: SourceLayout | None) -> bool:
    """Items are separated by a blank line, except one-line header items (`domain`,
    `problem`, `include`) in a row, which keep the choice made in the source."""
    if not (isinstance(a, _HEADER_ITEMS) and isinstance(b, _HEADER_ITEMS)):
        return True
    if layout is None or not a.span.end_line or not b.span.line:
        return False
    return any(n in layout.blank_lines for n in range(a.span.end_line + 1, b.span.line))


def format_file(rf: A.RulesFile, source: str | None = None, width: int = WIDTH) -> str:
    """The canonical text of a file. Pass the ``source`` it was parsed from to keep its
    comments and the line breaks inside its literal sets."""
    layout = scan(source) if source is not None else None
    printer = _Printer(layout, width)
    previous: A.Item | None = None
    for item in rf.items:
        if previous is not None and _separated(previous, item, layout):
            printer.blank()
        printer.item(item)
        previous = item
    lines = printer.lines
    if layout is not None:
        lines = _place_comments(lines, layout.comments)
    return _render(lines) if lines else ""


def format_text(text: str, file: str = "<string>", width: int = WIDTH) -> str:
    """Parse ``text`` (raises :class:`RulesError` on a syntax error) and format it."""
    return format_file(parse_rules_file(text, file), text, width)


def formatted(text: str, display: str) -> str:
    """The canonical text, verified to mean the same and to keep every comment.

    Raises :class:`RulesError` for a file that does not parse, or (RP005) if the
    formatter would change the file's meaning -- a bug that must never cost a user data.
    """
    new = format_text(text, display)
    same_ast = A.structure(parse_rules_file(new, display)) == A.structure(
        parse_rules_file(text, display)
    )
    if not same_ast or comments_of(new) != comments_of(text):
        what = "its meaning" if not same_ast else "its comments"
        raise RulesError(
            [
                error(
                    "RP005",
                    f"formatting would change {what}; the file was left as it is",
                    hint="this is a bug in relplan fmt: please report it with the file",
                )
            ]
        )
    return new


__all__ = ["Comment", "comments_of", "format_file", "format_text", "formatted", "scan"]
