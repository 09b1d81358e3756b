"""`relplan fmt`: in-place atomic rewrite, --check, --stdout, errors, comments kept."""

from __future__ import annotations

from pathlib import Path

import pytest
from testsupport import ROOT, runner

import relplan.lang.format as format_module
from relplan.cli import app
from relplan.lang.format import comments_of

UGLY = """\
# a comment that must survive
domain   d
types {agent}
objects {A:agent}   # the one arm
predicates { (free agent) }
goal {(free A)}
"""
PRETTY = """\
# a comment that must survive
domain d

types { agent }

objects {
  A : agent
}   # the one arm

predicates {
  (free agent)
}

goal { (free A) }
"""


def _run(*args: str):
    return runner.invoke(app, ["fmt", *args])


def test_domains_are_formatted() -> None:
    files = sorted(str(p) for p in (ROOT / "domains").rglob("*.rules"))
    result = _run("--check", *files)
    assert result.exit_code == 0, result.stdout


def test_rewrites_in_place(tmp_path: Path) -> None:
    f = tmp_path / "u.rules"
    f.write_text(UGLY)
    result = _run(str(f))
    assert result.exit_code == 0
    assert f.read_text() == PRETTY
    assert f"reformatted {f}" in result.stdout
    assert comments_of(f.read_text()) == comments_of(UGLY)
    assert [p.name for p in tmp_path.iterdir()] == ["u.rules"]  # no temp file left behind
    again = _run(str(f))
    assert again.exit_code == 0 and "reformatted" not in again.stdout


def test_check_lists_files_and_changes_nothing(tmp_path: Path) -> None:
    ugly, pretty = tmp_path / "u.rules", tmp_path / "p.rules"
    ugly.write_text(UGLY)
    pretty.write_text(PRETTY)
    result = _run("--check", str(ugly), str(pretty))
    assert result.exit_code == 1
    assert result.stdout.strip().splitlines() == [f"would reformat {ugly}"]
    assert ugly.read_text() == UGLY
    assert _run("--check", str(pretty)).exit_code == 0


def test_stdout_prints_and_changes_nothing(tmp_path: Path) -> None:
    f = tmp_path / "u.rules"
    f.write_text(UGLY)
    result = _run("--stdout", str(f))
    assert result.exit_code == 0
    assert result.stdout == PRETTY
    assert f.read_text() == UGLY


def test_syntax_error_is_reported_and_file_untouched(tmp_path: Path) -> None:
    f = tmp_path / "bad.rules"
    f.write_text("domain d\ngoal { (free A }\n")
    result = _run(str(f))
    assert result.exit_code == 1
    assert f"{f}:2:16: error RP010" in result.stderr
    assert f.read_text() == "domain d\ngoal { (free A }\n"


@pytest.mark.parametrize("content", [b"", b"\xff\xfe\x00garbage", b"{" * 10_000])
def test_bad_input_exits_1(tmp_path: Path, content: bytes) -> None:
    f = tmp_path / "x.rules"
    f.write_bytes(content)
    result = _run(str(f))
    assert result.exit_code == 1 and "error RP" in result.stderr
    assert f.read_bytes() == content


def test_missing_file_and_usage(tmp_path: Path) -> None:
    assert _run(str(tmp_path / "nope.rules")).exit_code == 1
    assert _run().exit_code == 2
    assert _run("--check", "--stdout", str(tmp_path / "x.rules")).exit_code == 2


def test_refuses_to_write_when_meaning_would_change(tmp_path: Path, monkeypatch) -> None:
    """The safety net: a formatter bug must never change a user's file (RP005)."""
    f = tmp_path / "u.rules"
    f.write_text(UGLY)
    # `relplan fmt` formats through relplan.lang.format.formatted (shared with relplan lsp).
    monkeypatch.setattr(format_module, "format_text", lambda text, name: "domain other\n")
    result = _run(str(f))
    assert result.exit_code == 1 and "error RP005" in result.stderr
    assert f.read_text() == UGLY


def test_keeps_file_mode(tmp_path: Path) -> None:
    f = tmp_path / "u.rules"
    f.write_text(UGLY)
    f.chmod(0o640)
    assert _run(str(f)).exit_code == 0
    assert f.stat().st_mode & 0o777 == 0o640
