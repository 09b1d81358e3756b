"""Fixtures the planner tests share: the toolbox task and a tiny one-item choice task."""

from __future__ import annotations

import pytest
from testsupport import DOMAINS, load_task, task_from_text

from relplan.ground.task import GroundTask

# fix reaches the goal (return 10 - 1 = 9); smash is a dead end (-1 - 10 = -11); flip is a
# fair coin that changes nothing that matters (-1 per flip).
TINY = """
domain choice
types { item }
objects { A : item }
predicates { (done item) (broken item) (heads item) (tails item) }
options { wait = off horizon = 6 }
rewards { goal = 10 step_cost = 1 dead_end = 10 }
DecisionRule fix { X: item { (done X)! (broken X)! } { (done X) } }
DecisionRule smash { X: item { (done X)! (broken X)! } { (broken X) } }
DecisionRule flip { X: item { (done X)! (broken X)! }
  { (heads X) (tails X)! } { (tails X) (heads X)! } p=[.5 .5] }
start { }
goal { (done A) }
deadend { X: item { (broken X) } }
"""


# Module scope, as each test file had it: no task is shared between test files.
@pytest.fixture(scope="module")
def tiny() -> GroundTask:
    return task_from_text(TINY, "tiny.rules")


@pytest.fixture(scope="module")
def toolbox() -> GroundTask:
    return load_task(DOMAINS / "toolbox.rules")
