"""The built parser is kept in the user cache as JSON: same trees as a fresh build, keyed on
the grammar, and never a failure when the file or its directory is unusable."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import lark
import pytest
from lark import Lark, Token
from lark.grammar import Rule
from lark.lexer import TerminalDef
from testsupport import DOMAINS, ROOT, whole_tasks

from relplan.lang import parser_cache as PC
from relplan.lang.parse import PARSER_OPTIONS, grammar_text


def _same(a: Any, b: Any) -> bool:
    """Equal and of the same types all the way down (a list is not a tuple, a Token not a str)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(
            _same(k, j) and _same(a[k], b[j]) for k, j in zip(a, b, strict=True)
        )
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, Token):
        return a.type == b.type and str(a) == str(b)
    return bool(a == b)


def test_encoding_gives_back_lark_data_of_the_same_types() -> None:
    built = Lark(grammar_text(), **PARSER_OPTIONS)
    data, memo = built.memo_serialize([TerminalDef, Rule])
    back = PC.decode(json.dumps(PC.encode((data, memo))))
    assert _same(back, (data, memo))


def test_the_cached_parser_gives_the_fresh_parsers_trees(tmp_path: Path) -> None:
    grammar = grammar_text()
    fresh = Lark(grammar, **PARSER_OPTIONS)
    PC.cached_parser(grammar, PARSER_OPTIONS, tmp_path)  # builds and saves
    assert len(list(tmp_path.glob("parser-*.json"))) == 1
    loaded = PC.cached_parser(grammar, PARSER_OPTIONS, tmp_path)
    for path in whole_tasks():
        text = path.read_text("utf-8")
        assert loaded.parse(text) == fresh.parse(text), path


def test_a_valid_cache_file_is_loaded_not_rebuilt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    grammar = grammar_text()
    PC.cached_parser(grammar, PARSER_OPTIONS, tmp_path)

    def no_build(*args: object, **kwargs: object) -> None:
        raise AssertionError("built the parser although a valid cache file was there")

    monkeypatch.setattr(PC, "Lark", type("NoBuild", (Lark,), {"__init__": no_build}))
    parsed = PC.cached_parser(grammar, PARSER_OPTIONS, tmp_path).parse(
        (DOMAINS / "toolbox.rules").read_text("utf-8")
    )
    assert parsed.data == "start"


def test_a_changed_grammar_does_not_load_the_old_tables(tmp_path: Path) -> None:
    old = 'start: "a"+\n'
    new = 'start: "b"+\n'
    options = {"parser": "lalr"}
    assert PC.cached_parser(old, options, tmp_path).parse("aa")
    assert PC.cache_file(old, options, tmp_path) != PC.cache_file(new, options, tmp_path)
    parser = PC.cached_parser(new, options, tmp_path)
    assert parser.parse("bb")
    with pytest.raises(lark.exceptions.UnexpectedInput):
        parser.parse("aa")
    # other options (or another Lark) are another key too
    assert PC.cache_file(new, options, tmp_path) != PC.cache_file(
        new, {**options, "propagate_positions": True}, tmp_path
    )


def test_a_corrupt_cache_file_is_rebuilt(tmp_path: Path) -> None:
    grammar = 'start: "a"+\n'
    options = {"parser": "lalr"}
    path = PC.cache_file(grammar, options, tmp_path)
    for junk in ("{not json", '{"data": 1}', ""):
        path.write_text(junk)
        assert PC.cached_parser(grammar, options, tmp_path).parse("aaa")
        assert PC._load(path) is not None, "the rebuilt parser was written back"


@pytest.mark.parametrize("how", ["parent is a file", "read-only directory"])
def test_an_unwritable_cache_directory_only_costs_a_rebuild(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
    how: str,
) -> None:
    if how == "parent is a file":
        (tmp_path / "file").write_text("")
        directory = tmp_path / "file" / "cache"
    else:
        directory = tmp_path

        def refuse(*args: object, **kwargs: object) -> None:
            raise PermissionError(13, "Permission denied", str(tmp_path))

        # what a read-only directory gives (chmod does not stop root, who runs CI)
        monkeypatch.setattr(PC.tempfile, "mkstemp", refuse)
    with caplog.at_level(logging.DEBUG, logger="relplan"):
        for _ in range(2):
            assert PC.cached_parser('start: "a"+\n', {"parser": "lalr"}, directory).parse("a")
    assert not list(tmp_path.rglob("parser-*"))
    assert all(r.levelno <= logging.DEBUG for r in caplog.records)


def test_validate_with_an_unusable_cache_directory_says_nothing_of_it(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from relplan.cli import main; "
            f"sys.argv = ['relplan', 'validate', {str(DOMAINS / 'toolbox.rules')!r}]; main()",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        env={**os.environ, "RELPLAN_CACHE": str(tmp_path / "file" / "cache")},
    )
    assert proc.returncode == 0, proc.stderr
    assert "ok: domain toolbox" in proc.stdout
    assert proc.stderr == ""
