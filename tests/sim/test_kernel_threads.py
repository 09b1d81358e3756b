"""The rollout kernel's choice between the parallel region and one thread
(relplan.sim.kernel.RegionChoice): the faster way by measured wall time per decision, the
other re-timed at growing gaps, a change of load noticed; results the same either way."""

from __future__ import annotations

import numpy as np
import pytest

from relplan.sim import kernel as K
from relplan.sim.kernel import PROBE_FIRST, PROBE_LAST, RegionChoice


def _play(choice: RegionChoice, cost: dict[bool, float], batches: int) -> list[bool]:
    """``batches`` batches of 100 decisions each, ``cost[way]`` seconds per decision."""
    ways = []
    for _ in range(batches):
        way = choice.pick()
        ways.append(way)
        choice.record(way, cost[way] * 100, 100)
    return ways


def test_under_load_it_runs_serially_and_probes_at_doubling_gaps() -> None:
    choice = RegionChoice()
    ways = _play(choice, {True: 2.5, False: 1.0}, 600)  # the other core taken
    assert ways[:2] == [True, False]  # both ways timed first
    probes = [i for i, w in enumerate(ways) if w][1:]
    assert probes[0] == 3 + PROBE_FIRST  # serial won twice (batches 2 and 3), then ran
    gaps = np.diff(probes).tolist()
    assert gaps[:4] == [2 * PROBE_FIRST + 1, 4 * PROBE_FIRST + 1, 8 * PROBE_FIRST + 1, 129]
    assert max(gaps) == PROBE_LAST + 1
    # the cost of probing: within 2 % of running serially all along
    spent = sum(2.5 if w else 1.0 for w in ways[100:])
    assert spent / len(ways[100:]) < 1.02


def test_on_a_quiet_machine_it_keeps_the_parallel_region() -> None:
    choice = RegionChoice()
    ways = _play(choice, {True: 0.75, False: 1.0}, 400)
    assert ways[1] is False  # the serial way timed once
    assert sum(not w for w in ways) < 10
    assert choice.switches == 0


def test_a_change_of_load_is_noticed_within_the_longest_gap() -> None:
    choice = RegionChoice()
    _play(choice, {True: 2.5, False: 1.0}, 600)
    assert choice.best == 0
    ways = _play(choice, {True: 0.75, False: 1.0}, PROBE_LAST + 1)  # the other core freed
    assert choice.best == 1
    switched = ways.index(True)
    assert all(ways[switched : switched + PROBE_FIRST])  # the new way runs PROBE_FIRST batches
    _play(choice, {True: 2.5, False: 1.0}, PROBE_LAST + 1)  # and taken again
    assert choice.best == 0 and choice.switches == 3


def test_one_lucky_probe_does_not_change_its_mind() -> None:
    choice = RegionChoice()
    _play(choice, {True: 2.5, False: 1.0}, 100)
    assert choice.best == 0 and choice.switches == 1
    while not choice.pick():
        choice.record(False, 100.0, 100)
    choice.record(True, 50.0, 100)  # a probe of the parallel way, lucky once
    assert choice.best == 0 and choice.pick() is True  # probed again at once
    choice.record(True, 250.0, 100)
    assert choice.best == 0 and choice.pick() is False and choice.switches == 1


def test_a_batch_that_simulated_nothing_teaches_nothing() -> None:
    choice = RegionChoice()
    choice.record(True, 5.0, 0)
    assert np.isnan(choice.cost).all() and choice.pick() is True


def test_the_kernel_follows_the_measured_times_and_gives_the_same_results(monkeypatch) -> None:
    pytest.importorskip("numba")
    from testsupport import DOMAINS, load_task

    from relplan.sim.engine import FastEngine
    from relplan.sim.streams import stream_keys

    engine = FastEngine(load_task(DOMAINS / "toolbox-horizon.rules"))
    root = engine.reset(1, np.random.default_rng(0))
    serial = K.RolloutKernel(engine, parallel=False)
    auto = K.RolloutKernel(engine)
    serial.run(root.take(np.zeros(8, dtype=np.int64)), stream_keys(1, 8), None, None, 0)

    clock = [0.0]
    seen: list[bool] = []
    real_call = K._call

    def timed_call(fn, parallel, *args):
        seen.append(parallel)
        out = real_call(fn, False, *args)  # one thread, whatever the test machine has
        clock[0] += (2.5 if parallel else 1.0) * int(out[3].sum()) * 1e-6  # out[3]: taken
        return out

    monkeypatch.setattr(K, "get_num_threads", lambda: 2)  # a candidate batch
    monkeypatch.setattr(K, "_call", timed_call)
    monkeypatch.setattr(K.time, "perf_counter", lambda: clock[0])
    for r in range(40):
        keys = stream_keys(100 + r, 100)
        a, b = root.take(np.zeros(100, dtype=np.int64)), root.take(np.zeros(100, dtype=np.int64))
        got = auto.run(a, keys, None, None, 0)
        want = serial.run(b, keys, None, None, 0)
        np.testing.assert_array_equal(got.returns, want.returns)
        np.testing.assert_array_equal(a.facts, b.facts)
    auto_seen = seen[::2]  # every other call is the serial kernel's
    assert auto_seen[:2] == [True, False]
    assert sum(auto_seen[2:]) <= 2  # serial from then on, but for the probes
    assert list(auto.choices) == [((100).bit_length(), False)]
