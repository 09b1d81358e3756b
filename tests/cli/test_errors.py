"""Bad input to every command: the exact exit code and the first line of the message,
with exceptions *not* caught by the test runner (issue 11).

typer's CliRunner catches exceptions by default and reports a crash as exit code 1 with
no traceback in the output, so a test that checks only `exit_code == 1` and "no
Traceback" passes on a crash. Here :class:`StrictRunner` lets exceptions through (a crash
fails the test with its traceback), a few cases go through the real entry point in a
subprocess, and each case states the whole first line the user reads.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
from testsupport import CHAINING_LOOP, ROOT, TOOLBOX, runner

from relplan.cli import app

RAI = ROOT / "tests" / "interop" / "data"

BROKEN = "domain x\nbogus {\n"
BROKEN_FIRST = (
    ":2:1: error RP010: expected a new section such as `domain`, `types`, `predicates`, "
    "`DecisionRule`, `Rule`, found `bogus`"
)


def first_line(result) -> str:
    lines = result.stderr.splitlines()
    assert lines, f"nothing on stderr; stdout: {result.stdout!r}"
    return lines[0]


def expect(args: list[str], code: int, line: str) -> None:
    result = runner.invoke(app, args)
    assert (result.exit_code, first_line(result)) == (code, line), result.output


@pytest.fixture
def broken(tmp_path: Path) -> str:
    path = tmp_path / "broken.rules"
    path.write_text(BROKEN)
    return str(path)


@pytest.mark.parametrize("command", ["validate", "ground", "simulate", "solve", "run", "fmt"])
def test_an_invalid_rules_file(command: str, broken: str) -> None:
    expect([command, broken], 1, broken + BROKEN_FIRST)


@pytest.mark.parametrize(
    "command", ["validate", "ground", "simulate", "solve", "run", "export-pddl"]
)
def test_a_missing_rules_file(command: str, tmp_path: Path) -> None:
    missing = str(tmp_path / "nope.rules")
    args = [command, missing] + (["-o", str(tmp_path / "out")] if command == "export-pddl" else [])
    expect(args, 1, f"{missing}: error RP001: file `{missing}` does not exist")


def test_run_with_a_missing_data_file(tmp_path: Path) -> None:
    data = tmp_path / "nope.jsonl"
    args = ["run", TOOLBOX, "--heuristic", "ridge-F", "--data", str(data), "--episodes", "1"]
    expect(args, 1, f"error: --data {data}: no such file")


def test_experiment_output_that_is_a_file(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("")
    smoke = str(ROOT / "experiments" / "smoke.toml")
    expect(["experiment", smoke, "-o", str(afile)], 1, f"error: {afile} exists and is not a folder")


def test_experiment_task_failing_mid_run(tmp_path: Path) -> None:
    """The domain loads and grounds; the first planning run hits a chaining loop."""
    (tmp_path / "loop.rules").write_text(CHAINING_LOOP)
    config = tmp_path / "loop.toml"
    config.write_text(
        'name = "loopy"\ndomain = "loop.rules"\nseed = 1\n'
        "[planning]\nrollouts = [2]\nruns = 1\n[planners.mc]\nrollout_horizon = 5\n"
    )
    out = tmp_path / "out"
    args = ["experiment", str(config), "-o", str(out), "--executor", "serial", "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    assert first_line(result) == (
        "error: task run:mc|N=2|rde=0|0 failed: ChainingError: forward chaining did not reach "
        "a fixpoint after 100 rounds; these world rules keep changing the state: "
        "rule@8 A, rule@9 A"
    )
    assert "finished tasks are kept: rerun to resume" in result.stderr
    assert out.is_dir()  # the run had started: its folder is there to resume into


def test_experiment_missing_config(tmp_path: Path) -> None:
    missing = tmp_path / "missing.toml"
    result = runner.invoke(app, ["experiment", str(missing)])
    assert result.exit_code == 1 and first_line(result).startswith("error: ")
    assert "no such file" in first_line(result)


@pytest.fixture
def rai_file(tmp_path: Path) -> Path:
    """toolbox.g without its include of a file that is not shipped (that prints a warning
    first), beside the keywords file it does include."""
    src = tmp_path / "rai"
    src.mkdir()
    text = (RAI / "toolbox.g").read_text()
    lines = [ln for ln in text.splitlines(keepends=True) if "missing-file.g" not in ln]
    (src / "toolbox.g").write_text("".join(lines))
    (src / "toolbox-keywords.g").write_text((RAI / "toolbox-keywords.g").read_text())
    return src / "toolbox.g"


def test_import_rai_into_a_missing_folder(rai_file: Path, tmp_path: Path) -> None:
    target = tmp_path / "nodir" / "x.rules"
    expect(
        ["import-rai", str(rai_file), "-o", str(target)],
        1,
        f"error: the folder of `{target}` does not exist",
    )
    assert not target.parent.exists()


def fail_rename(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every atomic write fails at its rename, as on a full disk."""

    def no_space(src, dst) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("relplan.atomic.os.replace", no_space)


