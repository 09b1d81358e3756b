"""Helpers the test modules share (importable because pytest puts `tests/` on the path)."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from relplan.ground import DEFAULT_MAX_GROUNDINGS, GroundTask, ground
from relplan.lang import load_file, load_text
from relplan.lang.ast import Domain
from relplan.lang.load import LoadResult

ROOT = Path(__file__).resolve().parents[1]
DOMAINS = ROOT / "domains"
TOOLBOX = str(DOMAINS / "toolbox.rules")  # as a command-line argument


def whole_tasks() -> list[Path]:
    """Every `domains/**/*.rules` that is a whole task (shared fragments in `lib/` aside)."""
    return sorted(
        p for p in DOMAINS.rglob("*.rules") if "lib" not in p.relative_to(DOMAINS).parts[:-1]
    )


def valid(result: LoadResult) -> Domain:
    """The domain of a load that must succeed; else the test fails listing the errors."""
    assert result.ok, [d.headline() for d in result.diagnostics if d.is_error]
    assert result.domain is not None
    return result.domain


def load_task(
    path: Path, text: str | None = None, max_groundings: int = DEFAULT_MAX_GROUNDINGS
) -> GroundTask:
    """Ground the file at ``path`` (or ``text``, reported under that name); it must be valid."""
    result = load_file(path) if text is None else load_text(text, name=str(path))
    return ground(valid(result), max_groundings)


def task_from_text(
    text: str, name: str = "<string>", max_groundings: int = DEFAULT_MAX_GROUNDINGS
) -> GroundTask:
    """Ground a valid domain given as text (``name`` is the file name its diagnostics give)."""
    return load_task(Path(name), text, max_groundings)


def courier_task(highway: str | None = None) -> GroundTask:
    """courier-deadline.rules grounded; with ``highway`` (a duration, e.g.
    ``exponential(2.6)``) in place of its highway's ``discrete(1.0 9.0 p=[.8 .2])``."""
    text = (DOMAINS / "courier-deadline.rules").read_text()
    if highway is not None:
        assert "discrete(1.0 9.0 p=[.8 .2])" in text
        text = text.replace("discrete(1.0 9.0 p=[.8 .2])", highway)
    return task_from_text(text, "courier.rules")


@functools.cache
def domain_task(path: Path) -> GroundTask:
    """A domain file's grounded task, grounded once per test session."""
    return load_task(path)


class StrictRunner(CliRunner):
    """A CliRunner that lets exceptions through: a crash fails the test with its traceback
    instead of passing as exit code 1 (CliRunner's default catches it)."""

    def invoke(self, *args, catch_exceptions: bool = False, **kwargs):  # type: ignore[override]
        return super().invoke(*args, catch_exceptions=catch_exceptions, **kwargs)


runner = StrictRunner()  # the CLI tests' runner (it keeps no state between invocations)


def experiment_output(tmp_path_factory: pytest.TempPathFactory, name: str, config: str) -> Path:
    """The output folder of an experiment config (TOML text) run serially without figures,
    in a fresh temporary folder (for a module-scoped fixture)."""
    from relplan.experiments import run_experiment  # here: most test modules need none of it

    folder = tmp_path_factory.mktemp(f"{name}-exp")
    path = folder / f"{name}.toml"
    path.write_text(config)
    run_experiment(path, folder / "out", executor="serial", figures=False)
    return folder / "out"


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


def default_planner(task: GroundTask):
    """``relplan run``'s default planner for ``task`` (relplan.plan.defaults.DEFAULT)."""
    from relplan.plan.defaults import DEFAULT, build_planner
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    h = None
    if DEFAULT.heuristic != "none":
        h = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
    return build_planner(task, DEFAULT, h)


# -- small domains several test modules share ----------------------------------------------

