"""`relplan import-rai`: writes a valid .rules file, or nothing and exit 1."""

from __future__ import annotations

from pathlib import Path

from testsupport import runner

from relplan.cli import app
from relplan.lang.load import load_file

DATA = Path(__file__).resolve().parents[1] / "interop" / "data"


def test_writes_a_file_that_validates(tmp_path: Path) -> None:
    target = tmp_path / "toolbox.rules"
    result = runner.invoke(app, ["import-rai", str(DATA / "toolbox.g"), "-o", str(target)])
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and "missing-file.g" in result.output  # the warning
    loaded = load_file(target)
    assert loaded.ok and loaded.domain is not None
    assert len(loaded.domain.decision_rules) == 4 and loaded.domain.goal
    validate = runner.invoke(app, ["validate", str(target)])
    assert validate.exit_code == 0, validate.output


def test_prints_to_stdout_without_output_and_names_the_domain(tmp_path: Path) -> None:
    result = runner.invoke(app, ["import-rai", str(DATA / "toolbox.g"), "--name", "tb", "-q"])
    assert result.exit_code == 0
    assert "domain tb" in result.stdout and "DecisionRule activate_grasping" in result.stdout
    assert "warning" not in result.stderr  # -q hides warnings ...
    assert "#   line 6: included file `data/missing-file.g`" in result.stdout  # ... not the notes


def test_an_output_folder_gets_the_file_stem(tmp_path: Path) -> None:
    result = runner.invoke(app, ["import-rai", str(DATA / "toolbox.g"), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "toolbox.rules").is_file()


def test_unmappable_file_exits_1_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.g"
    bad.write_text("START_STATE {\n  (p a)\n  (p a b)\n}\n")
    target = tmp_path / "bad.rules"
    target.write_text("old content\n")
    result = runner.invoke(app, ["import-rai", str(bad), "-o", str(target)])
    assert result.exit_code == 1
    assert "bad.g:3:" in result.output and "RAI022" in result.output
    assert "nothing written" in result.output
    assert target.read_text() == "old content\n"  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.g", "bad.rules"]  # no temp file


def test_missing_input_is_a_clear_error(tmp_path: Path) -> None:
    result = runner.invoke(app, ["import-rai", str(tmp_path / "nope.g")])
    assert result.exit_code == 1
    assert "does not exist" in result.output
    assert "Traceback" not in result.output
