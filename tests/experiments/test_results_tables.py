"""experiments/results_tables.py: the tables of docs/results.md come from the committed data."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "results-data"

COLUMNS = [
    "planner", "label", "rollout_dead_ends", "rollouts", "runs", "successes", "success_rate",
    "success_se", "dead_ends", "truncated", "mean_steps", "sd_steps", "mean_return",
    "seconds_per_decision", "cpu_seconds_per_decision", "seconds_per_run",
]  # fmt: skip


@pytest.fixture(scope="module")
def tables() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "results_tables", ROOT / "experiments" / "results_tables.py"
    )
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["results_tables"] = module
    spec.loader.exec_module(module)
    return module


def _summary(folder: Path, rows: list[dict[str, object]]) -> Path:
    folder.mkdir()
    with (folder / "summary.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "0") for c in COLUMNS})
    return folder


def _row(successes: int, mean: str, sd: str, truncated: int = 0) -> dict[str, object]:
    return {
        "planner": "mc", "label": "standard MC", "rollout_dead_ends": "False",
        "rollouts": 10, "runs": 100, "successes": successes,
        "success_rate": successes / 100, "dead_ends": 100 - successes - truncated,
        "truncated": truncated, "mean_steps": mean, "sd_steps": sd, "mean_return": -61.6,
        "cpu_seconds_per_decision": 0.00116,
    }  # fmt: skip


def test_planning_row(tables: ModuleType, tmp_path: Path) -> None:
    folder = _summary(tmp_path / "a", [_row(96, "43.39", "19.70", truncated=4)])
    lines = tables.planning_table(folder, None, False)
    assert lines[2] == (
        "| standard MC | 10 | 96 % | 0 (4 hit the horizon) | 43.4 ± 19.7 | −61.6 | 1.16 |"
    )
    none = _summary(tmp_path / "b", [_row(0, "nan", "nan")])
    assert "| 0 % | 100 | – |" in tables.planning_table(none, None, False)[2]


def test_wilson_interval(tables: ModuleType) -> None:
    lo, hi = tables.wilson(96, 100)
    assert (round(lo, 4), round(hi, 4)) == (0.9016, 0.9843)
    assert tables.wilson(100, 100)[1] == 1.0


def test_compare_flags(tables: ModuleType, tmp_path: Path) -> None:
    old = _summary(tmp_path / "old", [_row(96, "43.4", "19.7")])
    inside = _summary(tmp_path / "in", [_row(92, "40.0", "19.0")])
    outside = _summary(tmp_path / "out", [_row(28, "25.8", "9.5")])
    row_in = tables.compare_table(inside, old, False)[2]
    assert row_in == "| standard MC | 10 | 92 % / 96 % [90, 98] | – | 40.0 / 43.4 ± 3.9 | – |"
    row_out = tables.compare_table(outside, old, False)[2]
    assert row_out.count("beyond, differs") == 2
    assert tables.compare_table(outside, old, False)[-1].endswith(
        "success beyond the old CI in 1, steps beyond it in 1."
    )


def test_missing_folder_is_a_clear_error(tables: ModuleType, tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=r"summary\.csv not found"):
        tables.main(["planning", str(tmp_path)])


def test_results_md_tables_are_the_committed_data(tables: ModuleType) -> None:
    """Every row the script prints from docs/results-data is in docs/results.md."""
    text = (ROOT / "docs" / "results.md").read_text()
    printed = tables.planning_table(
        DATA / "thesis-planning", DATA / "thesis-planning-random-ties", False
    ) + tables.chi_table(DATA / "thesis-features", DATA / "thesis-features-random-ties")
    missing = [line for line in printed if line not in text]
    assert not missing, missing
