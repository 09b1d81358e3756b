"""Cross-check with external planners: on deterministic, non-durative domains the
optimal plan length that pyperplan (A* + LM-cut on the STRIPS export) and Fast Downward
(A* + blind on the full export, through unified-planning) find equals `relplan solve`'s
`min_decisions`, and the external plan, replayed in the reference interpreter, reaches
the goal. Skipped with a reason where a package does not install (extra `interop`)."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import pytest

from relplan.ground import GroundTask, ground
from relplan.interop.pddl import PddlExport, export_pddl
from relplan.lang.load import parse_file
from relplan.plan.exact import solve
from relplan.sim import reference as R

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"
STRIPS_DOMAINS = [ROOT / "domains" / "gripper.rules", ROOT / "domains" / "blocks.rules"]
FULL_DOMAINS = [*STRIPS_DOMAINS, DATA / "relay.rules"]  # relay has world rules


def export_to(tmp_path: Path, path: Path, flavor: str) -> tuple[GroundTask, PddlExport, Path, Path]:
    domain = parse_file(path)
    e = export_pddl(domain, flavor)
    (tmp_path / "domain.pddl").write_text(e.domain)
    (tmp_path / "problem.pddl").write_text(e.problem)
    return ground(domain), e, tmp_path / "domain.pddl", tmp_path / "problem.pddl"


def replay(task: GroundTask, decisions: list[str]) -> bool:
    """Play the decisions in the reference interpreter; True if the last reaches the goal."""
    assert all(task.decisions[i].deterministic for i in range(task.n_decisions))
    draws = R.RngDraws(np.random.default_rng(0))
    state = R.reset(task, draws)
    for k, name in enumerate(decisions):
        index = task.decision_index(name)
        assert index in R.applicable(task, state), f"{name} is not applicable at step {k}"
        step = R.step(task, state, index, draws)
        assert not step.dead_end
        if step.success:
            return k == len(decisions) - 1
        state = step.state
    return False


@pytest.mark.parametrize("path", STRIPS_DOMAINS, ids=lambda p: p.stem)
def test_pyperplan_optimum_equals_relplan_solve(tmp_path: Path, path: Path) -> None:
    planner = pytest.importorskip(
        "pyperplan.planner", reason="pyperplan (extra `interop`) not installed"
    )
    logging.getLogger().setLevel(logging.WARNING)  # pyperplan logs every search at INFO
    task, e, d, p = export_to(tmp_path, path, "strips")
    ops = planner.search_plan(
        str(d), str(p), planner.SEARCHES["astar"], planner.HEURISTICS["lmcut"]
    )
    assert ops is not None, "pyperplan found no plan"
    plan = [(op.name.strip("()").split()[0], op.name.strip("()").split()[1:]) for op in ops]
    decisions = e.decisions(plan)
    assert len(decisions) == solve(task).min_decisions
    assert replay(task, decisions)


@pytest.mark.parametrize("path", FULL_DOMAINS, ids=lambda p: p.stem)
def test_fast_downward_optimum_equals_relplan_solve(tmp_path: Path, path: Path) -> None:
    pytest.importorskip(
        "up_fast_downward", reason="up-fast-downward (extra `interop`) not installed"
    )
    up = pytest.importorskip("unified_planning.shortcuts", reason="unified-planning not installed")
    from unified_planning.io import PDDLReader

    up.get_environment().credits_stream = None
    task, e, d, p = export_to(tmp_path, path, "full")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem = PDDLReader().parse_problem(str(d), str(p))
        # A* with the blind heuristic is optimal and, unlike LM-cut, supports the
        # conditional effects of the settle phase; decisions cost 1, the phase 0.
        params = {"fast_downward_search_config": "astar(blind())"}
        with up.OneshotPlanner(name="fast-downward", params=params) as planner:
            result = planner.solve(problem)
    assert result.plan is not None, result.status
    plan = [(a.action.name, [str(x) for x in a.actual_parameters]) for a in result.plan.actions]
    decisions = e.decisions(plan)
    assert len(decisions) == solve(task).min_decisions
    assert replay(task, decisions)
