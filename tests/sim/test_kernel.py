"""The compiled engine (relplan.sim.kernel) against the numpy engine and the reference
interpreter on the same counter-based streams: bit-for-bit the same rollouts (returns,
final states, simulated-step counts, generator use) and random episodes, on every domain,
the engine's edge cases and random domains (chaining loops included); the same results on
one thread or all of them and in any batch."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from testsupport import DOMAINS, load_task, whole_tasks  # noqa: E402

from relplan.plan.mc import RolloutOptions, Rollouts, rollout_task  # noqa: E402
from relplan.plan.protocol import uniform_choice  # noqa: E402
from relplan.sim.batch import BatchState, ReferenceBatch  # noqa: E402
from relplan.sim.engine import FastEngine  # noqa: E402
from relplan.sim.episodes import run_random_episodes  # noqa: E402
from relplan.sim.kernel import (  # noqa: E402
    HAVE_NUMBA,
    RolloutKernel,
    kernel_for,
    random_episodes,
    task_for,
    warmup,
)
from relplan.sim.reference import ChainingError  # noqa: E402
from relplan.sim.streams import CounterDraws, choose_kth, stream_keys  # noqa: E402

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
    keys = stream_keys(seed, n)
    bs = engine.reset(n, CounterDraws(keys, 0))
    rng = np.random.default_rng(seed)
    for _ in range(int(rng.integers(0, 6))):
        app = engine.applicable(bs)
        bs.truncated |= ~bs.done & ~app.any(1)
        if bs.done.all():
            break
        draws = CounterDraws(keys, bs.steps + 1)
        engine.step(bs, choose_kth(app, draws.policy(n)), draws)
    return bs


def compare(
    engine: FastEngine,
    batch: BatchState,
    options: RolloutOptions,
    seed: int,
    first: np.ndarray | None = None,
    depth_done: int = 0,
) -> str:
    """Run the rollouts in the numpy loop and in the kernel (serial and parallel) from
    copies of ``batch``; assert everything is equal."""
    runs = [
        Rollouts(engine, options),
        Rollouts(engine, options, kernel=RolloutKernel(engine, parallel=False)),
        Rollouts(engine, options, kernel=RolloutKernel(engine, parallel=True)),
    ]
    batches = [batch.copy() for _ in runs]
    rngs = [np.random.default_rng(seed) for _ in runs]
    outcome = []
    for rollouts, b, r in zip(runs, batches, rngs, strict=True):
        try:
            outcome.append(rollouts.run(b, r, first=first, depth_done=depth_done))
        except ChainingError as exc:
            outcome.append(exc)
    if any(isinstance(o, ChainingError) for o in outcome):
        assert all(isinstance(o, ChainingError) for o in outcome), outcome
        assert outcome[1].rules == outcome[2].rules  # the kernel names the same rules
        return "loop"
    for o, b, rollouts in zip(outcome[1:], batches[1:], runs[1:], strict=True):
        assert o.tobytes() == outcome[0].tobytes()  # the same bits, -0.0 included
        for f in FIELDS:
            assert np.array_equal(getattr(batches[0], f), getattr(b, f)), f
        assert rollouts.steps_simulated == runs[0].steps_simulated
    assert len({r.random() for r in rngs}) == 1, "the generators were used differently"
    return "ok"


def test_numba_is_used() -> None:
    assert HAVE_NUMBA
    task = load_task(DOMAINS / "toolbox.rules")
    engine = FastEngine(task)
    assert kernel_for(engine) is not None
    assert kernel_for(object()) is None  # the reference interpreter gets no kernel
    # the tables are built once per engine
    assert RolloutKernel(engine).st is RolloutKernel(engine).st is task_for(engine)
    st = task_for(engine)
    assert st.n_decisions == task.n_decisions and st.n_world == len(task.world_rules)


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
        engine = FastEngine(gen.task_of(seed))
        result = "reset-loop"
        for k in range(3):  # a domain that loops at the start may loop later for other keys
            try:
                batch = mixed_batch(engine, 16, seed + 100 * k)
            except ChainingError:
                continue
            result = compare(engine, batch, RolloutOptions(), seed)
            break
        results.append(result)
    assert results.count("ok") >= 20
    assert "loop" in results, "some random domain should loop inside the rollouts"


def test_a_rollout_does_not_depend_on_its_batch_or_the_threads() -> None:
    engine = FastEngine(load_task(DOMAINS / "toolbox-horizon.rules"))
    root = engine.reset(1, np.random.default_rng(0))
    keys = stream_keys(77, 64)
    whole = root.take(np.zeros(64, dtype=np.int64))
    ret = RolloutKernel(engine, parallel=True).run(whole, keys, None, None, 0).returns
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = root.take(np.zeros(64, dtype=np.int64))
        ret1 = RolloutKernel(engine, parallel=True).run(one, keys, None, None, 0).returns
    finally:
        numba.set_num_threads(threads)
    assert ret1.tobytes() == ret.tobytes()
    for b in (0, 17, 63):  # row b alone, with its key, is the same rollout
        alone = root.copy()
        r = RolloutKernel(engine, parallel=False).run(alone, keys[b : b + 1], None, None, 0)
        assert r.returns[0] == ret[b]
        for f in FIELDS:
            assert np.array_equal(getattr(alone, f)[0], getattr(whole, f)[b]), f
        for f in FIELDS:
            assert np.array_equal(getattr(one, f)[b], getattr(whole, f)[b]), f
    assert len(set(ret.tolist())) > 3  # the rollouts differ from each other


def episodes_json(episodes) -> list[dict[str, object]]:
    return [{**e.to_json(), "stuck": e.stuck, "truncated": e.truncated} for e in episodes]


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: str(p.relative_to(DOMAINS)))
def test_random_episodes_agree_across_engines(path: Path) -> None:
    task = load_task(path)
    engine = FastEngine(task)
    compiled = run_random_episodes(engine, 300, seed=4, compiled=True)
    numpy_engine = run_random_episodes(engine, 300, seed=4, compiled=False)
    assert episodes_json(compiled) == episodes_json(numpy_engine)
    reference = run_random_episodes(ReferenceBatch(task), 40, seed=4)
    assert episodes_json(reference) == episodes_json(compiled[:40])
    # a prefix of the episodes is the same whatever the count (no batch effects)
    assert episodes_json(run_random_episodes(engine, 7, seed=4)) == episodes_json(compiled[:7])
    serial = random_episodes(engine, stream_keys(123, 50), parallel=False)
    parallel = random_episodes(engine, stream_keys(123, 50), parallel=True)
    assert serial.returns.tobytes() == parallel.returns.tobytes()
    assert np.array_equal(serial.decisions, parallel.decisions)


def test_random_episodes_on_edge_cases_and_random_domains() -> None:
    tasks = [load_task(EDGE, v(EDGE.read_text("utf-8"))) for v in EDGE_VARIANTS.values()]
    gen = _random_domains()
    tasks += [gen.task_of(seed) for seed in range(40)]
    results = []
    for task in tasks:
        engine = FastEngine(task)
        got = []
        for compiled in (True, False):
            try:
                got.append(episodes_json(run_random_episodes(engine, 64, 9, compiled=compiled)))
            except ChainingError:
                got.append("loop")
        assert got[0] == got[1]
        results.append("loop" if got[0] == "loop" else "ok")
    assert results.count("ok") >= 20 and "loop" in results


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
    for parallel in (False, True):
        with pytest.raises(ChainingError) as exc:
            Rollouts(engine, RolloutOptions(), kernel=RolloutKernel(engine, parallel)).run(
                batch.copy(), np.random.default_rng(1), first=first
            )
        assert set(exc.value.rules) == {"turn_on X", "turn_off X"}


def test_kernel_rejects_bad_first_decisions_and_keys() -> None:
    task = load_task(DOMAINS / "toolbox.rules")
    engine = FastEngine(task)
    batch = engine.reset(3, np.random.default_rng(0))
    kernel = RolloutKernel(engine)
    keys = stream_keys(0, 3)
    with pytest.raises(ValueError, match="out of range"):
        kernel.run(batch, keys, np.array([0, 1, 999]), None, 0)
    with pytest.raises(ValueError, match="first decisions"):
        kernel.run(batch, keys, np.array([0, 1]), None, 0)
    with pytest.raises(ValueError, match="stream keys"):
        kernel.run(batch, keys[:2], None, None, 0)


def test_warmup_compiles_everything() -> None:
    assert warmup() > 0.0


def test_a_missing_cache_gives_one_compile_notice(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from relplan.sim import kernel as K

    engine = FastEngine(load_task(DOMAINS / "toolbox.rules"))
    random_episodes(engine, stream_keys(1, 4))  # compiled and cached by now
    monkeypatch.setattr(K, "_NOTICED", set())
    with caplog.at_level("WARNING", logger="relplan"):
        random_episodes(engine, stream_keys(2, 4))
    assert not [r for r in caplog.records if r.name == "relplan"]  # cached: no notice
    monkeypatch.setattr(K, "_NOTICED", set())
    monkeypatch.setattr(K.os.path, "exists", lambda path: False)  # as if nothing were cached
    with caplog.at_level("WARNING", logger="relplan"):
        random_episodes(engine, stream_keys(3, 4))
        random_episodes(engine, stream_keys(4, 4))
    notices = [r.getMessage() for r in caplog.records if r.name == "relplan"]
    assert notices == [
        f"compiling the rollout kernel, once per installation, "
        f"~{K.COMPILE_SECONDS['rollout kernel']} s of CPU "
        "(run `relplan warmup` to do it ahead)"
    ]


def test_the_parallel_region_is_used_only_for_enough_work(monkeypatch) -> None:
    from relplan.sim import kernel as K

    monkeypatch.setattr(K, "get_num_threads", lambda: 2)
    assert not K.use_parallel(10, 100, None)  # mc at N = 10, to the horizon: 1,000 decisions
    assert K.use_parallel(100, 100, None)  # mc at N = 100: 10,000
    assert not K.use_parallel(100, 5, None)  # the same rollouts cut at depth 5
    assert not K.use_parallel(3, 10_000, None)  # fewer than two rows per thread
    assert K.use_parallel(1, 1, True) and not K.use_parallel(10**6, 100, False)  # as asked
    monkeypatch.setattr(K, "get_num_threads", lambda: 1)
    assert not K.use_parallel(10**6, 100, None)


def test_the_kernel_sizes_a_batch_by_its_depth_and_the_horizon_left(monkeypatch) -> None:
    from relplan.sim import kernel as K

    seen: list[tuple[int, int]] = []
    real = K.use_parallel

    def spy(rows: int, per_row: int, parallel: bool | None) -> bool:
        seen.append((rows, per_row))
        return real(rows, per_row, parallel)

    monkeypatch.setattr(K, "use_parallel", spy)
    engine = FastEngine(load_task(DOMAINS / "toolbox-horizon.rules"))  # horizon 100
    root = engine.reset(1, np.random.default_rng(0))
    kernel = RolloutKernel(engine)
    kernel.run(root.take(np.zeros(16, dtype=np.int64)), stream_keys(3, 16), None, 5, 0)
    kernel.run(root.take(np.zeros(16, dtype=np.int64)), stream_keys(3, 16), None, 5, 2)
    late = root.take(np.zeros(16, dtype=np.int64))
    late.steps[:] = 90
    kernel.run(late, stream_keys(3, 16), None, None, 0)
    random_episodes(engine, stream_keys(4, 6))
    assert seen == [(16, 5), (16, 3), (16, 10), (6, 100)]
