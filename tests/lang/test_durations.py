"""Random durations in the language: parsing, every diagnostic with its file:line:col,
`relplan fmt` round trips, and fuzzed distribution syntax (diagnostics, never a crash)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from testsupport import edit_kit, marked

from relplan.lang import ast as A
from relplan.lang import load_text
from relplan.lang.diagnostics import Diagnostic, RulesError
from relplan.lang.format import format_text
from relplan.lang.parse import parse_rules_file

FIXED = "{ (taking X Y)=1.0 (free X)! }"


def _edit(old: str, new: str) -> str:
    return edit_kit((old, new))


def _found(diags: list[Diagnostic], code: str) -> list[tuple[int, int]]:
    return [(d.span.line, d.span.column) for d in diags if d.code == code]


def _with(duration: str) -> str:
    """BASE with the take rule's duration replaced; `@@` marks the expected position."""
    return _edit(FIXED, "{ (taking X Y)=" + duration + " (free X)! }")


def test_each_family_parses_into_a_duration_node() -> None:
    text = _with("discrete(1.0 2.0 3.0 p=[.5 .3 .2])").replace(
        "start { (free A) (free B) }",
        "start { (free A) (free B) (taking B T)=uniform(1.0 3.0) }",
    )
    result = load_text(text, "kit.rules")
    assert result.ok, [d.headline() for d in result.diagnostics]
    lit = result.domain.decision_rules[0].outcomes[0].literals[0]
    want = A.Duration(family="discrete", args=(1.0, 2.0, 3.0), probabilities=(0.5, 0.3, 0.2))
    assert A.structure(lit.duration) == A.structure(want)
    assert str(lit) == "(taking X Y)=discrete(1.0 2.0 3.0 p=[.5 .3 .2])"
    start = [s for s in result.domain.start if s.duration is not None]
    assert str(start[0].duration) == "uniform(1.0 3.0)"
    # the span of the distribution starts at its family name (col 18 of line 17)
    assert (lit.duration.span.line, lit.duration.span.column) == (17, 18)


@pytest.mark.parametrize(
    "text",
    [
        "discrete(1.0 2.0 3.0)",  # no p: equal odds
        "discrete(2.5)",
        "uniform(0.5 4.0)",
        "exponential(2.0)",
    ],
)
def test_valid_distributions_have_no_diagnostics(text: str) -> None:
    result = load_text(_with(text), "kit.rules")
    assert result.ok and result.diagnostics == [], [d.headline() for d in result.diagnostics]


# code -> the duration text with `@@` at the expected column (all on line 17)
CASES = {
    "unknown family": ("RP212", "@@gamma(2.0 1.0)", "the families are"),
    "misspelt family": ("RP212", "@@unifrom(1.0 2.0)", "did you mean `uniform`"),
    "p on uniform": ("RP213", "@@uniform(1.0 2.0 p=[1])", "only `discrete`"),
    "uniform arity": ("RP213", "@@uniform(1.0)", "takes 2 number(s)"),
    "exponential arity": ("RP213", "@@exponential(1.0 2.0)", "takes 1 number(s)"),
    "uniform low>=high": ("RP213", "@@uniform(3.0 1.0)", "low < high"),
    "empty support": ("RP214", "@@discrete()", "empty support"),
    "empty support with p": ("RP214", "@@discrete(p=[])", "empty support"),
    "zero length": ("RP204", "@@discrete(0 1.0 p=[.5 .5])", "length 0"),
    "negative parameter": ("RP204", "@@exponential(-2.0)", "parameter `mean` -2"),
    "infinite parameter": ("RP204", "@@uniform(1.0 1e999)", "parameter `high`"),
    "p sum": ("RP202", "@@discrete(1.0 2.0 p=[.5 .4])", "sum to 0.9, not 1"),
    "p outside": ("RP201", "@@discrete(1.0 2.0 p=[1.5 -.5])", "outside [0, 1]"),
    "p count": ("RP203", "@@discrete(1.0 2.0 p=[1])", "2 length(s) but 1 probabilities"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_duration_diagnostic_has_its_position(case: str) -> None:
    code, duration, words = CASES[case]
    text, line, col = marked(_with(duration))
    result = load_text(text, "kit.rules")
    assert not result.ok
    assert (line, col) == (17, 18)
    assert (line, col) in _found(result.diagnostics, code), [
        d.headline() for d in result.diagnostics
    ]
    diag = next(d for d in result.diagnostics if d.code == code)
    assert diag.span.file == "kit.rules"
    assert words in diag.message + " " + (diag.hint or ""), diag.headline()
    assert diag.hint


def test_a_distribution_in_a_precondition_is_rp207() -> None:
    text, line, col = marked(
        _edit(
            "{ (free X) (has X Y)! (taking X Y)! }",
            "{ (free X) (has X Y)! @@(taking X Y)=uniform(1.0 2.0) }",
        )
    )
    result = load_text(text, "kit.rules")
    assert (line, col) in _found(result.diagnostics, "RP207")
    assert "uniform(1.0 2.0)" in next(d for d in result.diagnostics if d.code == "RP207").message


@pytest.mark.parametrize(
    "duration",
    [
        "discrete(1.0 2.0 3.0 p=[.5 .3 .2])",
        "discrete(1 2.5)",
        "uniform(1 3)",
        "exponential(.5)",
        "exponential(1e-3)",
    ],
)
def test_fmt_round_trips_with_comments(duration: str) -> None:
    text = _with(duration).replace(
        FIXED.replace("=1.0", "=" + duration),
        "{ (taking X Y)=" + duration + " (free X)! }   # how long a take lasts",
    )
    once = format_text(text)
    assert "# how long a take lasts" in once
    assert format_text(once) == once
    a = parse_rules_file(text, "kit.rules")
    b = parse_rules_file(once, "kit.rules")
    assert A.structure(a) == A.structure(b)


def test_fmt_spells_durations_canonically() -> None:
    once = format_text(_with("discrete( 1  2.50 p=[ 0.5 .5 ] )"))
    assert "(taking X Y)=discrete(1.0 2.5 p=[.5 .5])" in once


# Fuzz the text between `=` and the end of the literal with the characters a distribution
# is made of: the loader must answer with diagnostics, never raise anything else.
_ALPHABET = st.sampled_from(
    [
        "discrete",
        "uniform",
        "exponential",
        "gamma",
        "p",
        "=",
        "(",
        ")",
        "[",
        "]",
        " ",
        "1.0",
        "-2",
        "0",
        ".5",
        "1e999",
        "x",
        ",",
        "#",
    ]
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_ALPHABET, max_size=12).map("".join))
def test_fuzzed_distribution_syntax_gives_diagnostics(tail: str) -> None:
    text = _with(tail)
    try:
        result = load_text(text, "kit.rules")
    except RulesError as exc:  # pragma: no cover - load_text reports, never raises
        pytest.fail(f"load_text raised: {exc}")
    for d in result.diagnostics:
        assert d.code.startswith("RP") and d.span.file == "kit.rules"
        assert d.span.line >= 1
    if result.ok:  # then it round-trips through fmt
        assert format_text(format_text(text)) == format_text(text)
