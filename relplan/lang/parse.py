"""Text -> :class:`RulesFile`: the Lark LALR parser and the one transformer into the AST.

The parser is built from the grammar shipped inside the package once per grammar and
installation (construction is the slow part; :mod:`relplan.lang.parser_cache` keeps it).
Lark's exceptions never escape: they become diagnostics in plain words (what was expected,
what was found) inside a :class:`RulesError`.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import re
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, RulesError, error
from relplan.lang.parser_cache import cached_parser

MAX_SOURCE_BYTES = 16 * 1024 * 1024

_TERMINAL_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "STRING": 'a quoted path like "other.rules"',
    "NEGATION": "`!`",
    "LPAR": "`(`",
    "RPAR": "`)`",
    "LBRACE": "`{`",
    "RBRACE": "`}`",
    "LSQB": "`[`",
    "RSQB": "`]`",
    "COLON": "`:`",
    "COMMA": "`,`",
    "EQUAL": "`=`",
    "P": "`p=[...]`",
    "$END": "the end of the file",
}


def grammar_text() -> str:
    """The grammar, from the installed package or, in a source checkout, from grammar/."""
    try:
        return (resources.files("relplan") / "grammar" / "relplan.lark").read_text("utf-8")
    except (FileNotFoundError, OSError):
        repo = Path(__file__).resolve().parents[2] / "grammar" / "relplan.lark"
        return repo.read_text("utf-8")


PARSER_OPTIONS = {
    "parser": "lalr",
    "lexer": "contextual",
    "propagate_positions": True,
    "maybe_placeholders": True,
}


@functools.lru_cache(maxsize=1)
def parser() -> Lark:
    """The parser, built once per grammar and installation (see :mod:`.parser_cache`)."""
    return cached_parser(grammar_text(), PARSER_OPTIONS)


def _span(meta_or_token: object, file: str) -> A.Span:
    m = meta_or_token
    if getattr(m, "empty", False):
        return A.Span(file=file)
    # model_construct: the values are ints from Lark; validating a span per token
    # would be a third of the parse time of a large file.
    return A.Span.model_construct(
        file=file,
        line=getattr(m, "line", 0) or 0,
        column=getattr(m, "column", 0) or 0,
        end_line=getattr(m, "end_line", 0) or 0,
        end_column=getattr(m, "end_column", 0) or 0,
    )


class _ToAst(Transformer):
    """Lark tree -> AST nodes. Each method builds exactly one kind of node."""

    def __init__(self, file: str):
        super().__init__()
        self.file = file
        self.problems: list[Diagnostic] = []

    def _s(self, meta: object) -> A.Span:
        return _span(meta, self.file)

    def _number(self, tok: Token) -> float:
        return float(tok)

    @v_args(meta=True)
    def start(self, meta, items):
        return A.RulesFile(span=self._s(meta), file=self.file, items=tuple(items))

    @v_args(meta=True)
    def domain_decl(self, meta, ch):
        return A.DomainName(span=self._s(meta), name=str(ch[0]))

    @v_args(meta=True)
    def problem_decl(self, meta, ch):
        return A.ProblemName(span=self._s(meta), name=str(ch[0]))

    @v_args(meta=True)
    def include(self, meta, ch):
        return A.Include(span=self._s(meta), path=str(ch[0])[1:-1])

    @v_args(meta=True)
    def types_block(self, meta, ch):
        return A.TypesBlock(span=self._s(meta), types=tuple(t for group in ch for t in group))

    def type_decl(self, ch):
        *names, parent = ch
        return [
            A.TypeDecl(
                span=_span(n, self.file), name=str(n), parent=str(parent) if parent else None
            )
            for n in names
        ]

    @v_args(meta=True)
    def objects_block(self, meta, ch):
        return A.ObjectsBlock(span=self._s(meta), objects=tuple(o for group in ch for o in group))

    def object_decl(self, ch):
        *names, typ = ch
        return [A.ObjectDecl(span=_span(n, self.file), name=str(n), type=str(typ)) for n in names]

    @v_args(meta=True)
    def predicates_block(self, meta, ch):
        return A.PredicatesBlock(span=self._s(meta), kind="predicates", predicates=tuple(ch))

    @v_args(meta=True)
    def activities_block(self, meta, ch):
        preds = tuple(p.model_copy(update={"activity": True}) for p in ch)
        return A.PredicatesBlock(span=self._s(meta), kind="activities", predicates=preds)

    @v_args(meta=True)
    def signature(self, meta, ch):
        return A.PredicateDecl(
            span=self._s(meta), name=str(ch[0]), arg_types=tuple(str(t) for t in ch[1:])
        )

    @v_args(meta=True)
    def options_block(self, meta, ch):
        return A.OptionsBlock(span=self._s(meta), settings=tuple(ch))

    @v_args(meta=True)
    def rewards_block(self, meta, ch):
        settings = tuple(c for c in ch if isinstance(c, A.Setting))
        terms = tuple(c for c in ch if isinstance(c, A.RewardTerm))
        return A.RewardsBlock(span=self._s(meta), settings=settings, terms=terms)

    @v_args(meta=True)
    def setting(self, meta, ch):
        return A.Setting(span=self._s(meta), name=str(ch[0]), value=ch[1])

    def number(self, ch):
        return self._number(ch[0])

    def word(self, ch):
        return str(ch[0])

    @v_args(meta=True)
    def reward_term(self, meta, ch):
        return A.RewardTerm(span=self._s(meta), value=self._number(ch[0]), condition=ch[1])

    @v_args(meta=True)
    def decision_rule(self, meta, ch):
        body = ch[1]
        rule = A.Rule(span=self._s(meta), kind="decision", name=str(ch[0]), **body)
        return A.RuleItem(span=rule.span, rule=rule)

    @v_args(meta=True)
    def world_rule(self, meta, ch):
        name, body = ch
        rule = A.Rule(span=self._s(meta), kind="world", name=str(name) if name else None, **body)
        return A.RuleItem(span=rule.span, rule=rule)

    def rule_body(self, ch):
        variables, pre, *rest = ch
        probs = rest[-1] if rest and (rest[-1] is None or isinstance(rest[-1], tuple)) else None
        outcomes = [r for r in rest if isinstance(r, A.Outcome)]
        return {
            "variables": variables or (),
            "preconditions": pre[1],
            "outcomes": tuple(outcomes),
            "probabilities": probs,
        }

    @v_args(meta=True)
    def outcome(self, meta, ch):
        return A.Outcome(span=self._s(meta), literals=ch[0][1])

    def probabilities(self, ch):
        return tuple(self._number(t) for t in ch)

    def variables(self, ch):
        return tuple(v for v in ch if v is not None)

    @v_args(meta=True)
    def variable(self, meta, ch):
        name, typ = ch
        return A.Variable(span=self._s(meta), name=str(name), type=str(typ) if typ else None)

    @v_args(meta=True)
    def start_block(self, meta, ch):
        return A.StartBlock(span=self._s(meta), literals=ch[0][1])

    @v_args(meta=True)
    def goal_block(self, meta, ch):
        return A.GoalBlock(span=self._s(meta), literals=ch[0][1])

    @v_args(meta=True)
    def deadend_block(self, meta, ch):
        name, body = ch
        cond = body.model_copy(update={"name": str(name) if name else None})
        return A.DeadEndBlock(span=self._s(meta), condition=cond)

    @v_args(meta=True)
    def condition_body(self, meta, ch):
        variables, lits = ch
        return A.Condition(span=self._s(meta), variables=variables or (), literals=lits[1])

    @v_args(meta=True)
    def literal_set(self, meta, ch):
        return ("set", tuple(ch))

    @v_args(meta=True)
    def literal(self, meta, ch):
        *words, neg, dur = ch
        head = str(words[0])
        args = tuple(str(w) for w in words[1:])
        terminate = head == A.TERMINATE
        if terminate:
            if not args:
                self.problems.append(
                    error(
                        "RP013",
                        "`(Terminate)` names no activity",
                        self._s(meta),
                        "write `(Terminate activity args...)`, e.g. `(Terminate grasping X Y)`",
                    )
                )
                head, args = A.TERMINATE, ()
            else:
                head, args = args[0], args[1:]
        # The most numerous node, built from already-typed values: skip validation.
        return A.Literal.model_construct(
            span=self._s(meta),
            predicate=head,
            args=args,
            negated=neg is not None,
            duration=dur,
            terminate=terminate,
        )

    def duration(self, ch):
        return ch[0] if isinstance(ch[0], A.Duration) else self._number(ch[0])

    @v_args(meta=True)
    def distribution(self, meta, ch):
        name, *numbers, probs = ch
        return A.Duration(
            span=self._s(meta),
            family=str(name),
            args=tuple(self._number(t) for t in numbers),
            probabilities=probs,
        )

    def dist_probabilities(self, ch):
        return tuple(self._number(t) for t in ch)


def _describe_token(tok: Token | None) -> str:
    if tok is None or tok.type == "$END":
        return "the end of the file"
    text = str(tok)
    if len(text) > 30:
        text = text[:30] + "..."
    return f"`{text}`"


# The words that start a top-level item (the language server completes them too).
ITEM_KEYWORDS = (
    "domain",
    "problem",
    "include",
    "types",
    "objects",
    "predicates",
    "activities",
    "options",
    "rewards",
    "DecisionRule",
    "Rule",
    "start",
    "goal",
    "deadend",
)


def _expected_words(expected: set[str] | frozenset[str]) -> str:
    p = parser()
    item_terminals = {t.name for t in p.terminals if t.pattern.value in ITEM_KEYWORDS}
    if len(item_terminals & set(expected)) >= 5:
        # Between items: listing fourteen keywords helps nobody.
        rest = set(expected) - item_terminals
        words = "a new section such as `domain`, `types`, `predicates`, `DecisionRule`, `Rule`"
        return words + (f", or {_expected_words(rest)}" if rest else "")
    words = []
    for name in sorted(expected):
        if name in _TERMINAL_WORDS:
            words.append(_TERMINAL_WORDS[name])
            continue
        try:
            pattern = p.get_terminal(name).pattern
            value = pattern.value
        except (KeyError, AttributeError):
            value = name
        if getattr(pattern, "type", "") == "str":
            words.append(f"`{value}`")
        else:
            words.append(name.lower())
    # Descriptions ("a name") read better after the literal tokens ("`)`").
    words = sorted(set(words), key=lambda w: (not w.startswith("`"), w))
    if len(words) > 8:
        return ", ".join(words[:8]) + " or another item"
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " or " + words[-1]


_SYNTAX_HINTS = {
    "RPAR": "a literal is closed with `)`; check for a missing bracket just before this point",
    "RBRACE": "a block is closed with `}`; check for a missing brace before this point",
}


def _syntax_diagnostic(exc: UnexpectedInput, file: str, text: str) -> Diagnostic:
    line = getattr(exc, "line", 0) or 0
    col = getattr(exc, "column", 0) or 0
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        found = _describe_token(tok)
        expected = _expected_words(exc.expected)
        end_col = col + max(1, len(str(tok))) if tok is not None and tok.type != "$END" else col + 1
        if tok is not None and tok.type == "$END":
            line, col = _end_position(text)
            end_col = col + 1
            code = "RP012"
            msg = f"the file ended too early: expected {expected}"
            hint = "a block or literal is not closed; count the `{`/`}` and `(`/`)` pairs"
        else:
            code = "RP010"
            msg = f"expected {expected}, found {found}"
            hint = next(
                (h for k, h in _SYNTAX_HINTS.items() if k in exc.expected),
                "see docs/language.md for the shape of each section",
            )
            if tok is not None and "RBRACE" in exc.expected and tok.column == 1:
                # A section keyword at the start of a line while a block is open: the
                # culprit is the item above, which was never closed.
                opened = _open_item_line(text, tok.start_pos or 0)
                if opened:
                    hint = f"the item that starts at line {opened} is not closed with `}}`"
        span = A.Span(file=file, line=line, column=col, end_line=line, end_column=end_col)
        return error(code, msg, span, hint)
    if isinstance(exc, UnexpectedCharacters):
        ch = text[exc.pos_in_stream] if 0 <= exc.pos_in_stream < len(text) else "?"
        span = A.Span(file=file, line=line, column=col, end_line=line, end_column=col + 1)
        allowed = _expected_words(exc.allowed) if exc.allowed else "a name or a bracket"
        return error(
            "RP011",
            f"unexpected character {ch!r}: expected {allowed}",
            span,
            "names use letters, digits, `_` and `-` and start with a letter or `_`; "
            "comments start with `#`",
        )
    if isinstance(exc, UnexpectedEOF):
        line, col = _end_position(text)
        span = A.Span(file=file, line=line, column=col, end_line=line, end_column=col + 1)
        return error("RP012", "the file ended too early", span, "a block is not closed")
    span = A.Span(file=file, line=line, column=col, end_line=line, end_column=col + 1)
    return error("RP010", f"syntax error: {exc}", span)


def _open_item_line(text: str, offset: int) -> int | None:
    starts = [m.start() for m in _ITEM_START.finditer(text, 0, offset)]
    return text.count("\n", 0, starts[-1]) + 1 if starts else None


def _end_position(text: str) -> tuple[int, int]:
    lines = text.split("\n")
    return len(lines), len(lines[-1]) + 1


# Lines that start a top-level item: where the parser resumes after a syntax error.
_ITEM_START = re.compile(
    r"^(domain|problem|include|types|objects|predicates|activities|options|rewards"
    r"|DecisionRule|Rule|start|goal|deadend)\b",
    re.MULTILINE,
)
MAX_SYNTAX_ERRORS = 20


def _error_offset(exc: UnexpectedInput, text: str) -> int | None:
    """Where in ``text`` the parser gave up, or None at the end of the file."""
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        if tok is None or tok.type == "$END" or tok.start_pos is None:
            return None
        return int(tok.start_pos)
    if isinstance(exc, UnexpectedCharacters):
        return int(exc.pos_in_stream)
    return None


def _skip_region(text: str, offset: int) -> tuple[int, int] | None:
    """The broken item around ``offset``: from the last item start before it to the next
    item start at or after it (an error *at* an item keyword blames the item before)."""
    starts = [m.start() for m in _ITEM_START.finditer(text)]
    before = [s for s in starts if s < offset]
    after = [s for s in starts if s >= offset]
    lo = before[-1] if before else 0
    hi = after[0] if after else None
    if hi is None:
        return None
    if hi <= lo:
        later = [s for s in starts if s > offset]
        if not later:
            return None
        hi = later[0]
    return lo, hi


def _blank(text: str, lo: int, hi: int) -> str:
    """Replace text[lo:hi] by spaces, keeping newlines so every position stays put."""
    return text[:lo] + re.sub(r"[^\n]", " ", text[lo:hi]) + text[hi:]


def _parse_tree(text: str, file: str) -> Tree:
    """Parse, recovering at the next top-level item after each syntax error, so a file
    with several broken items reports each of them in one run."""
    diagnostics: list[Diagnostic] = []
    current = text
    last_offset = -1
    while True:
        try:
            tree = parser().parse(current)
        except UnexpectedInput as exc:
            diag = _syntax_diagnostic(exc, file, current)
            offset = _error_offset(exc, current)
            # A repeat of an earlier position means recovery is not making progress.
            if offset is None or offset > last_offset:
                diagnostics.append(diag)
            if offset is None or offset <= last_offset or len(diagnostics) >= MAX_SYNTAX_ERRORS:
                break
            region = _skip_region(current, offset)
            if region is None:
                break
            last_offset = offset
            current = _blank(current, *region)
            continue
        if not diagnostics:
            return tree
        break
    raise RulesError(diagnostics)


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while a tree is built: parsing allocates
    millions of small acyclic objects, and the collector's full passes over the growing
    heap made large files parse in superlinear time (17x per 10x rules instead of 8x)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def parse_rules_file(text: str, file: str = "<string>") -> A.RulesFile:
    """Parse one file's text into a :class:`RulesFile` (syntax only; includes unresolved).

    Raises :class:`RulesError` with diagnostics RP002/RP003/RP004/RP010/RP011/RP012/RP013.
    """
    if len(text) > MAX_SOURCE_BYTES:
        raise RulesError(
            [
                error(
                    "RP003",
                    f"file is too large to be a rules file ({len(text) / 2**20:.1f} MiB, "
                    f"limit {MAX_SOURCE_BYTES // 2**20} MiB)",
                    A.Span(file=file),
                    "generate a smaller instance, or split it with `include`",
                )
            ]
        )
    if "\x00" in text:
        pos = text.index("\x00")
        line = text.count("\n", 0, pos) + 1
        col = pos - (text.rfind("\n", 0, pos) + 1) + 1
        raise RulesError(
            [
                error(
                    "RP002",
                    "the file contains NUL bytes: it looks like a binary file, not a rules file",
                    A.Span(file=file, line=line, column=col, end_line=line, end_column=col + 1),
                    "pass the .rules text file",
                )
            ]
        )
    with gc_paused():
        tree = _parse_tree(text, file)
        transformer = _ToAst(file)
        result = transformer.transform(tree)
        del tree  # free the Lark tree's millions of objects while the collector sleeps
    if transformer.problems:
        raise RulesError(transformer.problems)
    assert isinstance(result, A.RulesFile)
    if not result.items:
        raise RulesError(
            [
                error(
                    "RP004",
                    "the file is empty: it declares nothing",
                    A.Span(file=file, line=1, column=1, end_line=1, end_column=1),
                    "start with `domain NAME`; docs/tutorial.md walks through a first domain",
                )
            ]
        )
    return result


def tree_of(text: str) -> Tree:
    """The raw Lark tree (for debugging and the grammar's own tests)."""
    return parser().parse(text)
