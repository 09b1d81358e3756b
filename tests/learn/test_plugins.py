"""Third-party heuristics: a tiny plugin "installed" through a dist-info with entry points."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from relplan.plan.heuristic import (
    ENTRY_POINT_GROUP,
    HeuristicError,
    HeuristicRequest,
    known_heuristics,
    make_heuristic,
)
from relplan.sim.batch import BatchState

PLUGIN = """
import numpy as np


class Constant:
    kind = "state"

    def __init__(self, name, value):
        self.name = name
        self.value = value

    def state_values(self, bs, applicable):
        return np.where(bs.done, 0.0, self.value)

    def action_values(self, bs, applicable):
        raise NotImplementedError


def make_constant(name, request):
    return Constant(name, 42.0 + request.seed)


def make_broken(name, request):
    return object()
"""


def install(site: Path, entry_points: str) -> None:
    (site / "relplan_tinyplugin.py").write_text(PLUGIN)
    info = site / "relplan_tinyplugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: relplan-tinyplugin\nVersion: 0.1\n"
    )
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{entry_points}")


@pytest.fixture()
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_entry_point_heuristic_is_found_and_built(site: Path, toolbox) -> None:
    install(
        site,
        "tiny-constant = relplan_tinyplugin:make_constant\n"
        "tiny-broken = relplan_tinyplugin:make_broken\n"
        "tiny-missing = relplan_tinyplugin:no_such_factory\n",
    )
    names = known_heuristics()
    assert "tiny-constant" in names and names[:2] == ["none", "exact"]
    h = make_heuristic("tiny-constant", HeuristicRequest(task=toolbox, seed=1))
    assert h.name == "tiny-constant" and h.kind == "state"
    bs = BatchState.empty(3, toolbox.n_facts)
    bs.success[2] = True
    assert h.state_values(bs, np.ones((3, toolbox.n_decisions), bool)).tolist() == [43, 43, 0]
    with pytest.raises(HeuristicError, match="kind"):
        make_heuristic("tiny-broken", HeuristicRequest(task=toolbox))
    with pytest.raises(HeuristicError, match="failed to load"):
        make_heuristic("tiny-missing", HeuristicRequest(task=toolbox))


def test_unknown_name_lists_the_known_ones(toolbox) -> None:
    with pytest.raises(HeuristicError) as exc:
        make_heuristic("no-such-heuristic", HeuristicRequest(task=toolbox))
    assert "ridge-F" in (exc.value.hint or "")


def test_ridge_names_resolve_to_the_learning_factory(toolbox, toolbox_data) -> None:
    h = make_heuristic("ridge-FF2", HeuristicRequest(task=toolbox, data=toolbox_data, quiet=True))
    assert h.name == "ridge-FF2" and h.kind == "state"