# The kit domain of docs/diagnostics.md: small and valid. The diagnostic and lint tests edit
# it into one bad file per code, MARK in the edited text marking where the report points.
KIT = """\
domain kit
types { agent, tool }
objects {
  A, B : agent
  T : tool
}
predicates {
  (free agent)
  (has agent tool)
}
activities { (taking agent tool) }
options { wait = on }
rewards { goal = 10 }
DecisionRule take {
  X: agent, Y: tool
  { (free X) (has X Y)! (taking X Y)! }
  { (taking X Y)=1.0 (free X)! }
}
Rule {
  X: agent, Y: tool
  { (Terminate taking X Y) }
  { (Terminate taking X Y)! (taking X Y)! (has X Y) (free X) }
}
start { (free A) (free B) }
goal { (has A T) }
"""
MARK = "@@"


def edit_kit(*pairs: tuple[str, str]) -> str:
    """KIT with each ``(old, new)`` replacement made; each ``old`` must occur exactly once."""
    text = KIT
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def marked(text: str) -> tuple[str, int, int]:
    """The text without its first MARK, and the mark's 1-based line and column."""
    at = text.index(MARK)
    line = text.count("\n", 0, at) + 1
    col = at - (text.rfind("\n", 0, at) + 1) + 1
    return text.replace(MARK, "", 1), line, col


# World rules that undo each other forever once `start` fires: forward chaining never
# reaches a fixpoint (a ChainingError in the library, exit 1 with a message in the CLI).
CHAINING_LOOP = """\
domain loop
types { item }
objects { A : item }
predicates { (on item) (go item) }
options { wait = on horizon = 5 }
rewards { goal = 1 step_cost = 1 }
DecisionRule start { X: item { (go X)! } { (go X) } }
Rule { X: item { (go X) (on X)! } { (on X) } }
Rule { X: item { (go X) (on X) } { (on X)! } }
start { }
goal { (on A) (go A)! }
"""

# A task without a goal literal: the relaxation heuristics have no distance to estimate.
NO_GOAL = """
domain nogoal
types { item }
objects { A : item }
predicates { (done item) }
options { wait = off }
rewards { goal = 1 step_cost = 1 }
DecisionRule fix { X: item { (done X)! } { (done X) } }
start { }
"""


class Optimist:
    """A state heuristic with V̂ = 100 for every live state (0 for a finished one): the
    planners' leaf values must follow it."""

    name, kind = "optimist", "state"

    def state_values(self, bs, applicable):
        return np.where(bs.done, 0.0, 100.0)

    def action_values(self, bs, applicable):
        raise NotImplementedError


# two items; for each a safe activity in two stages, or a one-stage shortcut that breaks
# the item (a dead end) with probability 0.4 when it ends
SHORTCUT = """
domain shortcut
types { agent, item }
objects { R1, R2 : agent  A, B : item }
predicates { (half item) (done item) (broken item) (busy thing) }
activities { (safe agent item) (risky agent item) }
options { wait = on horizon = 30 }
rewards { goal = 100 step_cost = 1 dead_end = 100 }
DecisionRule start_safe { G: agent, X: item
  { (busy G)! (busy X)! (done X)! (broken X)! } { (safe G X)=1.0 (busy G) (busy X) } }
Rule end_safe { G: agent, X: item { (Terminate safe G X) (half X)! }
  { (Terminate safe G X)! (safe G X)! (busy G)! (busy X)! (half X) } }
Rule end_safe_again { G: agent, X: item { (Terminate safe G X) (half X) }
  { (Terminate safe G X)! (safe G X)! (busy G)! (busy X)! (half X)! (done X) } }
DecisionRule start_risky { G: agent, X: item
  { (busy G)! (busy X)! (done X)! (half X)! (broken X)! } { (risky G X)=1.0 (busy G) (busy X) } }
Rule end_risky { G: agent, X: item { (Terminate risky G X) }
  { (Terminate risky G X)! (risky G X)! (busy G)! (busy X)! (done X) }
  { (Terminate risky G X)! (risky G X)! (busy G)! (busy X)! (broken X) }
  p=[.6 .4] }
start { }
goal { (done A) (done B) }
deadend { X: item { (broken X) } }
"""
