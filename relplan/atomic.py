"""Atomic file writes: a crash or Ctrl-C never leaves a half-written output file.

Everything relplan writes (formatted rules, converted files, datasets, models, figures,
experiment results) goes through :func:`atomic_file`: the data is written to a temporary
file in the target's directory, flushed to disk, given the permissions an ordinary
``open()`` would give (``mkstemp`` makes files private) -- or the existing target's, when
it is replaced -- and renamed over the target (``os.replace`` is atomic on one file
system). On an exception the temporary file is removed and the target is untouched.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish(tmp: Path | str, path: Path | str) -> None:
    """Rename a finished temporary file over ``path`` with ordinary permissions: the
    replaced file's mode if there is one, else what ``open()`` would create."""
    target = Path(path)
    try:
        mode = target.stat().st_mode & 0o7777
    except OSError:
        mode = 0o666 & ~_umask()
    os.chmod(tmp, mode)
    os.replace(tmp, target)


def temporary_beside(path: Path) -> tuple[int, Path]:
    """A new temporary file (descriptor, path) in ``path``'s directory."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    return fd, Path(tmp)


@contextmanager
def atomic_file(path: Path | str, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file for writing; on a clean exit it replaces ``path``.

    ``mode`` is ``"wb"`` or ``"w"`` (text: UTF-8, ``\\n`` line ends).
    """
    target = Path(path)
    fd, tmp = temporary_beside(target)
    try:
        if "b" in mode:
            fh: IO = os.fdopen(fd, mode)
        else:
            fh = os.fdopen(fd, mode, encoding="utf-8", newline="\n")
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    with atomic_file(path, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: Path | str, text: str) -> None:
    with atomic_file(path, "w") as fh:
        fh.write(text)
