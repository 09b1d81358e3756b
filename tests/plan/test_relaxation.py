"""The relaxation heuristics: h_max against the exact solver (admissibility, dead ends),
an independent fixpoint, h_FF's relaxed plans replayed, numba against plain Python."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from relaxsupport import TYRES, naive_costs, solved, space_batch, task_named

from relplan.plan.determinise import determinise
from relplan.plan.relaxation import (
    compile_relaxed,
    dead_end_mask,
    dead_end_one,
    goal_count_one,
    h_add_one,
    h_ff_one,
    h_max_one,
    relaxed_plan,
    relaxed_values,
)

SOLVED = ["blocks", "gripper", "toolbox", "tyres"]
# the other shipped domains the solver finishes, for admissibility and dead ends
MORE = [
    "toolbox-horizon",
    "warehouse",
    "kitchen",
    "delivery-family/delivery-2x4x2",
    "tireworld",
    "crossing",
    "slippery-blocks",
    "sysadmin",
]


@pytest.mark.parametrize("name", SOLVED + MORE)
def test_hmax_never_exceeds_the_fewest_decisions(name: str) -> None:
    """Admissible relative to the solver's ``distance``: the fewest decisions (WAITs counted)
    to the goal if every outcome goes your way, i.e. the all-outcomes optimum, state by state
    over the whole reachable space (on blocks and gripper that is the optimal plan length)."""
    sol = solved(name)
    bs, ids = space_batch(sol)
    h = relaxed_values(compile_relaxed(sol.task), bs.facts, bs.timers, "hmax")
    dist = sol.distance[ids]
    assert np.all(h <= dist), np.flatnonzero(h > dist)[:5]
    assert np.all(h >= 1.0)  # no live state satisfies the goal (it would be a success)
    # informative, not 0: on blocks the start is 3 of the optimal 8
    assert h.max() >= 2


@pytest.mark.parametrize("name", SOLVED + MORE)
def test_dead_ends_are_never_solvable_states(name: str) -> None:
    sol = solved(name)
    bs, ids = space_batch(sol)
    dead = dead_end_mask(compile_relaxed(sol.task), bs)
    assert not np.any(dead & np.isfinite(sol.distance[ids]))
    assert np.all(sol.prob[ids][dead] == 0.0)


def test_delivery_vans_all_broken_is_an_undeclared_dead_end_found() -> None:
    """Both vans broken down empty: no parcel lost (the declared dead end does not hold),
    yet hopeless; h_max proves it for every such state the solver reaches."""
    sol = solved("delivery-family/delivery-2x4x2")
    bs, ids = space_batch(sol)
    dead = dead_end_mask(compile_relaxed(sol.task), bs)
    hopeless = sol.prob[ids] == 0.0
    assert hopeless.sum() >= 1 and np.array_equal(dead, hopeless)
    broken = [sol.task.fact_index[f"(broken {v})"] for v in ("V1", "V2")]
    assert np.all(bs.facts[dead][:, broken])


def test_sysadmin_fried_servers_are_proven_dead() -> None:
    """sysadmin declares no dead end; a hard reset fries a server for good. Every state the
    solver finds hopeless is proven dead, and only those."""
    sol = solved("sysadmin")
    bs, ids = space_batch(sol)
    dead = dead_end_mask(compile_relaxed(sol.task), bs)
    assert dead.sum() > 100 and np.array_equal(dead, sol.prob[ids] == 0.0)


def test_undeclared_dead_end_is_found_through_negative_preconditions() -> None:
    task = task_named("tyres")
    sol = solved("tyres")
    bs, ids = space_batch(sol)
    tables = compile_relaxed(task)
    dead = dead_end_mask(tables, bs)
    stranded = sol.prob[ids] == 0.0
    # a flat at L2 (no spare there): the relaxation proves exactly the hopeless states dead
    assert stranded.any()
    assert np.array_equal(dead, stranded)
    # ignoring negative preconditions would let the car drive on with a flat tyre
    ignored = replace(
        task, decisions=tuple(replace(d, pre_neg=()) for d in task.decisions), world_rules=()
    )
    assert not dead_end_mask(compile_relaxed(ignored), bs).any()
    assert TYRES  # the domain the test is about


def _sampled_states(name: str, seed: int):
    """A solved domain's determinisation, compiled relaxation, reachable states as a batch
    and up to 60 of its rows drawn with ``seed``."""
    sol = solved(name)
    det = determinise(sol.task)
    tables = compile_relaxed(sol.task, det=det)
    bs, _ = space_batch(sol)
    rows = np.random.default_rng(seed).choice(len(bs), size=min(len(bs), 60), replace=False)
    return det, tables, bs, rows


@pytest.mark.parametrize("name", SOLVED)
def test_compiled_search_agrees_with_a_naive_fixpoint(name: str) -> None:
    det, tables, bs, rows = _sampled_states(name, 0)
    hmax = relaxed_values(tables, bs.facts[rows], bs.timers[rows], "hmax")
    hadd = relaxed_values(tables, bs.facts[rows], bs.timers[rows], "hadd")
    for i, b in enumerate(rows):
        assert hmax[i] == naive_costs(det, bs.facts[b], bs.timers[b], additive=False)
        assert hadd[i] == naive_costs(det, bs.facts[b], bs.timers[b], additive=True)


@pytest.mark.parametrize("name", SOLVED)
def test_relaxed_plans_replay_in_the_relaxation(name: str) -> None:
    det, tables, bs, rows = _sampled_states(name, 1)
    hff = relaxed_values(tables, bs.facts[rows], bs.timers[rows], "hff")
    hadd = relaxed_values(tables, bs.facts[rows], bs.timers[rows], "hadd")
    hmax = relaxed_values(tables, bs.facts[rows], bs.timers[rows], "hmax")
    checked = 0
    for i, b in enumerate(rows):
        if not np.isfinite(hff[i]):
            assert np.isinf(hmax[i])
            continue
        plan = relaxed_plan(tables, bs.facts[b], bs.timers[b])
        have = set(np.flatnonzero(det.state_facts(bs.facts[b], bs.timers[b])).tolist())
        for o in plan:
            op = det.operators[o]
            assert set(op.pre) <= have, (op.name, [det.fact_names[p] for p in op.pre])
            have |= set(op.add)
        assert set(det.goal) <= have
        assert len(set(plan)) == len(plan)
        assert hff[i] == sum(det.operators[o].decisions for o in plan)
        assert hmax[i] <= hff[i] <= hadd[i]
        checked += 1
    assert checked > 0


def test_time_metric_counts_durations_and_running_timers() -> None:
    task = task_named("toolbox")
    time = compile_relaxed(task, "time")
    start = np.zeros(task.n_facts, dtype=bool)
    start[list(task.init)] = True
    timers = np.zeros(task.n_facts)
    # grasp + screw in parallel (1.0), then fixing (1.0): the critical path is 2 time units
    assert h_max_one(time, start, timers) == 2.0
    # an arm already grasping with 0.25 left: its end costs its remaining time
    sol = solved("toolbox")
    bs, _ = space_batch(sol)
    running = np.flatnonzero((bs.timers > 0).any(axis=1))
    b = running[0]
    h = h_max_one(time, bs.facts[b], bs.timers[b])
    assert h <= 2.0 and np.isfinite(h)
    with pytest.raises(ValueError, match="unknown metric"):
        compile_relaxed(task, "speed")


def test_one_state_functions_match_the_batch() -> None:
    sol = solved("toolbox")
    tables = compile_relaxed(sol.task)
    bs, _ = space_batch(sol)
    rows = range(0, len(bs), 97)
    for kind, one in (
        ("goal-count", goal_count_one),
        ("hmax", h_max_one),
        ("hadd", h_add_one),
        ("hff", h_ff_one),
    ):
        batch = relaxed_values(tables, bs.facts[list(rows)], bs.timers[list(rows)], kind)
        single = [one(tables, bs.facts[b], bs.timers[b]) for b in rows]
        assert batch.tolist() == single
    assert [dead_end_one(tables, bs.facts[b], bs.timers[b]) for b in rows] == [False for _ in rows]


_FALLBACK = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from relaxsupport import solved, space_batch
from relplan.plan import relaxation as X
assert not hasattr(X.h_max_one, "py_func")  # really plain Python
out = {{}}
for name in {names!r}:
    sol = solved(name)
    bs, _ = space_batch(sol)
    rows = list(range(0, len(bs), max(1, len(bs) // 40)))
    t = X.compile_relaxed(sol.task)
    out[name] = {{k: X.relaxed_values(t, bs.facts[rows], bs.timers[rows], k).tolist()
                 for k in X.KIND_CODES}}
print(json.dumps(out))
"""


def test_numba_and_plain_python_agree() -> None:
    pytest.importorskip("numba")
    names = ["gripper", "toolbox", "tyres"]
    tests = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = _FALLBACK.format(tests=tests, names=names)
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    fallback = json.loads(done.stdout.replace("Infinity", "1e999"))
    from relplan.plan import relaxation as X

    for name in names:
        sol = solved(name)
        bs, _ = space_batch(sol)
        rows = list(range(0, len(bs), max(1, len(bs) // 40)))
        t = X.compile_relaxed(sol.task)
        for kind in X.KIND_CODES:
            compiled = X.relaxed_values(t, bs.facts[rows], bs.timers[rows], kind)
            assert np.array_equal(compiled, np.array(fallback[name][kind])), (name, kind)
