"""Helpers the test modules share (importable because pytest puts `tests/` on the path)."""

from __future__ import annotations

import functools
from pathlib import Path

from relplan.ground import DEFAULT_MAX_GROUNDINGS, GroundTask, ground
from relplan.lang import load_file, load_text

ROOT = Path(__file__).resolve().parents[1]
DOMAINS = ROOT / "domains"


def whole_tasks() -> list[Path]:
    """Every `domains/**/*.rules` that is a whole task (shared fragments in `lib/` aside)."""
    return sorted(
        p for p in DOMAINS.rglob("*.rules") if "lib" not in p.relative_to(DOMAINS).parts[:-1]
    )


def load_task(
    path: Path, text: str | None = None, max_groundings: int = DEFAULT_MAX_GROUNDINGS
) -> GroundTask:
    """Ground the file at ``path`` (or ``text``, reported under that name); it must be valid."""
    result = load_file(path) if text is None else load_text(text, name=str(path))
    assert result.ok, [d.headline() for d in result.diagnostics if d.is_error]
    assert result.domain is not None
    return ground(result.domain, max_groundings)


def task_from_text(text: str) -> GroundTask:
    return load_task(Path("<string>"), text, 10**6)


@functools.cache
def domain_task(path: Path) -> GroundTask:
    """A domain file's grounded task, grounded once per test session."""
    return load_task(path)
