"""The numba rollout kernel against the numpy rollout loop: bit-for-bit the same returns,
final states, simulated-step counts and generator state, on every domain, the engine's
edge cases and randomly generated domains (chaining loops included)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from testsupport import DOMAINS, load_task, whole_tasks  # noqa: E402

from relplan.plan.mc import RolloutOptions, Rollouts, rollout_task  # noqa: E402
from relplan.plan.protocol import uniform_choice  # noqa: E402
from relplan.sim.batch import BatchState  # noqa: E402
from relplan.sim.engine import FastEngine  # noqa: E402
from relplan.sim.kernel import (  # noqa: E402
    _MASK64,
    HAVE_NUMBA,
    RolloutKernel,
    _pcg_double,
    _pcg_jumps,
    _pcg_skip,
    compile_task,
    kernel_for,
)
from relplan.sim.reference import ChainingError  # noqa: E402

HERE = Path(__file__).resolve().parent
EDGE = HERE / "fixtures" / "edge-cases.rules"
FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


def _random_domains():
    """The random domain generator of the engine agreement test (one generator, one place)."""
    spec = importlib.util.spec_from_file_location(
        "agreement_random", HERE / "test_agreement_random.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mixed_batch(engine: FastEngine, n: int, seed: int) -> BatchState:
    """``n`` varied states: random walks of different lengths (some rows already done)."""
    rng = np.random.default_rng(seed)
    bs = engine.reset(n, rng)
    for _ in range(int(rng.integers(0, 6))):
        app = engine.applicable(bs)
        bs.truncated |= ~bs.done & ~app.any(1)
        if bs.done.all():
            break
        engine.step(bs, uniform_choice(app, rng), rng)
    return bs


def compare(
    engine: FastEngine,
    batch: BatchState,
    options: RolloutOptions,
    seed: int,
    first: np.ndarray | None = None,
    depth_done: int = 0,
    bits: type[np.random.BitGenerator] = np.random.PCG64,
) -> str:
    """Run the rollouts both ways from copies of ``batch``; assert everything is equal."""
    numpy_loop = Rollouts(engine, options)
    kernel = Rollouts(engine, options, kernel=RolloutKernel(engine))
    b1, b2 = batch.copy(), batch.copy()
    r1, r2 = np.random.Generator(bits(seed)), np.random.Generator(bits(seed))
    outcome = []
    for rollouts, b, r in ((numpy_loop, b1, r1), (kernel, b2, r2)):
        try:
            outcome.append(rollouts.run(b, r, first=first, depth_done=depth_done))
        except ChainingError as exc:
            outcome.append(str(exc))
    if isinstance(outcome[0], str) or isinstance(outcome[1], str):
        assert outcome[0] == outcome[1]  # both raise, naming the same rules
        return "loop"
    assert np.array_equal(outcome[0], outcome[1])
    # the same bits, -0.0 included
    assert outcome[0].tobytes() == outcome[1].tobytes()
    for f in FIELDS:
        assert np.array_equal(getattr(b1, f), getattr(b2, f)), f
    assert numpy_loop.steps_simulated == kernel.steps_simulated
    assert r1.random() == r2.random(), "the generators were advanced differently"
    return "ok"


def test_numba_is_used() -> None:
    assert HAVE_NUMBA
    task = load_task(DOMAINS / "toolbox.rules")
    engine = FastEngine(task)
    assert kernel_for(engine) is not None
    assert kernel_for(object()) is None  # the reference interpreter gets no kernel
    # the arrays are built once per engine
    assert RolloutKernel(engine).kt is RolloutKernel(engine).kt
    kt = compile_task(engine)
    assert kt.n_decisions == task.n_decisions and kt.n_world == len(task.world_rules)


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: str(p.relative_to(DOMAINS)))
def test_kernel_matches_numpy_loop_on_domains(path: Path) -> None:
    task = load_task(path)
    engine = FastEngine(task)
    for seed in range(3):
        batch = mixed_batch(engine, 24, seed)
        assert compare(engine, batch, RolloutOptions(), seed + 50) == "ok"
        assert compare(engine, batch, RolloutOptions(depth=3), seed + 60) == "ok"
        horizon = RolloutOptions(rollout_horizon=7)
        assert compare(engine, batch, horizon, seed + 70, depth_done=1) == "ok"


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: str(p.relative_to(DOMAINS)))
def test_kernel_matches_numpy_loop_with_first_actions(path: Path) -> None:
    task = load_task(path)
    engine = FastEngine(task)
    root = engine.reset(1, np.random.default_rng(1))
    app = engine.applicable(root)[0]
    rng = np.random.default_rng(2)
    first = uniform_choice(np.broadcast_to(app, (40, app.size)), rng)
    batch = root.take(np.zeros(40, dtype=np.int64))
    assert compare(engine, batch, RolloutOptions(), 3, first=first) == "ok"
    no_dead = FastEngine(rollout_task(task, RolloutOptions(rollout_dead_ends=False)))
    assert compare(no_dead, batch, RolloutOptions(), 4, first=first) == "ok"


@pytest.mark.parametrize("bits", [np.random.MT19937, np.random.PCG64DXSM, np.random.Philox])
def test_kernel_matches_numpy_loop_with_other_bit_generators(bits) -> None:
    # drawn one by one through numba's Generator.random() (PCG64 is skipped ahead instead)
    for name in ("toolbox.rules", "kitchen.rules"):
        engine = FastEngine(load_task(DOMAINS / name))
        for seed in range(2):
            batch = mixed_batch(engine, 20, seed)
            assert compare(engine, batch, RolloutOptions(), seed, bits=bits) == "ok"
            assert compare(engine, batch, RolloutOptions(depth=2), seed, bits=bits) == "ok"


def _skip_then_draw(rng: np.random.Generator, k: int) -> float:
    state = rng.bit_generator.state["state"]
    s, inc = int(state["state"]), int(state["inc"])
    pcg = np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)
    _pcg_skip(pcg, _pcg_jumps(pcg), k)
    return float(_pcg_double(pcg))


@pytest.mark.parametrize("k", [0, 1, 2, 3, 64, 1000, 39 * 1000 + 5, 123_457])
def test_pcg64_skip_ahead_equals_drawing(k: int) -> None:
    for seed in range(3):
        rng = np.random.default_rng(seed)
        got = _skip_then_draw(rng, k)
        assert got == rng.random(k + 1)[-1]


EDGE_VARIANTS = {
    "edge": lambda t: t,
    "edge-nowait": lambda t: t.replace("wait = on", "wait = off"),
    "edge-chain-limit": lambda t: t.replace("max_chaining = 30", "max_chaining = 3"),
}


@pytest.mark.parametrize("variant", sorted(EDGE_VARIANTS))
def test_kernel_matches_numpy_loop_on_edge_cases(variant: str) -> None:
    task = load_task(EDGE, EDGE_VARIANTS[variant](EDGE.read_text("utf-8")))
    engine = FastEngine(task)
    results = set()
    for seed in range(4):
        try:
            batch = mixed_batch(engine, 30, seed)
        except ChainingError:
            results.add("reset-loop")
            continue
        results.add(compare(engine, batch, RolloutOptions(), seed))
        results.add(compare(engine, batch, RolloutOptions(depth=2), seed + 9))
    assert results & {"ok"}


def test_kernel_matches_numpy_loop_on_random_domains() -> None:
    gen = _random_domains()
    results = []
    for seed in range(40):
        task = gen.task_of(seed)
        engine = FastEngine(task)
        try:
            batch = mixed_batch(engine, 16, seed)
        except ChainingError:
            results.append("reset-loop")
            continue
        results.append(compare(engine, batch, RolloutOptions(), seed))
    assert results.count("ok") >= 20
    assert "loop" in results, "some random domain should loop inside the rollouts"


LOOP_ON_DEMAND = """
domain loop_on_demand
types { item }
objects { X : item }
predicates { (go item) (on item) (done item) }
options { max_chaining = 5 wait = off }
Rule turn_on { I: item { (go I) (on I)! } { (on I) } }
Rule turn_off { I: item { (go I) (on I) } { (on I)! } }
DecisionRule go { I: item { (go I)! } { (go I) } }
DecisionRule finish { I: item { (done I)! } { (done I) } }
start { }
goal { (done X) }
"""


def test_kernel_raises_the_engines_chaining_error() -> None:
    task = load_task(Path("loop.rules"), LOOP_ON_DEMAND)
    engine = FastEngine(task)
    batch = engine.reset(8, np.random.default_rng(0))
    first = np.full(8, task.decision_index("go X"), dtype=np.int64)
    assert compare(engine, batch, RolloutOptions(), 1, first=first) == "loop"
    with pytest.raises(ChainingError) as exc:
        Rollouts(engine, RolloutOptions(), kernel=RolloutKernel(engine)).run(
            batch.copy(), np.random.default_rng(1), first=first
        )
    assert set(exc.value.rules) == {"turn_on X", "turn_off X"}


def test_kernel_rejects_bad_first_decisions() -> None:
    task = load_task(DOMAINS / "toolbox.rules")
    engine = FastEngine(task)
    batch = engine.reset(3, np.random.default_rng(0))
    kernel = RolloutKernel(engine)
    with pytest.raises(ValueError, match="out of range"):
        kernel.run(batch, np.random.default_rng(0), np.array([0, 1, 999]), None, 0, 0.5)
    with pytest.raises(ValueError, match="first decisions"):
        kernel.run(batch, np.random.default_rng(0), np.array([0, 1]), None, 0, 0.5)