def test_import_rai_write_failure(
    rai_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "x.rules"
    fail_rename(monkeypatch)
    expect(
        ["import-rai", str(rai_file), "-o", str(target)],
        1,
        f"error: cannot write `{target}`: {os.strerror(errno.ENOSPC)}",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rai"]  # no file, no temporary


def test_import_rai_syntax_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.g"
    bad.write_text("Rule {\n  { (a X) }\n")
    target = tmp_path / "x.rules"
    result = runner.invoke(app, ["import-rai", str(bad), "-o", str(target)])
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert lines[0] == f"{bad}:1:6: error RAI002: the `{{` opened at line 1 is never closed"
    assert lines[-1] == f"{bad}: 1 error(s); nothing written"
    assert not target.exists()


def test_import_rai_missing_input(tmp_path: Path) -> None:
    missing = tmp_path / "nope.g"
    result = runner.invoke(app, ["import-rai", str(missing)])
    assert result.exit_code == 1 and str(missing) in first_line(result)
    assert "does not exist" in first_line(result)


def test_export_pddl_write_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    fail_rename(monkeypatch)
    expect(
        ["export-pddl", TOOLBOX, "-o", str(out)],
        1,
        f"error: cannot write into `{out}`: {os.strerror(errno.ENOSPC)}",
    )
    assert list(out.iterdir()) == []  # the folder was made; no file, no temporary


def test_fit_and_evaluate_with_missing_data(tmp_path: Path) -> None:
    data = tmp_path / "nope.jsonl"
    expect(
        ["fit", str(data), "-f", "F", "-o", str(tmp_path / "m")],
        1,
        f"error: {data}: no such dataset file",
    )
    expect(
        ["evaluate", TOOLBOX, "--heuristic", "ridge-F", "--data", str(data)],
        1,
        f"error: --heuristic ridge-F: {data}: no such dataset file",
    )


# -- through the real entry point -------------------------------------------------------


def relplan_process(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    code = "from relplan.cli import main; main()"
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def test_entry_point_invalid_file_and_missing_data(broken: str, tmp_path: Path) -> None:
    for command in ("run", "solve"):
        proc = relplan_process(command, broken, cwd=tmp_path)
        assert proc.returncode == 1, proc.stderr
        assert proc.stderr.splitlines()[0] == broken + BROKEN_FIRST
        assert "Traceback" not in proc.stderr
    data = tmp_path / "nope.jsonl"
    proc = relplan_process(
        "run", TOOLBOX, "--heuristic", "ridge-F", "--data", str(data), cwd=tmp_path
    )
    assert (proc.returncode, proc.stderr.splitlines()[0]) == (
        1,
        f"error: --data {data}: no such file",
    )
