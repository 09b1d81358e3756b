"""The rai graph-file reader: keys, parents, values, comments, line-ending rules."""

from __future__ import annotations

import pytest

from relplan.interop.rai_graph import GraphSyntaxError, load_graph_file, read_graph


def test_keys_parents_and_values() -> None:
    nodes = read_graph(
        "FOL_World{ hasWait=false gamma = .9 }\n"
        "Rule activate_x {\n  X, Y\n  { (p X Y)! (q X) }\n"
        "  { (act X Y)=2.5 tmp(q Y) }\n  p=[.9 .1]\n}\n"
        "Include = 'other.g'\n",
        "f.g",
    )
    params, rule, inc = nodes
    assert params.key_texts == ["FOL_World"] and params.kind == "graph"
    assert [(c.head, c.kind, c.value) for c in params.children] == [
        ("hasWait", "word", "false"),
        ("gamma", "number", 0.9),
    ]
    assert rule.key_texts == ["Rule", "activate_x"]
    variables = [c.head for c in rule.children if c.kind == "true"]
    assert variables == ["X", "Y"]
    pre = rule.children[2]
    assert [(([p.text for p in c.parents or []]), c.kind) for c in pre.children] == [
        (["p", "X", "Y"], "false"),
        (["q", "X"], "true"),
    ]
    eff = rule.children[3].children
    assert eff[0].kind == "number" and eff[0].value == 2.5
    assert eff[1].key_texts == ["tmp"] and [p.text for p in eff[1].parents or []] == ["q", "Y"]
    assert rule.children[4].kind == "array" and rule.children[4].value == [0.9, 0.1]
    assert inc.kind == "file" and inc.value == "other.g"


def test_a_newline_ends_a_node_and_comments_are_skipped() -> None:
    nodes = read_graph("QUIT WAIT\n67   # a constant\nRule {\nx\n{ (p x) }\n{ (q x) }\n}\n", "f.g")
    assert [n.key_texts for n in nodes] == [["QUIT", "WAIT"], ["67"], ["Rule"]]
    body = nodes[2].children
    assert body[0].key_texts == ["x"] and body[0].kind == "true"
    assert body[1].kind == "graph" and body[2].kind == "graph"


def test_positions_are_one_based() -> None:
    nodes = read_graph("\n\n  START_STATE { (a B) }\n", "f.g")
    assert (nodes[0].span.line, nodes[0].span.column) == (3, 3)
    fact = nodes[0].children[0]
    assert (fact.span.line, fact.span.column) == (3, 17)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("Rule {\n X\n { (p X) }\n", 1, "never closed"),
        ("START_STATE { (p X }\n", 1, "not closed"),
        ("}\n", 1, "without a matching"),
        ("A = \n", 1, "expected a value"),
        ("x = 'unterminated\n", 1, "never closed"),
    ],
)
def test_syntax_errors_name_the_line(text: str, line: int, words: str) -> None:
    with pytest.raises(GraphSyntaxError) as info:
        read_graph(text, "bad.g")
    d = info.value.diagnostic
    assert d.code == "RAI002" and d.span.line == line and words in d.message


def test_includes_are_spliced_in_and_a_missing_one_is_a_warning(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "keys.g").write_text("QUIT\nInclude = '../main.g'\n")
    (tmp_path / "main.g").write_text("A\nInclude = 'sub/keys.g'\nInclude = 'nope.g'\nB\n")
    g = load_graph_file(tmp_path / "main.g")
    assert [n.head for n in g.nodes] == ["A", "QUIT", "B"]
    messages = [(d.code, d.severity.value, d.message) for d in g.diagnostics]
    assert any(code == "RAI003" and "cycle" in m for code, _, m in messages)
    assert any(code == "RAI003" and "nope.g" in m and sev == "warning" for code, sev, m in messages)
