"""`relplan validate`: compiler-style diagnostics, a summary line, exit codes, JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from testsupport import ROOT, TOOLBOX, runner

from relplan.cli import app

BAD = """\
domain d
types { agent }
objects { A : agent }
predicates { (free agent) }
goal { (fre A) }
"""


def _run(*args: str):
    return runner.invoke(app, ["validate", *args])


def test_valid_file_prints_one_summary_line() -> None:
    result = _run(str(TOOLBOX))
    assert result.exit_code == 0
    lines = result.stdout.strip().splitlines()
    assert lines == [
        f"{TOOLBOX}: ok: domain toolbox: 2 types, 6 objects, 10 predicates (4 activities), "
        "4 decision rules, 4 world rules"
    ]


def test_every_domain_validates() -> None:
    files = sorted(str(p) for p in (ROOT / "domains").glob("*.rules"))
    assert _run(*files).exit_code == 0


def test_error_has_location_source_caret_and_hint(tmp_path: Path) -> None:
    f = tmp_path / "bad.rules"
    f.write_text(BAD)
    result = _run(str(f))
    assert result.exit_code == 1
    err = result.stderr.splitlines()
    assert err[0] == f"{f}:5:8: error RP101: unknown predicate `fre` in the goal"
    assert err[1] == "    goal { (fre A) }"
    assert err[2] == "           ^^^^^^^"
    assert err[3] == "    hint: did you mean `free`?"
    assert result.stdout.strip() == f"{f}: 1 error(s)"


def test_warnings_do_not_fail_and_quiet_hides_them(tmp_path: Path) -> None:
    f = tmp_path / "warn.rules"
    f.write_text(
        BAD.replace("(fre A)", "(free A)")
        .replace("(free agent)", "(free agent) (x agent)")
        .replace("goal {", "start { (free A) }\ngoal {")  # a reachable goal: no RP404 lint
    )
    result = _run(str(f))
    assert result.exit_code == 0
    assert "warning RP206" in result.stderr and "1 warning(s)" in result.stdout
    assert "RP206" not in _run("-q", str(f)).stderr


def test_one_bad_file_among_good_ones_exits_1(tmp_path: Path) -> None:
    f = tmp_path / "bad.rules"
    f.write_text(BAD)
    result = _run(str(TOOLBOX), str(f))
    assert result.exit_code == 1
    assert "toolbox.rules: ok" in result.stdout and "bad.rules: 1 error(s)" in result.stdout


@pytest.mark.parametrize(
    ("content", "code"),
    [
        (b"", "RP004"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "RP002"),
        ("domain caf\u00e9".encode("latin-1"), "RP002"),
        (b"{" * 10_000, "RP010"),
        (b'domain d\ninclude "self.rules"\n', "RP021"),
    ],
    ids=["empty", "binary", "latin1", "braces", "self-include"],
)
def test_bad_input_is_a_diagnostic_not_a_traceback(tmp_path: Path, content: bytes, code: str):
    f = tmp_path / "self.rules"
    f.write_bytes(content)
    result = _run(str(f))
    assert result.exit_code == 1
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert f"error {code}" in result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_fifty_megabytes(tmp_path: Path) -> None:
    f = tmp_path / "big.rules"
    with f.open("wb") as fh:
        fh.truncate(50 * 2**20)
    result = _run(str(f))
    assert result.exit_code == 1 and "error RP003" in result.stderr


def test_missing_file_is_a_diagnostic(tmp_path: Path) -> None:
    result = _run(str(tmp_path / "nope.rules"))
    assert result.exit_code == 1
    assert "error RP001" in result.stderr and "does not exist" in result.stderr


def test_usage_errors_exit_2() -> None:
    assert _run().exit_code == 2
    assert _run("--format", "xml", str(TOOLBOX)).exit_code == 2


def test_json_output(tmp_path: Path) -> None:
    f = tmp_path / "bad.rules"
    f.write_text(BAD)
    result = _run("--format", "json", str(TOOLBOX), str(f))
    assert result.exit_code == 1
    reports = json.loads(result.stdout)
    assert [r["valid"] for r in reports] == [True, False]
    assert reports[0]["file"] == str(TOOLBOX) and reports[0]["diagnostics"] == []
    diag, warning = reports[1]["diagnostics"]  # the error, then the RP206 warning it causes
    assert (warning["code"], warning["severity"]) == ("RP206", "warning")
    assert set(diag) >= {
        "code", "severity", "line", "column", "end_line", "end_column", "message", "hint",
    }  # fmt: skip
    assert (diag["code"], diag["severity"], diag["line"], diag["column"]) == (
        "RP101",
        "error",
        5,
        8,
    )
    assert (diag["end_line"], diag["end_column"]) == (5, 15)
    assert result.stderr == ""
