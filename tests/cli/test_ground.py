"""`relplan ground`: counts, listing, JSON, the grounding limit (RP301)."""

from __future__ import annotations

import json
from pathlib import Path

from testsupport import DOMAINS, runner

from relplan.cli import app


def test_counts_in_text() -> None:
    result = runner.invoke(app, ["ground", str(DOMAINS / "toolbox.rules")])
    assert result.exit_code == 0, result.output
    line = result.stdout
    assert "108 ground facts" in line and "40 decisions" in line
    assert "39 world-rule instances" in line and "grounded in" in line


def test_list_shows_every_decision() -> None:
    result = runner.invoke(app, ["ground", str(DOMAINS / "toolbox.rules"), "--list"])
    assert result.exit_code == 0
    lines = [x.split(None, 1) for x in result.stdout.splitlines()[1:]]
    assert len(lines) == 40
    assert lines[0] == ["0", "WAIT"]
    assert ["39", "activate_fixing A3 Long2 Long1"] in lines


def test_json() -> None:
    args = ["ground", str(DOMAINS / "toolbox-horizon.rules"), "--format", "json", "--list"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0
    report = json.loads(result.stdout)
    assert (report["facts"], report["decisions"], report["world_rules"]) == (108, 40, 39)
    assert report["seconds"] >= 0 and report["goal_reachable"] is True
    assert report["decision_list"][1] == "activate_grasping A1 Handle"


def big(tmp_path: Path) -> Path:
    names = ", ".join(f"O{i}" for i in range(1, 31))
    path = tmp_path / "big.rules"
    path.write_text(
        f"""domain big
types {{ obj }}
objects {{ {names} : obj }}
predicates {{ (p obj) (q obj) }}
DecisionRule huge {{
  A, B, C, D, E, F
  {{ (p A) (p B) (p C) (p D) (p E) (p F) }}
  {{ (q A) }}
}}
start {{ (p O1) }}
goal {{ (q O1) }}
""",
        "utf-8",
    )
    return path


def test_too_large_is_rp301_and_exit_1(tmp_path: Path) -> None:
    result = runner.invoke(app, ["ground", str(big(tmp_path))])
    assert result.exit_code == 1
    assert "RP301" in result.stderr and "huge" in result.stderr
    assert "729,000,000" in result.stderr and "Traceback" not in result.output
    assert result.stdout == ""


def test_max_groundings_option(tmp_path: Path) -> None:
    path = big(tmp_path)
    ok = runner.invoke(app, ["ground", str(path), "--max-groundings", "1000000000"])
    assert ok.exit_code == 0, ok.output
    bad = runner.invoke(app, ["ground", str(path), "--max-groundings", "0"])
    assert bad.exit_code == 1 and "at least 1" in bad.stderr


def test_missing_file_and_syntax_error(tmp_path: Path) -> None:
    missing = runner.invoke(app, ["ground", str(tmp_path / "nope.rules")])
    assert missing.exit_code == 1 and "does not exist" in missing.stderr
    broken = tmp_path / "broken.rules"
    broken.write_text("domain x\nDecisionRule {\n", "utf-8")
    result = runner.invoke(app, ["ground", str(broken)])
    assert result.exit_code == 1 and "Traceback" not in result.output
