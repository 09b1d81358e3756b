"""The lints (RP4xx): each fires on a minimal example, at its line, and no shipped domain
warns. Each case edits the small valid `kit` domain of docs/diagnostics.md; `@@` marks the
line the warning must point at (removed before the text is checked)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from testsupport import KIT, edit_kit, marked
from typer.testing import CliRunner

from relplan.cli import app
from relplan.lint import lint_file, lint_text

ROOT = Path(__file__).resolve().parents[2]
LINT_CODES = ("RP401", "RP402", "RP403", "RP404", "RP405", "RP406", "RP407", "RP408")

BASE = KIT
_edit = edit_kit


CASES = {
    # The new user: the Terminate rule forgets to delete its trigger.
    "RP401": _edit(
        (
            "  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }",
            "@@  { (taking X Y)! (has X Y) (free X) }",
        )
    ),
    # The Terminate rule only covers agent A: (taking B T) starts but never ends.
    "RP402": _edit(
        ("activities { (taking agent tool) }", "@@activities { (taking agent tool) }"),
        (
            "  X: agent, Y: tool\n  { (Terminate taking X Y) }\n"
            "  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }",
            "  Y: tool\n  { (Terminate taking A Y) }\n"
            "  { (Terminate taking A Y)! (taking A Y)! (has A Y) (free A) }",
        ),
    ),
    # A static precondition the start state lacks.
    "RP403": _edit(
        ("  (has agent tool)\n", "  (has agent tool)\n  (sharp tool)\n"),
        (
            "Rule {",
            "@@DecisionRule cut {\n  X: agent, Y: tool\n  { (has X Y) (sharp Y) }\n"
            "  { (has X Y)! }\n}\nRule {",
        ),
    ),
    # A goal fact no rule adds (the effect only deletes it).
    "RP404": _edit(
        ("  (has agent tool)\n", "  (has agent tool)\n  (clean tool)\n"),
        ("{ (taking X Y)=1.0 (free X)! }", "{ (taking X Y)=1.0 (free X)! (clean Y)! }"),
        ("goal { (has A T) }", "goal { (has A T)\n@@(clean T) }"),
    ),
    # A decision whose one outcome re-adds its own precondition.
    "RP405": _edit(
        (
            "Rule {",
            "DecisionRule look {\n  X: agent\n  { (free X) }\n@@  { (free X) }\n}\nRule {",
        )
    ),
    # The Terminate rule forgets to end the activity: (taking X Y) stays.
    "RP407": _edit(
        (
            "  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }",
            "@@  { (Terminate taking X Y)! (has X Y) (free X) }",
        )
    ),
    # Two identical outcome sets, in another order.
    "RP406": _edit(
        (
            "  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }",
            "  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }\n"
            "@@  { (free X) (has X Y) (taking X Y)! (Terminate taking X Y)! }\n  p=[0.5 0.5]",
        )
    ),
    # An untyped variable narrowed to tools by (has X Y) is added as a `free` agent.
    "RP408": _edit(
        (
            "Rule {",
            "DecisionRule drop {\n  X: agent, Y\n  { (has X Y) }\n"
            "@@  { (has X Y)! (free Y) }\n}\nRule {",
        )
    ),
}


def test_the_base_domain_is_clean() -> None:
    result = lint_text(BASE, "kit.rules")
    assert result.ok and result.diagnostics == []


@pytest.mark.parametrize("code", LINT_CODES)
def test_each_lint_fires_on_a_minimal_example(code: str) -> None:
    text, line, _ = marked(CASES[code])
    result = lint_text(text, "kit.rules")
    assert result.ok, [d.headline() for d in result.errors]
    hits = [d for d in result.diagnostics if d.code == code]
    assert hits, [d.headline() for d in result.diagnostics]
    d = hits[0]
    assert not d.is_error and d.hint
    assert d.span.line == line, d.headline()
    others = {x.code for x in result.diagnostics if x.code in LINT_CODES} - {code}
    assert not others, [x.headline() for x in result.diagnostics]


def test_rp403_names_a_fact_nothing_adds() -> None:
    text = _edit(
        ("  (has agent tool)\n", "  (has agent tool)\n  (oiled tool)\n"),
        (
            "{ (free X) (has X Y)! (taking X Y)! }",
            "{ (free X) (oiled Y) (has X Y)! (taking X Y)! }",
        ),
        ("{ (taking X Y)=1.0 (free X)! }", "{ (taking X Y)=1.0 (free X)! (oiled Y)! }"),
    )
    (d,) = [d for d in lint_text(text).diagnostics if d.code == "RP403"]
    assert "(oiled Y) is a fact that no effect adds and the start state lacks" in d.message


def test_rp403_on_a_chain_that_never_starts() -> None:
    """`take` needs `(has X Y)`, which only the end of `take` adds: relaxed-unreachable."""
    text = _edit(("{ (free X) (has X Y)! (taking X Y)! }", "{ (free X) (has X Y) (taking X Y)! }"))
    codes = [d.code for d in lint_text(text).diagnostics]
    assert "RP403" in codes and "RP404" in codes  # and so the goal (has A T) is out of reach


def test_rp401_is_silent_with_a_wildcard_delete() -> None:
    text = _edit(("{ (Terminate taking X Y)! (taking", "{ (Terminate taking X ANY)! (taking"))
    assert [d.code for d in lint_text(text).diagnostics] == []


def test_rp408_names_an_ill_typed_fact_and_not_a_narrowed_one() -> None:
    """RP106 lets a variable whose type can meet the argument's through (`Y` untyped, or
    `Y: thing`, in `(free Y)`): right in a precondition, but an effect then adds facts
    of objects the predicate does not take."""
    text = CASES["RP408"].replace("@@", "")
    for variant in (text, text.replace("  X: agent, Y\n", "  X: agent, Y: thing\n")):
        (d,) = [d for d in lint_text(variant).diagnostics if d.code == "RP408"]
        assert d.message == (
            "decision rule `drop` adds (free T) (instance `drop A T`), but `free` takes "
            "`agent` there and `T` is `tool`: a fact outside the declared types, which no "
            "positive precondition matches (a negated one does)"
        )
        assert d.hint == "give `Y` the type `agent`, or a precondition that narrows it"
        assert (d.span.line, d.span.column) == (22, 16)  # the literal (free Y)
    # Y narrowed to agents by (free Y): every fact added is well typed
    lend = _edit(
        (
            "Rule {",
            "DecisionRule lend {\n  X: agent, Y\n  { (free X) (free Y) }\n"
            "  { (free X)! (has Y T) }\n}\nRule {",
        )
    )
    assert [d.code for d in lint_text(lend).diagnostics] == []


def test_lints_stay_out_of_a_file_with_errors() -> None:
    text = CASES["RP401"].replace("@@", "").replace("goal { (has A T) }", "goal { (hass A T) }")
    result = lint_text(text)
    assert [d.code for d in result.diagnostics] == ["RP101"]


def _shipped() -> list[Path]:
    return sorted((ROOT / "domains").rglob("*.rules"))


@pytest.mark.parametrize("path", _shipped(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_shipped_domain_warns(path: Path) -> None:
    result = lint_file(path)
    assert result.ok
    lints = [d.headline() for d in result.diagnostics if d.code in LINT_CODES]
    assert lints == []


def test_lints_are_fast_on_the_shipped_domains() -> None:
    """Not a timing assertion: a generous bound that only a pathological slowdown breaks
    (the measured figure is in docs/diagnostics.md and benchmarks/bench_lint.py)."""
    from relplan.lang import load_file
    from relplan.lint import lint_domain

    domains = [load_file(p).domain for p in _shipped()]
    t = time.perf_counter()
    for d in domains:
        assert d is not None
        lint_domain(d)
    assert time.perf_counter() - t < 10.0


def test_validate_prints_the_lint_and_exits_0(tmp_path: Path) -> None:
    f = tmp_path / "lift.rules"
    f.write_text(CASES["RP401"].replace("@@", ""))
    result = CliRunner().invoke(app, ["validate", str(f)], catch_exceptions=False)
    assert result.exit_code == 0
    assert f"{f}:22:3: warning RP401: " in result.stderr
    assert "hint: delete the trigger in this outcome: add `(Terminate taking X Y)!`" in (
        result.stderr
    )
    assert "1 warning(s)" in result.stdout
    quiet = CliRunner().invoke(app, ["validate", "--no-lint", str(f)], catch_exceptions=False)
    assert quiet.exit_code == 0 and "RP401" not in quiet.stderr
