"""relplan.atomic: all-or-nothing writes with ordinary file permissions."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from relplan.atomic import atomic_file, atomic_write_bytes, atomic_write_text


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_new_file_gets_the_permissions_open_would_give(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x\n")
    finally:
        os.umask(mask)
    assert (tmp_path / "a.txt").read_text() == "x\n"
    assert _mode(tmp_path / "a.txt") == 0o644  # not mkstemp's private 0600


def test_replacing_keeps_the_existing_files_mode(tmp_path: Path) -> None:
    target = tmp_path / "b.rules"
    target.write_text("old")
    target.chmod(0o640)
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new" and _mode(target) == 0o640


def test_an_exception_leaves_the_target_untouched_and_no_temp_file(tmp_path: Path) -> None:
    target = tmp_path / "c.json"
    target.write_text("complete")
    with pytest.raises(KeyboardInterrupt):
        with atomic_file(target, "w") as fh:
            fh.write("half")
            raise KeyboardInterrupt
    assert target.read_text() == "complete"
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]
