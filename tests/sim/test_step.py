"""The compiled per-state step API (relplan.sim.step) against the numpy engine driven by the
same counter-based streams: every row, every step, on every domain, the engine's edge
cases and 40 random domains (chaining loops included)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS, load_task, whole_tasks

from relplan.ground import GroundTask
from relplan.sim import step as S
from relplan.sim.engine import FastEngine
from relplan.sim.reference import ChainingError
from relplan.sim.streams import CounterDraws, choose_kth, stream_keys

HERE = Path(__file__).resolve().parent
EDGE = HERE / "fixtures" / "edge-cases.rules"
EDGE_VARIANTS = {
    "edge": lambda t: t,
    "edge-nowait": lambda t: t.replace("wait = on", "wait = off"),
    "edge-chain-limit": lambda t: t.replace("max_chaining = 30", "max_chaining = 3"),
}


def _random_domains():
    spec = importlib.util.spec_from_file_location(
        "agreement_random", HERE / "test_agreement_random.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def lockstep(task: GroundTask, n: int, seed: int) -> str:
    """Random episodes in the engine (batch) and in the step API (row by row) with the
    same streams; the states, rewards and end codes must agree after every step."""
    eng = FastEngine(task)
    st = S.step_task(eng)
    keys = stream_keys(seed, n)
    words, tim = S.initial(st, n)
    sc = S.scratch(st)
    codes = [S.start(st, words[b], tim[b], keys[b], sc) for b in range(n)]
    try:
        bs = eng.reset(n, CounterDraws(keys, 0))
    except ChainingError:
        assert S.CHAINING in codes
        return "reset-loop"
    assert S.CHAINING not in codes
    w2, t2 = S.encode(st, bs.facts, bs.timers)
    assert np.array_equal(words, w2) and np.array_equal(tim, t2), "start states differ"
    idx = np.empty(st.n_decisions, dtype=np.int64)
    step = 0
    while not bs.done.all():
        app = eng.applicable(bs)
        bs.truncated |= ~bs.done & ~app.any(1)
        if bs.done.all():
            break
        draws = CounterDraws(keys, bs.steps + 1)
        dec = choose_kth(app, draws.policy(n))
        live = np.flatnonzero(~bs.done)
        t = bs.steps + 1
        time_before = bs.time.copy()
        got = []
        for b in live:
            k = S.applicable_list(st, words[b], idx)
            assert np.array_equal(idx[:k], np.flatnonzero(app[b])), f"step {step}: applicable"
            d = S.policy_choice(st, words[b], idx, keys[b], t[b])
            assert d == dec[b], f"step {step}: policy choice"
            got.append(S.step(st, words[b], tim[b], d, keys[b], t[b], sc))
        try:
            rewards = eng.step(bs, dec, draws)
        except ChainingError:
            assert any(code == S.CHAINING for _, _, code in got)
            return "loop"
        assert all(code != S.CHAINING for _, _, code in got)
        for b, (r, dur, code) in zip(live, got, strict=True):
            assert r == rewards[b], f"step {step}: reward"
            assert time_before[b] + dur == bs.time[b], f"step {step}: duration"
            expect = (
                S.SUCCESS
                if bs.success[b]
                else S.DEAD_END
                if bs.dead_end[b]
                else S.HORIZON
                if bs.truncated[b]
                else S.LIVE
            )
            assert code == expect, f"step {step}: end code"
        w2, t2 = S.encode(st, bs.facts, bs.timers)
        assert np.array_equal(words[live], w2[live]), f"step {step}: facts"
        assert np.array_equal(tim[live], t2[live]), f"step {step}: timers"
        step += 1
    return "ok"


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: str(p.relative_to(DOMAINS)))
def test_step_api_agrees_with_the_engine(path: Path) -> None:
    task = load_task(path)
    for seed in range(2):
        assert lockstep(task, 48, seed) == "ok"


@pytest.mark.parametrize("variant", sorted(EDGE_VARIANTS))
def test_step_api_on_edge_cases(variant: str) -> None:
    task = load_task(EDGE, EDGE_VARIANTS[variant](EDGE.read_text("utf-8")))
    results = {lockstep(task, 40, seed) for seed in range(3)}
    assert results & {"ok", "loop"}


def test_step_api_on_random_domains() -> None:
    gen = _random_domains()
    results = [lockstep(gen.task_of(seed), 12, seed) for seed in range(40)]
    assert results.count("ok") >= 20
    assert "loop" in results or "reset-loop" in results


def test_encode_decode_round_trip() -> None:
    task = load_task(DOMAINS / "toolbox.rules")
    eng = FastEngine(task)
    st = S.step_task(eng)
    assert st.n_words == (task.n_facts + 63) // 64
    bs = eng.reset(5, CounterDraws(stream_keys(1, 5), 0))
    for _ in range(4):
        draws = CounterDraws(stream_keys(1, 5), bs.steps + 1)
        eng.step(bs, choose_kth(eng.applicable(bs), draws.policy(5)), draws)
    words, tim = S.encode(st, bs.facts, bs.timers)
    facts, timers = np.zeros_like(bs.facts), np.full_like(bs.timers, 7.0)
    S.decode(st, words, tim, facts, timers)
    assert np.array_equal(facts, bs.facts) and np.array_equal(timers, bs.timers)
    assert (bs.timers > 0).any()  # the round trip carried running activities
