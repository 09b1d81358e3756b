"""Every diagnostic code, on a small bad file: the code, its line and its column.

Each case edits a valid base domain; `@@` in the edited text marks where the
diagnostic must point (it is removed before the text is checked).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from testsupport import KIT, edit_kit, marked

from relplan.ground import GroundingError, ground
from relplan.lang import load_text
from relplan.lang.diagnostics import Diagnostic, Severity
from relplan.lang.load import load_file

BASE = KIT


def _edit(old: str, new: str) -> str:
    return edit_kit((old, new))


# code -> (text with marker, expected severity)
CASES: dict[str, tuple[str, Severity]] = {
    "RP010": (_edit("types { agent, tool }", "types { agent, @@}"), Severity.ERROR),
    "RP011": (_edit("goal { (has A T) }", "goal { (has A @@%) }"), Severity.ERROR),
    "RP012": (BASE.replace("goal { (has A T) }\n", "goal { (has A T)@@"), Severity.ERROR),
    "RP013": (_edit("{ (Terminate taking X Y) }", "{ @@(Terminate) }"), Severity.ERROR),
    "RP101": (_edit("goal { (has A T) }", "goal { @@(hass A T) }"), Severity.ERROR),
    "RP102": (_edit("goal { (has A T) }", "goal { @@(has A Q) }"), Severity.ERROR),
    "RP103": (_edit("  T : tool\n", "  @@T : toool\n"), Severity.ERROR),
    "RP104": (
        _edit("{ (Terminate taking X Y) }", "{ @@(Terminate takin X Y) }"),
        Severity.ERROR,
    ),
    "RP105": (_edit("goal { (has A T) }", "goal { @@(has A) }"), Severity.ERROR),
    "RP106": (_edit("goal { (has A T) }", "goal { @@(has T A) }"), Severity.ERROR),
    "RP107": (
        _edit(
            "  { (taking X Y)=1.0 (free X)! }",
            "  { (taking X Y)=1.0 (free X)! @@(free Z) }",
        ).replace(
            "X: agent, Y: tool\n  { (free X) (has", "X: agent, Y: tool, Z\n  { (free X) (has"
        ),
        Severity.ERROR,
    ),
    "RP108": (_edit("  T : tool\n", "  T : tool\n  @@A : agent\n"), Severity.ERROR),
    "RP109": (
        _edit(
            "Rule {\n  X: agent, Y: tool\n  { (Terminate",
            "@@Rule take {\n  X: agent, Y: tool\n  { (Terminate",
        ),
        Severity.ERROR,
    ),
    "RP111": (
        _edit("types { agent, tool }", "types { agent, tool }\ntypes {\n  @@a : b\n  b : a\n}"),
        Severity.ERROR,
    ),
    "RP112": (
        _edit(
            "DecisionRule take {\n  X: agent, Y: tool",
            "DecisionRule take {\n  X: agent, Y: tool, @@A",
        ),
        Severity.WARNING,
    ),
    "RP113": (_edit("  T : tool\n", "  T : tool\n  @@ANY : tool\n"), Severity.ERROR),
    "RP114": (
        _edit("Rule {\n  X: agent, Y: tool", "Rule {\n  X: agent, Y: tool, @@W: agent"),
        Severity.WARNING,
    ),
    "RP115": (
        _edit("start { (free A) (free B) }", "start { (free A) @@(free B)! }"),
        Severity.ERROR,
    ),
    "RP116": ("@@" + BASE.replace("goal { (has A T) }\n", ""), Severity.WARNING),
    "RP201": (
        _edit(
            "  { (taking X Y)=1.0 (free X)! }\n}",
            "  { (taking X Y)=1.0 (free X)! }\n  { }\n  p=[1.5 -.5]\n}",
        ).replace("DecisionRule take", "@@DecisionRule take"),
        Severity.ERROR,
    ),
    "RP202": (
        _edit(
            "  { (taking X Y)=1.0 (free X)! }\n}",
            "  { (taking X Y)=1.0 (free X)! }\n  { }\n  p=[.5 .4]\n}",
        ).replace("DecisionRule take", "@@DecisionRule take"),
        Severity.ERROR,
    ),
    "RP203": (
        _edit(
            "  { (taking X Y)=1.0 (free X)! }\n}", "  { (taking X Y)=1.0 (free X)! }\n  { }\n}"
        ).replace("DecisionRule take", "@@DecisionRule take"),
        Severity.ERROR,
    ),
    "RP204": (
        _edit("{ (taking X Y)=1.0 (free X)! }", "{ @@(taking X Y)=0 (free X)! }"),
        Severity.ERROR,
    ),
    "RP205": (
        _edit(
            "activities { (taking agent tool) }",
            "activities { (taking agent tool) @@(going agent) }",
        ).replace("{ (taking X Y)=1.0 (free X)! }", "{ (taking X Y)=1.0 (free X)! (going X)=2.0 }"),
        Severity.WARNING,
    ),
    "RP206": (_edit("  (free agent)\n", "  (free agent)\n  @@(spare tool)\n"), Severity.WARNING),
    "RP207": (
        _edit(
            "{ (free X) (has X Y)! (taking X Y)! }", "{ (free X) @@(has X Y)=1.0 (taking X Y)! }"
        ),
        Severity.ERROR,
    ),
    "RP208": (_edit("goal { (has A T) }", "goal { @@(has A ANY) }"), Severity.ERROR),
    "RP209": (
        _edit("{ (taking X Y)=1.0 (free X)! }", "{ @@(taking X Y) (free X)! }"),
        Severity.ERROR,
    ),
    "RP210": (_edit("options { wait = on }", "options { @@wait = maybe }"), Severity.ERROR),
    "RP211": (
        _edit(
            "activities { (taking agent tool) }",
            "activities { (taking agent tool) @@(going agent) }",
        )
        + "Rule {\n  X: agent\n  { (Terminate going X) }\n  { (Terminate going X)! (free X) }\n}\n",
        Severity.WARNING,
    ),
}


def _found(diags: list[Diagnostic], code: str) -> list[tuple[int, int]]:
    return [(d.span.line, d.span.column) for d in diags if d.code == code]


def test_base_domain_is_clean() -> None:
    result = load_text(BASE, "kit.rules")
    assert result.ok
    assert result.diagnostics == []


@pytest.mark.parametrize("code", sorted(CASES))
def test_code_line_and_column(code: str) -> None:
    case, severity = CASES[code]
    text, line, col = marked(case)
    result = load_text(text, "kit.rules")
    assert (line, col) in _found(result.diagnostics, code), [
        d.headline() for d in result.diagnostics
    ]
    diag = next(d for d in result.diagnostics if d.code == code and d.span.line == line)
    assert diag.severity is severity
    assert diag.message and diag.span.file == "kit.rules"
    assert result.ok is (severity is Severity.WARNING)


def test_rp001_missing_and_directory(tmp_path: Path) -> None:
    missing = load_file(tmp_path / "nope.rules")
    assert [d.code for d in missing.diagnostics] == ["RP001"]
    (tmp_path / "sub").mkdir()
    main = tmp_path / "main.rules"
    main.write_text('domain d\n  include "sub"\n')
    result = load_file(main)
    assert _found(result.diagnostics, "RP001") == [(2, 3)]


def test_rp002_nul_byte_and_not_utf8(tmp_path: Path) -> None:
    result = load_text("domain d\n  \x00\n", "x.rules")
    assert _found(result.diagnostics, "RP002") == [(2, 3)]
    bad = tmp_path / "latin1.rules"
    bad.write_bytes(b"domain d\n# caf\xe9\n")
    assert _found(load_file(bad).diagnostics, "RP002") == [(2, 6)]


def test_rp003_too_large(tmp_path: Path) -> None:
    big = tmp_path / "big.rules"
    with big.open("wb") as fh:  # a sparse 50 MB file: no need to write the bytes
        fh.truncate(50 * 2**20)
    result = load_file(big)
    assert [d.code for d in result.diagnostics] == ["RP003"]
    assert _found(result.diagnostics, "RP003") == [(0, 0)]  # the whole file
    text_result = load_text("#" * (17 * 2**20), "big.rules")
    assert [d.code for d in text_result.diagnostics] == ["RP003"]


def test_rp004_empty_file() -> None:
    for text in ("", "   \n\n", "# only a comment\n"):
        assert _found(load_text(text, "e.rules").diagnostics, "RP004") == [(1, 1)]


def test_rp020_rp021_includes(tmp_path: Path) -> None:
    main = tmp_path / "main.rules"
    main.write_text('domain d\ninclude "lib/missing.rules"\n')
    assert _found(load_file(main).diagnostics, "RP020") == [(2, 1)]
    (tmp_path / "a.rules").write_text('domain d\n\ninclude "b.rules"\n')
    (tmp_path / "b.rules").write_text('include "a.rules"\n')
    cycle = load_file(tmp_path / "a.rules")
    assert [d.code for d in cycle.errors] == ["RP021"]
    assert _found(cycle.diagnostics, "RP021") == [(1, 1)]
    assert "a.rules -> " in cycle.errors[0].message


def test_rp108_second_domain_name(tmp_path: Path) -> None:
    (tmp_path / "lib.rules").write_text("domain one\n")
    main = tmp_path / "main.rules"
    main.write_text('include "lib.rules"\n\n  domain two\n')
    assert _found(load_file(main).diagnostics, "RP108") == [(3, 3)]


def test_rp301_too_many_groundings() -> None:
    result = load_text(BASE, "kit.rules")
    with pytest.raises(GroundingError) as info:
        ground(result.domain, max_groundings=1)  # `take` has 2 instances (2 agents x 1 tool)
    d = info.value.diagnostic
    assert (d.code, d.span.line, d.span.column) == ("RP301", 14, 1)


def test_all_problems_reported_in_one_run() -> None:
    text = BASE.replace("goal { (has A T) }", "goal { (hass A T) (has A Q) (has A) }")
    text = text.replace("options { wait = on }", "options { wait = maybe }")
    codes = sorted(d.code for d in load_text(text, "kit.rules").errors)
    assert codes == ["RP101", "RP102", "RP105", "RP210"]


def test_several_syntax_errors_in_one_run() -> None:
    text = BASE.replace("(free agent)", "(free agent").replace(
        "goal { (has A T) }", "goal { (has @ T) }"
    )
    result = load_text(text, "kit.rules")
    assert [(d.code, d.span.line) for d in result.errors] == [("RP010", 9), ("RP011", 25)]


def test_unclosed_block_blames_the_item_above() -> None:
    text = BASE.replace("  { (taking X Y)=1.0 (free X)! }\n}", "  { (taking X Y)=1.0 (free X)! }")
    result = load_text(text, "kit.rules")
    (d,) = result.errors
    assert (d.code, d.span.line, d.span.column) == ("RP010", 18, 1)
    assert "line 14" in d.hint
