"""The formatter: canonical text, same AST back (spans aside), comments kept, idempotent."""

from __future__ import annotations

import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from relplan.lang import ast as A
from relplan.lang.ast import structure
from relplan.lang.format import comments_of, format_file, format_text
from relplan.lang.parse import parse_rules_file

ROOT = Path(__file__).resolve().parents[2]
DOMAIN_FILES = sorted((ROOT / "domains").rglob("*.rules"))

# --- every file in domains/ -------------------------------------------------------------


@pytest.mark.parametrize("path", DOMAIN_FILES, ids=lambda p: p.name)
def test_domain_files_are_formatted(path: Path) -> None:
    text = path.read_text("utf-8")
    assert format_text(text, str(path)) == text


@pytest.mark.parametrize("path", DOMAIN_FILES, ids=lambda p: p.name)
def test_domain_files_round_trip_without_source(path: Path) -> None:
    """Formatting the bare AST (no comments, no source layout) parses back to it."""
    rf = parse_rules_file(path.read_text("utf-8"), "f.rules")
    again = parse_rules_file(format_file(rf), "f.rules")
    assert structure(again) == structure(rf)


def test_toolbox_is_the_house_style() -> None:
    text = (ROOT / "domains" / "toolbox.rules").read_text("utf-8")
    assert format_text(text) == text


# --- layout rules -------------------------------------------------------------------------

MESSY = """\
# header
domain   d   # the name
types {
  agent
  tool
}
objects { A , B: agent
  # tools
  T : tool }
predicates { (free agent) (has agent tool) }
options { discount = 0.950 horizon=10 wait = on }
DecisionRule take {   # take it
  X: agent, Y: tool
  { (free X)
    # between literals
    (has X Y)! }
  { (has X Y) (free X)! }   # effect
  { }
  p=[0.75 0.25]
  # end of rule
}
start {
  (free A) (free B)
}
goal { (has A T) }
# trailing file comment
"""

MESSY_FORMATTED = """\
# header
domain d   # the name

types { agent, tool }

objects {
  A, B : agent
  # tools
  T : tool
}

predicates {
  (free agent)
  (has agent tool)
}

options {
  discount = 0.95
  horizon = 10
  wait = on
}

DecisionRule take {   # take it
  X: agent, Y: tool
  { (free X)
    # between literals
    (has X Y)! }
  { (has X Y) (free X)! }   # effect
  { }
  p=[.75 .25]
  # end of rule
}

start {
  (free A) (free B)
}

goal { (has A T) }
# trailing file comment
"""


def test_messy_file_formats_to_the_house_style() -> None:
    assert format_text(MESSY) == MESSY_FORMATTED
    assert format_text(MESSY_FORMATTED) == MESSY_FORMATTED
    assert comments_of(MESSY_FORMATTED) == comments_of(MESSY)


def test_two_trailing_comments_on_a_merged_line_are_both_kept() -> None:
    text = "domain d\ntypes {\n  agent   # who\n  tool    # what\n}\n"
    out = format_text(text)
    assert comments_of(out) == ["# who", "# what"]
    assert format_text(out) == out


def test_header_lines_keep_their_spacing() -> None:
    """`domain`/`problem`/`include` lines in a row keep the source's blank lines."""
    text = 'problem p\ninclude "a.rules"\n\n\ninclude "b.rules"\ntypes { t }\n'
    assert format_text(text) == 'problem p\ninclude "a.rules"\n\ninclude "b.rules"\n\ntypes { t }\n'
    rf = parse_rules_file(text)
    assert format_file(rf).startswith('problem p\ninclude "a.rules"\ninclude "b.rules"\n\n')


def test_long_literal_sets_wrap_without_source() -> None:
    lits = tuple(A.Literal(predicate="on", args=(f"B{i}", f"B{i + 1}")) for i in range(30))
    rf = A.RulesFile(items=(A.StartBlock(literals=lits),))
    out = format_file(rf)
    assert all(len(line) <= 100 for line in out.splitlines())
    assert out.splitlines()[1].startswith("  (on ")
    assert structure(parse_rules_file(out)) == structure(rf)


def test_numbers_keep_the_thesis_spelling() -> None:
    text = (
        "Rule { { (a) } { (b)=2 } { (c)=0.5 } { } p=[0.5 0.25 0.25] }\nrewards { goal = 100.0 }\n"
    )
    out = format_text(text)
    assert "(b)=2.0" in out and "(c)=0.5" in out and "p=[.5 .25 .25]" in out
    assert "goal = 100" in out


# --- generated ASTs -------------------------------------------------------------------------

KEYWORDS = {
    "domain", "problem", "include", "types", "objects", "predicates", "activities",
    "options", "rewards", "DecisionRule", "Rule", "start", "goal", "deadend", "reward",
    "p", "Terminate", "ANY",
}  # fmt: skip

