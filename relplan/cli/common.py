"""Helpers the commands share: loading a domain with diagnostics printed, grounding."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from relplan.cli.app import err
from relplan.ground import DEFAULT_MAX_GROUNDINGS, GroundTask, ground

if TYPE_CHECKING:
    from relplan.lang import ast as A
    from relplan.lang.load import LoadResult

# The language package (pydantic, lark) and the grounder are imported in the functions that
# use them: `relplan --help` and the commands that need neither must not pay for them.


class Format(StrEnum):
    """The --format choice of every command that can print text or JSON."""

    text = "text"
    json = "json"


class Ties(StrEnum):
    """The --ties choice of the commands that plan with mc: how equal Q estimates are broken."""

    random = "random"
    first = "first"


TIES_HELP = (
    "mc: equal Q estimates go to a random one of them (relplan's default) or to the first, "
    "the lowest decision index: WAIT, then the grounder's order. The C++ original (rai's "
    "FOL_World with a flat MC driver) took the first maximum; the thesis configs in "
    "experiments/ use first."
)


def print_diagnostics(result: LoadResult, warnings: bool = True) -> None:
    from relplan.lang.diagnostics import render

    for d in result.diagnostics:
        if d.is_error or warnings:
            err.print(render(d, result.sources.get(d.span.file)), markup=False, highlight=False)


def load_or_exit(path: Path, warnings: bool = False) -> A.Domain:
    """Load and check a domain; on errors print them and exit 1."""
    from relplan.lang.load import load_file

    result = load_file(path)
    if not result.ok:
        print_diagnostics(result)
        raise typer.Exit(1)
    if warnings:
        print_diagnostics(result)
    assert result.domain is not None
    return result.domain


def ground_or_exit(path: Path, max_groundings: int = DEFAULT_MAX_GROUNDINGS) -> GroundTask:
    from relplan.ground.grounder import GroundingError
    from relplan.lang.diagnostics import render

    domain = load_or_exit(path)
    try:
        return ground(domain, max_groundings)
    except GroundingError as exc:
        err.print(render(exc.diagnostic, _source(exc.diagnostic.span.file)), markup=False)
        raise typer.Exit(1) from None


def _source(file: str) -> str | None:
    try:
        return Path(file).read_text("utf-8")
    except (OSError, UnicodeDecodeError):
        return None


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM (a job scheduler's, ``kill``) raises KeyboardInterrupt
    like Ctrl-C, so that ``finally`` blocks run: a worker pool is shut down instead of
    left behind when the main process dies. Outside the main thread it does nothing.
    Raised inside numba's rollout kernel, the interrupt arrives as a SystemError:
    catch with :func:`is_interrupt`."""

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (e.g. a test runner's worker)
        yield
        return
    try:
        yield
    finally:
        # None: the old handler was not installed from Python; the default is the best guess
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def is_interrupt(exc: BaseException) -> bool:
    """``exc`` is, or was caused by, a KeyboardInterrupt.

    numba's dispatcher turns an exception raised while it calls back into Python into a
    SystemError ("returned a result with an exception set") chained to it, so a Ctrl-C that
    lands inside a rollout kernel call arrives as such a SystemError."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False
