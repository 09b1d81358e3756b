"""Random durations in the simulators: the draw contract (fixed durations draw nothing,
random ones from their own slots), and the engines agreeing bit for bit on a task with
every family, two rules starting one activity and a random start timer."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS, StrictRunner, load_task

from relplan.cli import app
from relplan.ground.durations import Distribution, encode, lengths
from relplan.sim import reference as R
from relplan.sim.batch import RecordingDraws, ReferenceBatch, RngBatchDraws
from relplan.sim.engine import FastEngine
from relplan.sim.episodes import run_random_episodes
from relplan.sim.kernel import HAVE_NUMBA
from relplan.sim.streams import (
    SLOT_LENGTH0,
    CounterDraw,
    check_length_slots,
    counter,
    length_slot,
    stream_keys,
    uniforms,
)
from tests.sim.test_agreement import replay

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "durations.rules"
NEW_DOMAINS = [FIXTURE, DOMAINS / "toolbox-durations.rules", DOMAINS / "courier-deadline.rules"]


def _episode_tuple(e) -> tuple:
    return (e.success, e.dead_end, e.truncated, e.decisions, e.time, e.ret)


def test_inverse_cdfs() -> None:
    d = Distribution("discrete", (1.0, 2.0, 3.0), (0.5, 0.3, 0.2))
    assert [d.length(u) for u in (0.0, 0.49, 0.5, 0.79, 0.8, 0.999)] == [1, 1, 2, 2, 3, 3]
    assert d.mean == pytest.approx(1.7)
    u = Distribution("uniform", (0.5, 2.5))
    assert u.length(0.25) == 1.0 and u.mean == 1.5
    e = Distribution("exponential", (1.5,))
    assert e.length(0.5) == -1.5 * math.log1p(-0.5) and e.mean == 1.5
    # the vectorised twin gives the same bits
    dists = [d, u, e]
    k = np.repeat(np.arange(3), 1000)
    us = uniforms(stream_keys(5, 1), np.arange(3000, dtype=np.uint64))
    want = np.array([dists[i].length(x) for i, x in zip(k, us, strict=True)])
    assert np.array_equal(lengths(encode(dists), k, us), want)


def test_length_slots_lie_above_the_world_rules_and_are_distinct() -> None:
    assert int(length_slot(0, 0)) == SLOT_LENGTH0
    assert int(length_slot(1, 5)) == SLOT_LENGTH0 + (1 << 20) + 5
    c = CounterDraw(123, 4)
    assert c.length(7) == float(
        uniforms(np.array([123], np.uint64), counter(4, SLOT_LENGTH0 + 7))[0]
    )
    c.round(3)
    assert c.length(7) == float(
        uniforms(np.array([123], np.uint64), counter(4, SLOT_LENGTH0 + (1 << 20) + 7))[0]
    )
    with pytest.raises(ValueError, match="make the instance smaller"):
        check_length_slots(1 << 21, 100)


def test_a_fixed_duration_task_draws_no_length() -> None:
    """The old draw order exactly: decision and round draws only, on every engine."""
    task = load_task(DOMAINS / "toolbox.rules")
    assert not task.random_durations
    for sim in (FastEngine(task), ReferenceBatch(task)):
        rec = RecordingDraws(RngBatchDraws(np.random.default_rng(0)))
        bs = sim.reset(8, rec)
        for _ in range(30):
            app = sim.applicable(bs)
            if bs.done.all():
                break
            sim.step(bs, app.argmax(1), rec)
        assert {k for k, _ in rec.log} <= {"decision", "round"}


@pytest.mark.parametrize("path", NEW_DOMAINS, ids=lambda p: p.name)
def test_fast_engine_and_reference_agree_step_by_step(path: Path) -> None:
    """Generator draws replayed (the lengths calls included, in row-then-fact order)."""
    task = load_task(path)
    assert task.random_durations
    counts = replay(task, 64, seed=11)
    assert counts["decisions"] > 100


@pytest.mark.parametrize("path", NEW_DOMAINS, ids=lambda p: p.name)
def test_counter_streams_give_the_same_episodes_on_every_engine(path: Path) -> None:
    task = load_task(path)
    fast = run_random_episodes(FastEngine(task), 200, seed=3, compiled=False)
    ref = run_random_episodes(ReferenceBatch(task), 200, seed=3, compiled=False)
    assert [_episode_tuple(e) for e in fast] == [_episode_tuple(e) for e in ref]
    if HAVE_NUMBA:
        comp = run_random_episodes(FastEngine(task), 200, seed=3, compiled=True)
        assert [_episode_tuple(e) for e in comp] == [_episode_tuple(e) for e in fast]


def test_reference_step_draws_lengths_from_the_stream() -> None:
    """One reference step by hand: `go_u A` at step counter t = 1 sets (u A) to the
    uniform at slot 2**31 + phase 0 + fact, mapped through uniform(0.5 2.5)."""
    task = load_task(FIXTURE)
    key = int(stream_keys(9, 1)[0])
    s0 = R.reset(task, CounterDraw(key, 0))
    d = task.decision_index("go_u A")
    step = R.step(task, s0, d, CounterDraw(key, 1))
    f = task.fact_index["(u A)"]
    u = float(uniforms(np.array([key], np.uint64), counter(1, SLOT_LENGTH0 + f))[0])
    assert step.state.timer_dict()[f] == 0.5 + u * 2.0
    # B's start timer (an exponential at t = 0, phase 0) is drawn at the reset
    fb = task.fact_index["(e B)"]
    ub = float(uniforms(np.array([key], np.uint64), counter(0, SLOT_LENGTH0 + fb))[0])
    assert s0.timer_dict()[fb] == -1.5 * math.log1p(-ub)


def test_two_rules_starting_one_activity_share_the_draw_and_the_longest_wins() -> None:
    """end_u and also_u start (both X) in the same round: discrete(1 4) and uniform(2 3)
    at one uniform u: 4 when u >= .5, else max(1, 2 + u) = 2 + u."""
    task = load_task(FIXTURE)
    fb = task.fact_index["(both A)"]
    seen = 0
    for key in stream_keys(4, 200).tolist():
        s = R.reset(task, CounterDraw(key, 0))
        s = R.step(task, s, task.decision_index("go_u A"), CounterDraw(key, 1)).state
        while task.fact_index["(u A)"] in s.timer_dict():
            s = R.step(task, s, 0, CounterDraw(key, s.steps + 1)).state
        t = s.steps  # the WAIT that ended (u A): its chaining round 0 started (both A)
        u = float(uniforms(np.array([key], np.uint64), counter(t, int(length_slot(1, fb))))[0])
        assert s.timer_dict()[fb] == (4.0 if u >= 0.5 else 2.0 + u)
        seen += 1
    assert seen == 200


# `relplan simulate FILE -n 200 --seed 7 --engine fast --format json` on the commit before
# random durations (1f109fe), sha256 of its output: fixed-duration tasks must give exactly
# the same episodes (the lengths' slots are new, and a fixed duration draws nothing).
BEFORE = {
    "toolbox.rules": "94a49a6f735bff0d6ce96e6aa000fd2ff7f02ebf65fe5854a92dc024a457a1e9",
    "delivery.rules": "d5a66bec64d7266c7c5fda3a2e38dce425504ca8203fd2bcdbfbb953b4e40fda",
    "elevator.rules": "841b52ca3fa9d73862b3247d0aa76b6655f86d179b7def13a3ed939a7d593032",
}


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_fixed_duration_episodes_are_those_of_the_commit_before(name: str) -> None:
    args = ["simulate", str(DOMAINS / name), "-n", "200", "--seed", "7", "--engine", "fast"]
    result = StrictRunner().invoke(app, [*args, "--format", "json"])
    assert result.exit_code == 0, result.output
    assert hashlib.sha256(result.stdout.encode()).hexdigest() == BEFORE[name]
