"""Append-as-you-go result files: JSON Lines keyed by task, the basis of resuming.

Every finished task appends one line ``{"key": ..., "spec": ..., ...}`` with a single
``write`` followed by ``flush`` and ``fsync``, so an interrupted experiment leaves a file
whose complete lines are all valid. ``spec`` is the hash of everything that decides the
task's numbers (settings, seed, domain, upstream data); on a rerun a line is reused only
if both its key and its spec still match, so editing a config recomputes exactly the tasks
it changed. A torn last line (the process was killed mid-write) and stale lines are
dropped by rewriting the file atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from relplan import atomic


class ResultStore:
    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[str, dict[str, Any]] = {}
        self.dropped = 0  # unreadable or stale lines removed on open
        self._fh: Any = None

    def open(
        self, valid: Callable[[dict[str, Any]], bool] | dict[str, str] | None = None
    ) -> ResultStore:
        """Load the existing lines and keep the valid ones: ``valid(row)`` is true, or
        ``valid[key]`` is the row's spec (all rows when ``valid`` is None); then reopen the
        file for appending."""
        check = _by_spec(valid) if isinstance(valid, dict) else valid

        kept: list[str] = []
        rewrite = False
        if self.path.exists():
            with self.path.open("r", encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    try:
                        row = json.loads(line)
                        key = row["key"]
                        row["spec"]
                    except (json.JSONDecodeError, KeyError, TypeError):
                        rewrite = True
                        self.dropped += 1
                        continue
                    if not line.endswith("\n") or (check is not None and not check(row)):
                        rewrite = True
                        self.dropped += 1
                        continue
                    if key in self.rows:  # a duplicate (two runs raced): keep the first
                        rewrite = True
                        continue
                    self.rows[key] = row
                    kept.append(line)
        if rewrite:
            atomic_write_text(self.path, "".join(kept))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("a", encoding="utf-8")
        return self

    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def append(self, row: dict[str, Any]) -> None:
        if self._fh is None:
            raise RuntimeError("store is not open")
        line = json.dumps(row, sort_keys=True, allow_nan=False) + "\n"
        self._fh.write(line)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows[row["key"]] = row

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _by_spec(specs: dict[str, str]) -> Callable[[dict[str, Any]], bool]:
    def check(row: dict[str, Any]) -> bool:
        return specs.get(row["key"]) == row["spec"]

    return check


def atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.atomic_write_text(path, text)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.atomic_write_bytes(path, data)
