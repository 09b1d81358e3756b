"""Helpers the test modules share (importable because pytest puts `tests/` on the path)."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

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


class StrictRunner(CliRunner):
    """A CliRunner that lets exceptions through: a crash fails the test with its traceback
    instead of passing as exit code 1 (CliRunner's default catches it)."""

    def invoke(self, *args, catch_exceptions: bool = False, **kwargs):  # type: ignore[override]
        return super().invoke(*args, catch_exceptions=catch_exceptions, **kwargs)


@functools.cache
def optimal_decisions(path: Path, samples: int = 400) -> tuple[float, float, int]:
    """(mean, sd, minimum) of the number of decisions an optimal policy takes on a domain
    file: the exact solver's expectation and minimum, and the sd of ``samples`` sampled
    optimal trajectories (seed 0; on toolbox 13.56, 1.03, 13)."""
    from relplan.plan.exact import solve

    sol = solve(domain_task(path))
    rng = np.random.default_rng(0)
    lengths = [len(sol.sample_trajectory(rng).steps) for _ in range(samples)]
    return sol.expected_decisions, float(np.std(lengths, ddof=1)), sol.min_decisions


def near_optimal_steps(path: Path, episodes: int, z: float = 3.29) -> tuple[int, float]:
    """Bounds on the mean number of decisions over ``episodes`` episodes of a planner that
    plays optimally: from the minimum to the expectation plus ``z`` standard errors (a
    planner that plays optimally exceeds it with probability 0.0005 for z = 3.29, in the
    normal approximation)."""
    mean, sd, least = optimal_decisions(path)
    return least, mean + z * sd / math.sqrt(episodes)
