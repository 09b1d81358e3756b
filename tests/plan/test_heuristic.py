"""The heuristic protocol: registry, entry points, errors, the none and exact heuristics."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from relplan.plan import heuristic as H
from relplan.plan.heuristic import (
    BUILTIN_HEURISTICS,
    Heuristic,
    HeuristicError,
    HeuristicRequest,
    known_heuristics,
    make_heuristic,
    masked_max,
)
from relplan.plan.protocol import make_simulator_for


def test_builtins_are_listed_and_lazy():
    assert list(BUILTIN_HEURISTICS)[:2] == ["none", "exact"]
    for name in ("ridge-F", "ridge-FF2", "ridge-FA", "ridge-FF2A"):
        assert BUILTIN_HEURISTICS[name] == "relplan.learn.heuristic:make_ridge_heuristic"
    assert set(BUILTIN_HEURISTICS) <= set(known_heuristics())


def test_unknown_name_lists_the_known_ones(toolbox):
    with pytest.raises(HeuristicError) as info:
        make_heuristic("nonesuch", HeuristicRequest(task=toolbox))
    assert "unknown heuristic 'nonesuch'" in info.value.message
    assert "none" in info.value.hint and "ridge-F" in info.value.hint


def test_none_heuristic(toolbox):
    h = make_heuristic("none", HeuristicRequest(task=toolbox))
    assert isinstance(h, Heuristic) and h.kind == "state"
    sim = make_simulator_for(toolbox)
    bs = sim.reset(3, np.random.default_rng(0))
    app = sim.applicable(bs)
    assert h.state_values(bs, app).tolist() == [0.0, 0.0, 0.0]
    q = h.action_values(bs, app)
    assert (q[app] == 0).all() and np.isneginf(q[~app]).all()


def test_masked_max():
    v = np.array([[1.0, 5.0, 3.0], [2.0, 2.0, 2.0]])
    app = np.array([[True, False, True], [False, False, False]])
    assert masked_max(v, app).tolist() == [3.0, 0.0]


def _write_plugin(root: Path) -> None:
    """A tiny installed distribution with one heuristic entry point."""
    (root / "tinyplug.py").write_text(
        "import numpy as np\n"
        "class Seven:\n"
        "    kind = 'state'\n"
        "    def __init__(self, name): self.name = name\n"
        "    def state_values(self, bs, applicable): return np.where(bs.done, 0.0, 7.0)\n"
        "    def action_values(self, bs, applicable): raise NotImplementedError\n"
        "def make(name, request): return Seven(name)\n"
        "def broken(name, request):\n"
        "    from relplan.plan.heuristic import HeuristicError\n"
        "    raise HeuristicError('model file is damaged', 'refit it')\n"
        "class Odd:\n"
        "    name, kind = 'odd', 'vector'\n"
        "def odd(name, request): return Odd()\n"
    )
    dist = root / "tinyplug-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: tinyplug\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[relplan.heuristics]\n"
        "seven = tinyplug:make\n"
        "broken = tinyplug:broken\n"
        "odd = tinyplug:odd\n"
        "missing = tinyplug:nothing_here\n"
    )


def test_entry_point_heuristics(tmp_path, monkeypatch, toolbox):
    _write_plugin(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert {"seven", "broken"} <= set(known_heuristics())
    h = make_heuristic("seven", HeuristicRequest(task=toolbox))
    sim = make_simulator_for(toolbox)
    bs = sim.reset(2, np.random.default_rng(0))
    assert h.name == "seven" and h.state_values(bs, sim.applicable(bs)).tolist() == [7.0, 7.0]
    with pytest.raises(HeuristicError, match="damaged") as info:
        make_heuristic("broken", HeuristicRequest(task=toolbox))
    assert info.value.hint == "refit it"
    with pytest.raises(HeuristicError, match="kind"):
        make_heuristic("odd", HeuristicRequest(task=toolbox))
    with pytest.raises(HeuristicError, match="failed to load"):
        make_heuristic("missing", HeuristicRequest(task=toolbox))
    sys.modules.pop("tinyplug", None)


def test_broken_builtin_is_a_heuristic_error(monkeypatch, toolbox):
    monkeypatch.setitem(BUILTIN_HEURISTICS, "ghost", "relplan.no_such_module:factory")
    with pytest.raises(HeuristicError, match="not available"):
        make_heuristic("ghost", HeuristicRequest(task=toolbox))


def test_exact_heuristic_matches_the_solver(toolbox):
    exact = pytest.importorskip("relplan.plan.exact")
    h = make_heuristic("exact", HeuristicRequest(task=toolbox))
    assert h.kind == "action"
    assert make_heuristic("exact", HeuristicRequest(task=toolbox)).solution is h.solution  # cached
    sol = exact.solve(toolbox)
    sim = make_simulator_for(toolbox)
    rng = np.random.default_rng(0)
    bs = sim.reset(4, rng)
    for _ in range(3):  # a few random steps, so that the rows differ
        app = sim.applicable(bs)
        sim.step(bs, np.array([np.flatnonzero(r)[0] if r.any() else 0 for r in app]), rng)
    app = sim.applicable(bs)
    v = h.state_values(bs, app)
    q = h.action_values(bs, app)
    for b in range(len(bs)):
        if bs.done[b]:
            assert v[b] == 0.0
            continue
        state = bs.state(b)
        assert v[b] == pytest.approx(sol.value(state))
        qs = sol.q_values(state)
        assert set(np.flatnonzero(np.isfinite(q[b])).tolist()) == set(qs)
        assert v[b] == pytest.approx(max(qs.values()))
    assert np.isneginf(q[~app]).all()


def test_exact_heuristic_reports_states_outside_the_solution(toolbox):
    pytest.importorskip("relplan.plan.exact")
    h = make_heuristic("exact", HeuristicRequest(task=toolbox))
    sim = make_simulator_for(toolbox)
    bs = sim.reset(1, np.random.default_rng(0))
    bs.facts[0, :] = True  # no reachable state has every fact
    with pytest.raises(HeuristicError, match="never reached"):
        h.state_values(bs, sim.applicable(bs))


def test_solver_failure_is_a_heuristic_error(monkeypatch, toolbox):
    exact = pytest.importorskip("relplan.plan.exact")

    def boom(task):
        raise exact.SolverError("too many states", "use a smaller domain")

    monkeypatch.setattr(exact, "solve", boom)
    monkeypatch.setattr(H, "_SOLUTIONS", {})
    with pytest.raises(HeuristicError, match="too many states") as info:
        make_heuristic("exact", HeuristicRequest(task=toolbox))
    assert info.value.hint == "use a smaller domain"
