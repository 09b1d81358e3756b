"""The random task generator (relplan.gen.random_tasks): valid, varied, deterministic."""

from __future__ import annotations

import pytest
from testsupport import task_from_text

from relplan.gen.random_tasks import main, random_task, solvable_tasks, spec
from relplan.lang import load_text
from relplan.plan.exact import solve


def test_same_seed_same_task_other_seed_other_task() -> None:
    assert random_task(7) == random_task(7)
    assert random_task(7) != random_task(8)
    assert spec(7) == spec(7)


@pytest.mark.parametrize("seed", range(0, 200, 7))
def test_every_task_loads_without_a_diagnostic(seed: int) -> None:
    result = load_text(random_task(seed), name=f"random-{seed}.rules")
    assert result.ok and not result.diagnostics, [d.headline() for d in result.diagnostics]


def test_the_tasks_cover_what_they_promise() -> None:
    specs = [spec(s) for s in range(60)]
    kinds = {t.kind for sp in specs for t in sp.transitions}
    assert kinds == {"instant", "activity"}
    assert any(t.dst > t.src + 1 for sp in specs for t in sp.transitions)  # shortcuts
    assert any(t.broken > 0 for sp in specs for t in sp.transitions)  # things break
    assert any(t.back > 0 for sp in specs for t in sp.transitions)  # slips back a stage
    breaking = [sp for sp in specs if any(t.broken > 0 for t in sp.transitions)]
    assert {sp.declared_dead_ends for sp in breaking} == {True, False}
    assert {sp.agents for sp in specs} == {1, 2} and {sp.items for sp in specs} == {1, 2, 3}
    for sp in specs:
        for t in sp.transitions:
            assert t.success + t.fail + t.broken + t.back == pytest.approx(1.0)


def test_undeclared_breaks_are_dead_ends_only_the_solver_sees() -> None:
    sp = next(
        spec(s)
        for s in range(100)
        if not spec(s).declared_dead_ends and any(t.broken > 0 for t in spec(s).transitions)
    )
    task = task_from_text(random_task(sp.seed))
    assert task.deadends == ()
    assert "(broken" in random_task(sp.seed)


def test_solvable_tasks_are_solved_within_their_horizon() -> None:
    tasks = solvable_tasks(4, seed=10, max_states=2_000)
    assert [t.seed for t in tasks] == [t.seed for t in solvable_tasks(4, seed=10, max_states=2_000)]
    assert len({t.seed for t in tasks}) == 4 and all(t.seed >= 10 for t in tasks)
    for t in tasks:
        assert 0.5 <= t.success_probability <= 1.0 + 1e-9
        assert t.states <= 2_000
        sol = solve(task_from_text(t.text), include_horizon=True)
        assert sol.success_probability == pytest.approx(t.success_probability)


def test_main_prints_a_task(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["3"]) == 0
    assert capsys.readouterr().out == random_task(3)
