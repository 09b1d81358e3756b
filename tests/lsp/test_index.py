"""relplan.lsp.index and relplan.lsp.explain without a server: names, declarations, uses."""

from __future__ import annotations

from pathlib import Path

from relplan.lang.diagnostics import Severity
from relplan.lsp.explain import explain, sections
from relplan.lsp.index import Index

ROOT = Path(__file__).resolve().parents[2]

TEXT = """\
domain d
types { agent, tool }
objects { A : agent  T : tool }
predicates {
  (free agent)  # a free hand
  (has agent tool)
}
DecisionRule take {
  X: agent, T2: tool
  { (free X) }  # free as a comment word
  { (has X T2) (free X)! }
}
start { (free A) }
goal { (has A T) }
"""


def test_declarations_and_their_comments() -> None:
    index = Index.build(TEXT, Path("/x/d.rules"))
    assert index is not None
    (free,) = index.symbols["free"]
    assert free.kind == "predicate" and free.detail == "predicate (free agent)"
    assert free.doc == "a free hand"
    assert (free.where.line, free.where.column, free.where.end_column) == (5, 4, 8)
    assert index.symbols["T"][0].detail == "T : tool"
    assert index.symbols["take"][0].kind == "rule"


def test_references_skip_comments_and_variables() -> None:
    path = Path("/x/d.rules")
    index = Index.build(TEXT, path)
    assert index is not None
    lines = [loc.line for loc in index.references("free")]
    assert lines == [5, 10, 11, 13]  # not the comment on line 10
    # `X` is a variable of `take`, never a declared name.
    assert index.lookup(path, 10, 11)[1].name == "X"
    assert index.lookup(path, 14, 13)[1].detail == "A : agent"


def test_a_syntax_error_gives_no_index() -> None:
    assert Index.build(TEXT.replace("{ (free X) }", "{ (free X) "), Path("/x/d.rules")) is None


def test_every_code_has_an_explanation() -> None:
    doc = (ROOT / "docs" / "diagnostics.md").read_text()
    assert len(sections()) > 40
    assert explain("RP401").startswith("**RP401** (warning)")
    assert "Terminate" in explain("RP401")
    assert explain("RP105").startswith(f"**RP105** ({Severity.ERROR.value})")
    assert explain("RP999") is None
    assert all(f"### {code}" in doc for code in sections())
