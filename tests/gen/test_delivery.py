"""The delivery family generator (relplan.gen.delivery) and its committed instances."""

from __future__ import annotations

import pytest
from testsupport import DOMAINS, load_task, task_from_text

from relplan.gen.delivery import domain_text, instance, main, problem_text, whole_text
from relplan.plan.exact import StateSpaceTooLarge, solve
from relplan.sim import reference as R
from relplan.sim.outcomes import successors

COMMITTED = {
    "delivery.rules": ((4, 12, 6), "lib/delivery-domain.rules"),
    "delivery-family/delivery-1x4x1.rules": ((1, 4, 1), "../lib/delivery-domain.rules"),
    "delivery-family/delivery-2x4x2.rules": ((2, 4, 2), "../lib/delivery-domain.rules"),
}


def _header(text: str) -> str:
    """The comment a committed problem file puts before the generator's own lines."""
    head = text.split("# The delivery family:", 1)[0].rstrip("\n")
    return "\n".join(line.removeprefix("#").removeprefix(" ") for line in head.splitlines())


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_committed_problems_match_the_generator(name: str) -> None:
    (vans, sites, parcels), include = COMMITTED[name]
    text = (DOMAINS / name).read_text("utf-8")
    assert text == problem_text(vans, sites, parcels, include=include, header=_header(text))


def test_committed_domain_matches_the_generator() -> None:
    assert (DOMAINS / "lib" / "delivery-domain.rules").read_text("utf-8") == domain_text()


def test_same_arguments_same_task_and_the_seed_moves_the_parcels() -> None:
    assert whole_text(3, 8, 3, seed=5) == whole_text(3, 8, 3, seed=5)
    a, b = instance(3, 8, 3, seed=0), instance(3, 8, 3, seed=1)
    assert (a.origins, a.destinations) != (b.origins, b.destinations)
    assert a.highways == b.highways and a.van_starts == b.van_starts


@pytest.mark.parametrize("size", [(1, 3, 1), (2, 5, 3), (3, 8, 3), (5, 16, 9)])
def test_any_size_grounds_with_every_parcel_routed(size: tuple[int, int, int]) -> None:
    vans, sites, parcels = size
    inst = instance(vans, sites, parcels, seed=3)
    assert all(o != d for o, d in zip(inst.origins, inst.destinations, strict=True))
    assert all(0 <= s < sites for s in (*inst.origins, *inst.destinations, *inst.van_starts))
    task = task_from_text(whole_text(vans, sites, parcels, seed=3))
    assert task.goal_reachable
    assert len(task.goal.pos) == parcels
    assert task.options.horizon == inst.horizon


def test_big_instance_is_too_large_for_the_solver() -> None:
    task = load_task(DOMAINS / "delivery.rules")
    assert task.n_facts >= 400
    with pytest.raises(StateSpaceTooLarge):
        solve(task, max_states=5_000)


def test_small_instance_is_solved_with_certainty() -> None:
    sol = solve(load_task(DOMAINS / "delivery-family" / "delivery-2x4x2.rules"))
    assert sol.success_probability == pytest.approx(1.0)
    assert sol.min_decisions == 11


def test_a_breakdown_with_a_parcel_on_board_is_a_dead_end() -> None:
    # one van, four sites, the parcel at S4: load it, then take the highway S1 = S3
    task = task_from_text(whole_text(1, 4, 1))
    inst = instance(1, 4, 1)
    state = R.State(frozenset(task.init))

    def only(decision: str) -> R.State:
        nonlocal state
        (p, step), *rest = successors(task, state, task.decision_index(decision))
        assert not rest and p == 1.0
        state = step.state
        return state

    origin = f"S{inst.origins[0] + 1}"
    assert inst.van_starts == (0,) and origin == "S4"
    only("drive V1 S1 S4")
    only("WAIT")
    only("load V1 P1 S4")
    loaded = successors(task, state, task.decision_index("WAIT"))
    assert sorted(p for p, _ in loaded) == pytest.approx([0.25, 0.75])  # the loader jams
    state = next(s.state for p, s in loaded if p == pytest.approx(0.75))
    only("drive V1 S4 S1")
    only("WAIT")
    only("take_highway V1 S1 S3")
    arrive = successors(task, state, task.decision_index("WAIT"))
    assert sorted((p, s.dead_end) for p, s in arrive) == [
        (pytest.approx(0.2), True),
        (pytest.approx(0.8), False),
    ]


def test_bad_sizes_are_clear_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="at least 3 sites"):
        instance(1, 2, 1)
    assert main(["0", "4", "1"]) == 1
    assert capsys.readouterr().err == "error: the delivery family needs at least 1 van (got 0)\n"
    assert main(["1", "4", "1"]) == 0
    assert "problem delivery_1x4x1" in capsys.readouterr().out