names = st.builds(
    lambda a, b: a + b,
    st.sampled_from(string.ascii_letters + "_"),
    st.text(string.ascii_letters + string.digits + "_-", max_size=5),
).filter(lambda s: s not in KEYWORDS)
numbers = st.floats(allow_nan=False, width=64)
small = dict(max_size=3)


@st.composite
def literals(draw: st.DrawFn) -> A.Literal:
    terminate = draw(st.booleans())
    args = draw(st.lists(st.one_of(names, st.just("ANY")), **small))
    return A.Literal(
        predicate=draw(names),
        args=tuple(args),
        negated=draw(st.booleans()),
        duration=draw(st.none() | numbers),
        terminate=terminate,
    )


lit_tuples = st.lists(literals(), max_size=4).map(tuple)
variables = st.lists(st.builds(A.Variable, name=names, type=st.none() | names), **small).map(tuple)
conditions = st.builds(A.Condition, variables=variables, literals=lit_tuples)


@st.composite
def rules(draw: st.DrawFn) -> A.Rule:
    kind = draw(st.sampled_from(["decision", "world"]))
    name = draw(names) if kind == "decision" else draw(st.none() | names)
    outcomes = draw(st.lists(st.builds(A.Outcome, literals=lit_tuples), min_size=1, max_size=3))
    probs = draw(st.none() | st.lists(numbers, max_size=3).map(tuple))
    return A.Rule(
        kind=kind,
        name=name,
        variables=draw(variables),
        preconditions=draw(lit_tuples),
        outcomes=tuple(outcomes),
        probabilities=probs,
    )


settings_ = st.builds(A.Setting, name=names, value=st.one_of(numbers, names))


@st.composite
def predicate_blocks(draw: st.DrawFn) -> A.PredicatesBlock:
    kind = draw(st.sampled_from(["predicates", "activities"]))
    sigs = draw(
        st.lists(
            st.builds(
                A.PredicateDecl,
                name=names,
                arg_types=st.lists(names, **small).map(tuple),
                activity=st.just(kind == "activities"),
            ),
            max_size=4,
        )
    )
    return A.PredicatesBlock(kind=kind, predicates=tuple(sigs))


paths = st.text(
    st.characters(blacklist_characters='"\n\r\x00', blacklist_categories=("Cs",)), max_size=12
)
items = st.one_of(
    st.builds(A.DomainName, name=names),
    st.builds(A.ProblemName, name=names),
    st.builds(A.Include, path=paths),
    st.builds(
        A.TypesBlock,
        types=st.lists(st.builds(A.TypeDecl, name=names, parent=st.none() | names)).map(tuple),
    ),
    st.builds(
        A.ObjectsBlock,
        objects=st.lists(st.builds(A.ObjectDecl, name=names, type=names), max_size=6).map(tuple),
    ),
    predicate_blocks(),
    st.builds(A.OptionsBlock, settings=st.lists(settings_, max_size=4).map(tuple)),
    st.builds(
        A.RewardsBlock,
        settings=st.lists(settings_, **small).map(tuple),
        terms=st.lists(st.builds(A.RewardTerm, value=numbers, condition=conditions), **small).map(
            tuple
        ),
    ),
    rules().map(lambda r: A.RuleItem(rule=r)),
    st.builds(A.StartBlock, literals=lit_tuples),
    st.builds(A.GoalBlock, literals=lit_tuples),
    st.builds(
        A.DeadEndBlock,
        condition=st.builds(
            A.Condition, name=st.none() | names, variables=variables, literals=lit_tuples
        ),
    ),
)
rules_files = st.builds(
    A.RulesFile, file=st.just("gen.rules"), items=st.lists(items, min_size=1, max_size=6).map(tuple)
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rules_files)
def test_generated_asts_round_trip(rf: A.RulesFile) -> None:
    text = format_file(rf)
    parsed = parse_rules_file(text, "gen.rules")
    assert structure(parsed) == structure(rf)
    # With its own source as layout, the text is a fixed point.
    assert format_text(text, "gen.rules") == text


# --- comments anywhere -----------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(DOMAIN_FILES),
    st.lists(st.tuples(st.integers(0, 10**6), st.booleans()), min_size=1, max_size=6),
)
def test_comments_inserted_anywhere_are_kept(path: Path, spots: list[tuple[int, bool]]) -> None:
    """Comments added at random line ends or on lines of their own survive formatting,
    in order, without changing the AST; a second run changes nothing."""
    lines = path.read_text("utf-8").split("\n")
    for k, (where, own_line) in enumerate(spots):
        i = where % len(lines)
        if own_line:
            lines.insert(i, f"# note {k}")
        elif "#" not in lines[i] and lines[i].strip():
            lines[i] += f"  # note {k}"
    text = "\n".join(lines)
    out = format_text(text)
    assert comments_of(out) == comments_of(text)
    assert structure(parse_rules_file(out)) == structure(parse_rules_file(text))
    assert format_text(out) == out
