"""`relplan export-pddl`: two files in a folder, or a clear error and exit 1."""

from __future__ import annotations

from pathlib import Path

from testsupport import ROOT, runner

from relplan.cli import app


def test_writes_domain_and_problem(tmp_path: Path) -> None:
    out = tmp_path / "pddl"
    result = runner.invoke(
        app, ["export-pddl", str(ROOT / "domains" / "gripper.rules"), "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    domain = (out / "domain.pddl").read_text()
    problem = (out / "problem.pddl").read_text()
    assert domain.startswith("(define (domain gripper)") and "(:action move" in domain
    assert "(:domain gripper)" in problem and "(:goal" in problem
    assert "3 actions" in result.output and "note:" in result.output


def test_strips_flavor_and_durative_domains(tmp_path: Path) -> None:
    result = runner.invoke(
        app,
        [
            "export-pddl",
            str(ROOT / "domains" / "blocks.rules"),
            "-o",
            str(tmp_path),
            "--flavor",
            "strips",
        ],
    )
    assert result.exit_code == 0, result.output
    assert ":negative-preconditions" not in (tmp_path / "domain.pddl").read_text()
    result = runner.invoke(
        app, ["export-pddl", str(ROOT / "domains" / "toolbox.rules"), "-o", str(tmp_path)]
    )
    assert result.exit_code == 0 and "durative" in result.output
    assert "(:durative-action" in (tmp_path / "domain.pddl").read_text()


def test_inexpressible_domain_exits_1_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "none"
    result = runner.invoke(
        app,
        [
            "export-pddl",
            str(ROOT / "domains" / "toolbox.rules"),
            "-o",
            str(out),
            "--flavor",
            "strips",
        ],
    )
    assert result.exit_code == 1
    assert "STRIPS has no durations" in result.output and "hint: use --flavor full" in result.output
    assert not out.exists()


def test_an_activity_running_at_the_start_is_refused_by_name(tmp_path: Path) -> None:
    """courier-deadline's deadline runs from the start state: not its random highway (which
    would export at its expected length) but that is what PDDL 2.1 cannot say."""
    out = tmp_path / "courier"
    courier = ROOT / "domains" / "courier-deadline.rules"
    result = runner.invoke(app, ["export-pddl", str(courier), "-o", str(out)])
    assert result.exit_code == 1
    assert "the start state runs the activity (deadline)=6.0" in result.output
    assert "hint: start the activity with a decision rule" in result.output
    assert not out.exists()


def test_bad_input_is_reported_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.rules"
    bad.write_text("domain d\npredicates { (p) }\ngoal { (q) }\n")
    result = runner.invoke(app, ["export-pddl", str(bad), "-o", str(tmp_path / "o")])
    assert result.exit_code == 1 and "unknown predicate" in result.output
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    result = runner.invoke(
        app, ["export-pddl", str(ROOT / "domains" / "blocks.rules"), "-o", str(a_file)]
    )
    assert result.exit_code == 1 and "is a file, not a folder" in result.output
    assert "Traceback" not in result.output
