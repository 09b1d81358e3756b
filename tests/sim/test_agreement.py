"""Agreement: the fast engine and the reference interpreter, replayed in lockstep on every
whole task in `domains/` with the same random decisions and outcome draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testsupport import DOMAINS, load_task, whole_tasks

from relplan.ground import GroundTask
from relplan.sim.batch import BatchState, RecordingDraws, ReferenceBatch, RngBatchDraws
from relplan.sim.engine import FastEngine
from relplan.sim.episodes import random_decisions

FIXTURES = Path(__file__).resolve().parent / "fixtures"
FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


class Replay:
    """Hands out recorded draws in order, checking that they are asked for identically."""

    def __init__(self, log: list[tuple[str, np.ndarray]]):
        self.log = list(log)
        self.i = 0

    def _next(self, kind: str, shape: tuple[int, ...]) -> np.ndarray:
        assert self.i < len(self.log), f"reference asked for an extra {kind} draw"
        k, u = self.log[self.i]
        self.i += 1
        assert (k, u.shape) == (kind, shape), f"draw order differs: {k}{u.shape} vs {kind}{shape}"
        return u

    def decision(self, n: int) -> np.ndarray:
        return self._next("decision", (n,))

    def round(self, n: int, rules: int) -> np.ndarray:
        return self._next("round", (n, rules))

    def lengths(self, rows: np.ndarray, facts: np.ndarray) -> np.ndarray:
        return self._next("lengths", (len(rows),))

    def finish(self) -> None:
        assert self.i == len(self.log), "the reference used fewer draws than the engine"


def assert_same(a: BatchState, b: BatchState, where: str) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y), f"{where}: `{f}` differs"


def replay(task: GroundTask, n: int, seed: int) -> dict[str, int]:
    """Run ``n`` random episodes in both engines with the same decisions and draws;
    assert equal applicable sets, states, rewards and end flags after every step."""
    fast, ref = FastEngine(task), ReferenceBatch(task)
    rng = np.random.default_rng(seed)
    policy = np.random.default_rng(seed + 1)
    rec = RecordingDraws(RngBatchDraws(rng))
    bf = fast.reset(n, rec)
    r = Replay(rec.log)
    br = ref.reset(n, r)
    r.finish()
    assert_same(bf, br, "reset")
    steps = 0
    while not bf.done.all():
        app = fast.applicable(bf)
        assert np.array_equal(app, ref.applicable(br)), f"step {steps}: applicable sets differ"
        # Without WAIT a row may have no decision: it ends there (as `relplan simulate` does).
        stuck = ~bf.done & ~app.any(1)
        bf.truncated |= stuck
        br.truncated |= stuck
        if bf.done.all():
            break
        decisions = random_decisions(app, policy)
        rec.log.clear()
        rew_f = fast.step(bf, decisions, rec)
        r = Replay(rec.log)
        rew_r = ref.step(br, decisions, r)
        r.finish()
        assert np.array_equal(rew_f, rew_r), f"step {steps}: rewards differ"
        assert_same(bf, br, f"step {steps}")
        steps += 1
    return {
        "steps": steps,
        "success": int(bf.success.sum()),
        "dead_end": int(bf.dead_end.sum()),
        "truncated": int(bf.truncated.sum()),
        "decisions": int(bf.steps.sum()),
    }


EPISODES = 1000
BATCHES = 4
# The reference interpreter is slow on big tasks (domains/delivery.rules: 442 facts, about
# 70 decisions per random episode): there, 200 episodes keep the test within seconds.
BIG_FACTS, BIG_EPISODES = 300, 200


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: str(p.relative_to(DOMAINS)))
def test_fast_engine_agrees_with_reference(path: Path) -> None:
    task = load_task(path)
    episodes = EPISODES if task.n_facts <= BIG_FACTS else BIG_EPISODES
    per = episodes // BATCHES
    total = {"success": 0, "dead_end": 0, "truncated": 0, "decisions": 0}
    for k in range(BATCHES):
        stats = replay(task, per, seed=1000 * k + 7)
        for key in total:
            total[key] += stats[key]
    # Every episode ended, one way or another, and decisions were really taken.
    assert total["success"] + total["dead_end"] + total["truncated"] == episodes
    assert total["decisions"] >= episodes


EDGE = FIXTURES / "edge-cases.rules"
EDGE_VARIANTS = {
    "edge": lambda t: t,
    "edge-nowait": lambda t: t.replace("wait = on", "wait = off"),
    "edge-chain-limit": lambda t: t.replace("max_chaining = 30", "max_chaining = 3"),
}


@pytest.mark.parametrize("variant", sorted(EDGE_VARIANTS))
def test_agreement_on_edge_cases(variant: str) -> None:
    text = EDGE_VARIANTS[variant](EDGE.read_text("utf-8"))
    task = load_task(EDGE, text)
    total = 0
    for k in range(2):
        stats = replay(task, 250, seed=31 * k + 3)
        total += stats["success"] + stats["dead_end"] + stats["truncated"]
    assert total == 500


def test_corpus_is_found() -> None:
    names = {p.name for p in whole_tasks()}
    assert {"toolbox.rules", "toolbox-horizon.rules"} <= names
