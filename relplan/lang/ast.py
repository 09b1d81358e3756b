"""Typed AST of the .rules language.

Every node is a frozen pydantic model that carries the source span it came from.
Spans take part in neither formatting nor structural comparison: use
:func:`structure` to compare two trees "spans aside".

Two levels exist:

* :class:`RulesFile` -- one file as written, items in source order, includes
  unresolved. The formatter works on this level.
* :class:`Domain` -- the merged, include-resolved task description that the
  checker validates and the grounder consumes.
"""

from __future__ import annotations

from typing import Any
from typing import Literal as Lit

from pydantic import BaseModel, ConfigDict, Field

TERMINATE = "Terminate"
WILDCARD = "ANY"
ROOT_TYPE = "thing"


class Span(BaseModel):
    """A region of a source file; lines and columns are 1-based, end exclusive."""

    model_config = ConfigDict(frozen=True)

    file: str = "<string>"
    line: int = 0
    column: int = 0
    end_line: int = 0
    end_column: int = 0

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


NO_SPAN = Span()


class Node(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    span: Span = Field(default=NO_SPAN, repr=False)


class Duration(Node):
    """A random duration as written: `discrete(1.0 2.0 p=[.5 .5])`, `uniform(1.0 3.0)`,
    `exponential(2.0)`. ``family`` is any name (the checker reports an unknown one) and
    ``args`` its numbers in order; ``probabilities`` is the discrete family's `p=[...]`."""

    family: str
    args: tuple[float, ...] = ()
    probabilities: tuple[float, ...] | None = None

    def __str__(self) -> str:
        words = [format_duration(a) for a in self.args]
        if self.probabilities is not None:
            words.append("p=[" + " ".join(format_probability(p) for p in self.probabilities) + "]")
        return f"{self.family}({' '.join(words)})"


class Literal(Node):
    """`(pred a b)`, `(pred a b)!`, `(act a b)=1.0`, `(act a b)=uniform(1.0 3.0)` or
    `(Terminate act a b)`.

    For a Terminate literal, ``predicate`` is the activity name and ``terminate`` is true.
    ``duration`` is a fixed length (a float) or a random one (a :class:`Duration`).
    """

    predicate: str
    args: tuple[str, ...] = ()
    negated: bool = False
    duration: float | Duration | None = None
    terminate: bool = False

    def __str__(self) -> str:
        head = f"{TERMINATE} {self.predicate}" if self.terminate else self.predicate
        inner = " ".join((head, *self.args))
        text = f"({inner})"
        if self.negated:
            text += "!"
        if isinstance(self.duration, Duration):
            text += f"={self.duration}"
        elif self.duration is not None:
            text += f"={format_duration(self.duration)}"
        return text


class Variable(Node):
    name: str
    type: str | None = None


class Outcome(Node):
    literals: tuple[Literal, ...] = ()


class Rule(Node):
    """A decision rule (an agent's choice) or a world rule (fires by forward chaining)."""

    kind: Lit["decision", "world"]
    name: str | None = None
    variables: tuple[Variable, ...] = ()
    preconditions: tuple[Literal, ...] = ()
    outcomes: tuple[Outcome, ...] = ()
    probabilities: tuple[float, ...] | None = None

    def outcome_probabilities(self) -> tuple[float, ...]:
        """The probabilities of the outcomes; one outcome without `p=` has probability 1."""
        if self.probabilities is not None:
            return self.probabilities
        n = len(self.outcomes)
        return tuple(1.0 / n for _ in range(n)) if n else ()


class Condition(Node):
    """An existential conjunction: variables (pairwise distinct) and literals."""

    name: str | None = None
    variables: tuple[Variable, ...] = ()
    literals: tuple[Literal, ...] = ()


class TypeDecl(Node):
    name: str
    parent: str | None = None


class ObjectDecl(Node):
    name: str
    type: str


class PredicateDecl(Node):
    name: str
    arg_types: tuple[str, ...] = ()
    activity: bool = False


class Setting(Node):
    name: str
    value: float | str


class RewardTerm(Node):
    value: float
    condition: Condition


# --- file-level items, in source order ------------------------------------------------


class DomainName(Node):
    kind: Lit["domain"] = "domain"
    name: str


class ProblemName(Node):
    kind: Lit["problem"] = "problem"
    name: str


class Include(Node):
    kind: Lit["include"] = "include"
    path: str


class TypesBlock(Node):
    kind: Lit["types"] = "types"
    types: tuple[TypeDecl, ...] = ()


class ObjectsBlock(Node):
    kind: Lit["objects"] = "objects"
    objects: tuple[ObjectDecl, ...] = ()


class PredicatesBlock(Node):
    kind: Lit["predicates", "activities"] = "predicates"
    predicates: tuple[PredicateDecl, ...] = ()


class OptionsBlock(Node):
    kind: Lit["options"] = "options"
    settings: tuple[Setting, ...] = ()


class RewardsBlock(Node):
    kind: Lit["rewards"] = "rewards"
    settings: tuple[Setting, ...] = ()
    terms: tuple[RewardTerm, ...] = ()


class RuleItem(Node):
    kind: Lit["rule"] = "rule"
    rule: Rule


class StartBlock(Node):
    kind: Lit["start"] = "start"
    literals: tuple[Literal, ...] = ()


class GoalBlock(Node):
    kind: Lit["goal"] = "goal"
    literals: tuple[Literal, ...] = ()


class DeadEndBlock(Node):
    kind: Lit["deadend"] = "deadend"
    condition: Condition


Item = (
    DomainName
    | ProblemName
    | Include
    | TypesBlock
    | ObjectsBlock
    | PredicatesBlock
    | OptionsBlock
    | RewardsBlock
    | RuleItem
    | StartBlock
    | GoalBlock
    | DeadEndBlock
)


class RulesFile(Node):
    """One source file as written."""

    file: str = "<string>"
    items: tuple[Item, ...] = ()


# --- the merged task description -------------------------------------------------------


class Domain(Node):
    """A whole task: the file and everything it includes, merged in include order."""

    name: str
    problem: str | None = None
    files: tuple[str, ...] = ()
    types: tuple[TypeDecl, ...] = ()
    objects: tuple[ObjectDecl, ...] = ()
    predicates: tuple[PredicateDecl, ...] = ()
    decision_rules: tuple[Rule, ...] = ()
    world_rules: tuple[Rule, ...] = ()
    start: tuple[Literal, ...] = ()
    goal: tuple[Literal, ...] = ()
    deadends: tuple[Condition, ...] = ()
    options: tuple[Setting, ...] = ()
    rewards: tuple[Setting, ...] = ()
    reward_terms: tuple[RewardTerm, ...] = ()

    @property
    def activities(self) -> tuple[PredicateDecl, ...]:
        return tuple(p for p in self.predicates if p.activity)

    def predicate(self, name: str) -> PredicateDecl | None:
        for p in self.predicates:
            if p.name == name:
                return p
        return None


def format_number(x: float) -> str:
    """Shortest faithful decimal text of a number: `100`, `0.9`, `1e-06`."""
    x = float(x)
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def format_duration(x: float) -> str:
    """Durations keep the thesis's look: `=1.0`, `=2.5`."""
    x = float(x)
    return f"{int(x)}.0" if x.is_integer() and abs(x) < 1e15 else repr(x)


def format_probability(p: float) -> str:
    """Probabilities keep the thesis's spelling: `.9`, `.25`, `1`, `0`."""
    text = "1e999" if p == float("inf") else "-1e999" if p == float("-inf") else format_number(p)
    if text.startswith("0."):
        return text[1:]
    if text.startswith("-0."):
        return "-" + text[2:]
    return text


def structure(node: Any) -> Any:
    """A plain-data view of a node with every span removed, for comparing trees."""
    if isinstance(node, BaseModel):
        return {
            "__type__": type(node).__name__,
            **{k: structure(getattr(node, k)) for k in type(node).model_fields if k != "span"},
        }
    if isinstance(node, (tuple, list)):
        return [structure(x) for x in node]
    return node
