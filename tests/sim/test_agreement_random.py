"""Agreement on randomly generated small domains: the engines must match on every
combination of effects, timers, outcome draws and chaining that the generator reaches,
including chaining loops (both must raise ChainingError at the same step)."""

from __future__ import annotations

import numpy as np
import pytest

from relplan.ground import GroundTask, ground
from relplan.lang.load import load_text
from relplan.sim.batch import RecordingDraws, ReferenceBatch, RngBatchDraws
from relplan.sim.engine import FastEngine
from relplan.sim.episodes import random_decisions
from relplan.sim.reference import ChainingError

FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")
PLAIN = ["p", "q", "r"]
ACTS = ["a", "b"]
DURATIONS = ["0.5", "1.0", "1.5", "2.0"]


def literal(rng: np.random.Generator, var: str, effect: bool) -> str:
    """A random literal over variable ``var``."""
    kind = rng.integers(0, 10)
    if kind < 6:
        pred = PLAIN[rng.integers(len(PLAIN))]
        return f"({pred} {var})" + ("!" if rng.random() < 0.4 else "")
    act = ACTS[rng.integers(len(ACTS))]
    if effect:
        if rng.random() < 0.6:
            return f"({act} {var})={DURATIONS[rng.integers(len(DURATIONS))]}"
        return f"({act} {var})!"
    return f"({act} {var})" + ("!" if rng.random() < 0.5 else "")


def outcomes(rng: np.random.Generator, var: str, extra: str = "") -> list[str]:
    k = int(rng.integers(1, 4))
    sets = []
    for _ in range(k):
        lits = {literal(rng, var, effect=True) for _ in range(rng.integers(1, 4))}
        sets.append("{ " + " ".join(sorted(lits)) + (" " + extra if extra else "") + " }")
    if k > 1:
        w = rng.random(k)
        w[rng.random(k) < 0.2] = 0.0
        w = w / w.sum() if w.sum() > 0 else np.full(k, 1 / k)
        probs = [round(float(x), 3) for x in w[:-1]]
        probs.append(round(1.0 - sum(probs), 3))
        sets.append("p=[" + " ".join(f"{max(p, 0.0):g}" for p in probs) + "]")
    return sets


def domain(seed: int) -> str:
    rng = np.random.default_rng(seed)
    out = [
        f"domain random{seed}",
        "types { obj }",
        "objects { O1, O2, O3 : obj }",
        "predicates { " + " ".join(f"({p} obj)" for p in PLAIN) + " }",
        "activities { " + " ".join(f"({a} obj)" for a in ACTS) + " }",
        f"options {{ horizon = {int(rng.integers(8, 20))} max_chaining = 6 "
        f"wait = {'on' if rng.random() < 0.85 else 'off'} }}",
        "rewards { goal = 5 step_cost = 1 time_cost = 0.5 dead_end = 3 "
        "reward 0.25 { X: obj { (q X) (r X)! } } }",
    ]
    for i in range(int(rng.integers(2, 5))):
        pre = {literal(rng, "X", effect=False) for _ in range(rng.integers(1, 3))}
        out.append(f"DecisionRule d{i} {{ X: obj {{ {' '.join(sorted(pre))} }}")
        out += outcomes(rng, "X") + ["}"]
    for act in ACTS:  # each activity's end is handled (or not) by a rule
        if rng.random() < 0.85:
            done = f"(Terminate {act} X)!" if rng.random() < 0.9 else ""
            out.append(f"Rule end_{act} {{ X: obj {{ (Terminate {act} X) }}")
            out += outcomes(rng, "X", extra=done) + ["}"]
    for i in range(int(rng.integers(0, 3))):
        pre = {literal(rng, "X", effect=False) for _ in range(rng.integers(1, 3))}
        out.append(f"Rule w{i} {{ X: obj {{ {' '.join(sorted(pre))} }}")
        out += outcomes(rng, "X") + ["}"]
    start = {f"({PLAIN[rng.integers(3)]} O{rng.integers(1, 4)})" for _ in range(2)}
    if rng.random() < 0.5:
        start.add(f"({ACTS[rng.integers(2)]} O{rng.integers(1, 4)})=1.5")
    out.append("start { " + " ".join(sorted(start)) + " }")
    out.append(f"goal {{ (q O1) (r O{rng.integers(2, 4)}) }}")
    if rng.random() < 0.5:
        out.append("deadend { X: obj { (p X) (q X) (r X) } }")
    return "\n".join(out) + "\n"


def task_of(seed: int) -> GroundTask:
    result = load_text(domain(seed), name=f"random{seed}.rules")
    assert result.ok, [d.headline() for d in result.diagnostics if d.is_error] + [domain(seed)]
    return ground(result.domain)


class Replay:
    def __init__(self, log: list[tuple[str, np.ndarray]]):
        self.log, self.i = list(log), 0

    def decision(self, n: int) -> np.ndarray:
        k, u = self.log[self.i]
        self.i += 1
        assert (k, u.shape) == ("decision", (n,))
        return u

    def round(self, n: int, rules: int) -> np.ndarray:
        assert self.i < len(self.log), "the reference chains longer than the engine"
        k, u = self.log[self.i]
        self.i += 1
        assert (k, u.shape) == ("round", (n, rules))
        return u


def lockstep(task: GroundTask, n: int, seed: int) -> str:
    fast, ref = FastEngine(task), ReferenceBatch(task)
    rec = RecordingDraws(RngBatchDraws(np.random.default_rng(seed)))
    policy = np.random.default_rng(seed + 1)

    def both(f_call, r_call) -> tuple[object, object] | None:
        rec.log.clear()
        try:
            a = f_call(rec)
        except ChainingError:
            with pytest.raises(ChainingError):
                r_call(Replay(rec.log))
            return None
        replay = Replay(rec.log)
        b = r_call(replay)
        assert replay.i == len(replay.log), "the reference used fewer draws"
        return a, b

    got = both(lambda d: fast.reset(n, d), lambda d: ref.reset(n, d))
    if got is None:
        return "loop"
    bf, br = got
    while not bf.done.all():
        app = fast.applicable(bf)
        assert np.array_equal(app, ref.applicable(br))
        stuck = ~bf.done & ~app.any(1)
        bf.truncated |= stuck
        br.truncated |= stuck
        dec = random_decisions(app, policy)
        got = both(
            lambda d, dec=dec: fast.step(bf, dec, d), lambda d, dec=dec: ref.step(br, dec, d)
        )
        if got is None:
            return "loop"
        assert np.array_equal(got[0], got[1])
        for f in FIELDS:
            assert np.array_equal(getattr(bf, f), getattr(br, f)), f
    return "ok"


SEEDS = range(40)


def test_random_domains_are_valid_and_varied() -> None:
    tasks = [task_of(s) for s in SEEDS]
    assert sum(any(len(r.outcomes) > 1 for r in t.decisions) for t in tasks) > 10
    assert sum(bool(t.init_timers) for t in tasks) > 10
    assert sum(t.wait_index is None for t in tasks) >= 1


@pytest.mark.parametrize("seed", SEEDS)
def test_engines_agree_on_random_domain(seed: int) -> None:
    task = task_of(seed)
    results = {lockstep(task, 60, seed=100 + k) for k in range(3)}
    assert results <= {"ok", "loop"}
