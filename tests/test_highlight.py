"""Highlighting: the Pygments lexer (entry point `rules`) and the VS Code TextMate grammar."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from pygments import lex
from pygments.lexers import get_lexer_by_name, get_lexer_for_filename
from pygments.token import Comment, Error, Keyword, Name, Number, Operator

from relplan.highlight import RulesLexer

ROOT = Path(__file__).resolve().parents[1]
VSCODE = ROOT / "editors" / "vscode"
SHIPPED = sorted((ROOT / "domains").rglob("*.rules"))


def test_the_lexer_is_registered_by_entry_point() -> None:
    assert isinstance(get_lexer_by_name("rules"), RulesLexer)
    assert isinstance(get_lexer_for_filename("toolbox.rules"), RulesLexer)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_domains_lex_without_errors(path: Path) -> None:
    text = path.read_text()
    tokens = list(lex(text, RulesLexer()))
    assert "".join(v for _, v in tokens) == text
    assert [v for t, v in tokens if t in Error] == []


def test_token_kinds() -> None:
    text = (
        "DecisionRule take {  # pick up\n  X: agent\n  { (free X) }\n"
        "  { (taking X T)=1.0 (free X)! (Terminate taking X ANY)! }\n  p=[0.9 0.1]\n}\n"
    )
    tokens = [(t, v) for t, v in lex(text, RulesLexer()) if v.strip()]
    kinds = {v: t for t, v in tokens}  # the last occurrence of each text
    assert kinds["DecisionRule"] in Keyword and kinds["take"] in Name.Label
    assert kinds["# pick up"] in Comment
    assert kinds["agent"] in Name.Class
    assert kinds["free"] in Name.Function and kinds["taking"] in Name.Function
    assert kinds["Terminate"] in Name.Builtin and kinds["ANY"] in Name.Builtin
    assert kinds["X"] in Name.Variable
    assert kinds["1.0"] in Number and kinds["!"] in Operator and kinds["p"] in Keyword


def test_random_durations_lex_as_a_family_and_numbers() -> None:
    text = "{ (taking X Y)=discrete(1.0 2.0 p=[.5 .5]) (going X)=uniform(1 3) }"
    tokens = [(t, v) for t, v in lex(text, RulesLexer()) if v.strip()]
    kinds = {v: t for t, v in tokens}
    assert kinds["discrete"] in Name.Builtin and kinds["uniform"] in Name.Builtin
    assert kinds["2.0"] in Number and kinds[".5"] in Number and kinds["p"] in Keyword
    assert kinds["going"] in Name.Function  # the literal after the distribution
    assert not [v for t, v in tokens if t in Error]


def _patterns(node: object):
    if isinstance(node, dict):
        for key in ("match", "begin", "end"):
            if key in node:
                yield node[key]
        for v in node.values():
            yield from _patterns(v)
    elif isinstance(node, list):
        for v in node:
            yield from _patterns(v)


def test_the_vscode_extension_is_complete() -> None:
    pkg = json.loads((VSCODE / "package.json").read_text())
    (lang,) = pkg["contributes"]["languages"]
    (grammar,) = pkg["contributes"]["grammars"]
    assert lang["extensions"] == [".rules"] and grammar["language"] == lang["id"]
    assert (VSCODE / lang["configuration"]).is_file()
    tm = json.loads((VSCODE / grammar["path"]).read_text())
    assert tm["scopeName"] == grammar["scopeName"]
    patterns = list(_patterns(tm))
    assert len(patterns) > 10
    for p in patterns:  # the subset of Oniguruma they use is Python's too
        re.compile(p)
    used = set(re.findall(r'"include": "#(\w+)"', json.dumps(tm, indent=1)))
    assert used and used <= set(tm["repository"])
    main = (VSCODE / pkg["main"]).read_text()
    assert '"relplan", "lsp"' in main and "vscode-languageclient/node" in main
    assert "vscode-languageclient" in pkg["dependencies"]


def test_the_textmate_literal_rule_matches_the_toolbox_literals() -> None:
    tm = json.loads((VSCODE / "syntaxes" / "rules.tmLanguage.json").read_text())
    lit = tm["repository"]["literal"]
    text = (ROOT / "domains" / "toolbox.rules").read_text()
    begins = [m.group(3) for m in re.finditer(lit["begin"], text)]
    assert "grasping" in begins and "fixed" in begins
    assert re.match(lit["end"], ")!=2.5").groups() == (")", "!", "=", "2.5")
    random = re.match(lit["end"], ")=discrete(1.0 2.0 p=[.5 .5]) (busy X)")
    assert random is not None and random.group(4) == "discrete(1.0 2.0 p=[.5 .5])"
