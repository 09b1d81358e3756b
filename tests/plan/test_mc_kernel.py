"""`mc` with the numba rollout kernel against `mc` on the numpy engine loop: the same
decisions, Q estimates, visit counts and whole episodes, for every domain and option."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS, domain_task, whole_tasks

from relplan.ground import GroundTask
from relplan.plan.episode import run_episode
from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import Decision, make_simulator_for, uniform_choice
from relplan.sim import kernel as K
from relplan.sim.batch import BatchState

# the comparisons need numba; the fallback test below runs without it
needs_numba = pytest.mark.skipif(not K.HAVE_NUMBA, reason="numba is not installed")

WHOLE = whole_tasks()
task_of = domain_task


class StateHeuristic:
    """A deterministic V̂ that depends on each row's facts, time and steps: any row mix-up
    or batching difference between the two paths would show in the returns."""

    name = "facts-count"
    kind = "state"

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        v = 0.37 * bs.facts.sum(1) - 0.11 * bs.time + 0.05 * applicable.sum(1) - 0.01 * bs.steps
        return np.where(bs.done, 0.0, v)

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def states(task: GroundTask, n: int, seed: int) -> list[BatchState]:
    """``n`` live one-row states met on a random walk."""
    sim = make_simulator_for(task, "fast")
    rng = np.random.default_rng(seed)
    out: list[BatchState] = []
    row = sim.reset(1, rng)
    while len(out) < n:
        if row.done.all():
            row = sim.reset(1, rng)
        app = sim.applicable(row)
        if not app.any():
            row = sim.reset(1, rng)
            continue
        out.append(row.copy())
        sim.step(row, uniform_choice(app, rng), rng)
    return out


def same_decision(a: Decision, b: Decision) -> None:
    assert a.action == b.action
    for f in ("applicable", "q", "best", "mean", "visits"):
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x, y, equal_nan=True), f
        assert x.tobytes() == y.tobytes(), f  # bit for bit
    assert a.rollouts == b.rollouts


OPTIONS = {
    "thesis": MCOptions(rollouts=24),
    "mean-rr": MCOptions(rollouts=19, backup="mean", first_action="round-robin"),
    "horizon": MCOptions(rollouts=16, rollout_horizon=12, ties="first"),
    "no-dead-ends": MCOptions(rollouts=16, rollout_dead_ends=False),
    "depth": MCOptions(rollouts=16, depth=4),
    "depth-h-mean": MCOptions(rollouts=20, depth=3, backup="mean", first_action="round-robin"),
    "depth-h-thesis": MCOptions(rollouts=20, depth=5, thesis_terminal=True),
    "depth-h-no-dead": MCOptions(rollouts=12, depth=2, rollout_dead_ends=False),
}
WITH_H = {"depth-h-mean", "depth-h-thesis", "depth-h-no-dead"}


@needs_numba
@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("path", WHOLE, ids=lambda p: str(p.relative_to(DOMAINS)))
def test_kernel_decisions_equal_numpy_decisions(path: Path, option: str) -> None:
    task = task_of(path)
    opts = OPTIONS[option]
    h = StateHeuristic() if option in WITH_H else None
    numpy_mc = MCPlanner(task, opts, h, engine="fast")
    kernel_mc = MCPlanner(task, opts, h, engine="numba")
    assert numpy_mc.rollouts.kernel is None and kernel_mc.rollouts.kernel is not None
    for i, state in enumerate(states(task, 3, seed=len(option))):
        r1, r2 = np.random.default_rng(i), np.random.default_rng(i)
        same_decision(numpy_mc.plan(state, r1), kernel_mc.plan(state, r2))
        assert r1.random() == r2.random()
    assert numpy_mc.rollouts.steps_simulated == kernel_mc.rollouts.steps_simulated


@needs_numba
def test_auto_uses_the_kernel_and_fast_does_not() -> None:
    task = task_of(DOMAINS / "toolbox.rules")
    assert MCPlanner(task).rollouts.kernel is not None
    assert MCPlanner(task, engine="numba").rollouts.kernel is not None
    assert MCPlanner(task, engine="fast").rollouts.kernel is None
    assert MCPlanner(task, engine="reference").rollouts.kernel is None
    sim = make_simulator_for(task, "numba")
    assert MCPlanner(task, simulator=sim).rollouts.kernel is not None
    with pytest.raises(ValueError, match="numba"):
        MCPlanner(task, engine="numba", simulator=make_simulator_for(task, "reference"))


@needs_numba
def test_exact_heuristic_gives_the_same_decisions() -> None:
    task = task_of(DOMAINS / "gripper.rules")
    h = make_heuristic("exact", HeuristicRequest(task=task))
    opts = MCOptions(rollouts=30, depth=1, backup="mean", first_action="round-robin")
    numpy_mc = MCPlanner(task, opts, h, engine="fast")
    kernel_mc = MCPlanner(task, opts, h, engine="numba")
    for i, state in enumerate(states(task, 4, seed=5)):
        same_decision(
            numpy_mc.plan(state, np.random.default_rng(i)),
            kernel_mc.plan(state, np.random.default_rng(i)),
        )


@needs_numba
@pytest.mark.parametrize(
    "name, opts",
    [
        ("toolbox.rules", MCOptions(rollouts=20)),
        ("toolbox-horizon.rules", MCOptions(rollouts=10, backup="mean")),
        ("kitchen.rules", MCOptions(rollouts=12, first_action="round-robin", depth=6)),
        ("warehouse.rules", MCOptions(rollouts=12, rollout_dead_ends=False)),
    ],
)
def test_whole_episodes_are_identical(name: str, opts: MCOptions) -> None:
    task = task_of(DOMAINS / name)
    h = StateHeuristic() if opts.depth is not None else None
    results = []
    for engine in ("fast", "numba"):
        planner = MCPlanner(task, opts, h, engine=engine)
        results.append(run_episode(task, planner, seed=11, episode=2, explore=0.1))
    a, b = results
    assert (a.success, a.dead_end, a.truncated, a.steps, a.time) == (
        b.success,
        b.dead_end,
        b.truncated,
        b.steps,
        b.time,
    )
    assert a.return_ == b.return_
    assert a.final_state == b.final_state
    assert len(a.records) == len(b.records) == a.steps
    for x, y in zip(a.records, b.records, strict=True):
        assert (x.state, x.action, x.explored, x.reward) == (
            y.state,
            y.action,
            y.explored,
            y.reward,
        )
        same_decision(x.decision, y.decision)


def test_without_numba_mc_runs_the_numpy_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(K, "HAVE_NUMBA", False)  # as if numba could not be imported
    task = task_of(DOMAINS / "toolbox.rules")
    planner = MCPlanner(task, MCOptions(rollouts=8))
    assert planner.rollouts.kernel is None
    state = make_simulator_for(task, "fast").reset(1, np.random.default_rng(0))
    d = planner.plan(state, np.random.default_rng(0))
    assert d.visits.sum() == 8
    with pytest.raises(ValueError, match="engine numba needs numba, which cannot be imported"):
        MCPlanner(task, engine="numba")
