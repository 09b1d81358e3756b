"""The append-as-you-go result file behind resuming."""

from __future__ import annotations

import json
from pathlib import Path

from relplan.experiments.store import ResultStore


def test_append_reopen_and_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "runs.jsonl"
    with ResultStore(path).open() as s:
        s.append({"key": "a", "spec": "1", "x": 1})
        s.append({"key": "b", "spec": "1", "x": 2})
    with path.open("a") as fh:
        fh.write('{"key": "c", "spec": "1", "x"')  # killed mid-write
    s = ResultStore(path).open()
    assert set(s.rows) == {"a", "b"} and s.dropped == 1
    s.append({"key": "c", "spec": "1", "x": 3})
    s.close()
    lines = path.read_text().splitlines()
    assert [json.loads(x)["key"] for x in lines] == ["a", "b", "c"]  # every line valid


def test_stale_specs_are_dropped(tmp_path: Path) -> None:
    path = tmp_path / "runs.jsonl"
    with ResultStore(path).open() as s:
        s.append({"key": "a", "spec": "old", "x": 1})
        s.append({"key": "b", "spec": "same", "x": 2})
    s = ResultStore(path).open({"a": "new", "b": "same"})
    s.close()
    assert set(s.rows) == {"b"} and s.dropped == 1
    assert [json.loads(x)["key"] for x in path.read_text().splitlines()] == ["b"]
