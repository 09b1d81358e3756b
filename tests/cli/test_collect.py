"""`relplan collect`: output file, determinism, --append, --explore, Ctrl-C, bad input."""

from __future__ import annotations

import signal
from collections.abc import Callable
from pathlib import Path

import pytest
from testsupport import TOOLBOX, runner

import relplan.cli.collect as collect_cli
from relplan.cli import app
from relplan.learn.collect import CollectStats
from relplan.learn.dataset import read_dataset


def run(*args: str):
    return runner.invoke(app, ["collect", *args], catch_exceptions=False)


def test_collect_writes_a_valid_deterministic_dataset(tmp_path: Path) -> None:
    out = tmp_path / "d.jsonl"
    r = run(TOOLBOX, "-o", str(out), "--rollouts", "20", "--episodes", "2", "--seed", "4", "-q")
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and "2 complete episode(s)" in r.output
    ds = read_dataset(out)
    assert ds.domain == "toolbox"
    assert {x.episode for x in ds.records} == {0, 1}
    finals = [x for x in ds.records if x.done]
    assert len(finals) == 2 and all(not x.actions for x in finals)
    live = [x for x in ds.records if not x.done]
    assert all(x.actions and x.taken for x in live)
    assert all(sum(a.rollouts for a in x.actions) == 20 for x in live)
    assert live[0].facts == ["(free A1)", "(free A2)", "(free A3)"]
    assert live[1].facts[-1].startswith("decision(")
    again = tmp_path / "e.jsonl"
    run(TOOLBOX, "-o", str(again), "--rollouts", "20", "--episodes", "2", "--seed", "4", "-q")
    assert again.read_text() == out.read_text()


def test_append_continues_the_episode_numbers(tmp_path: Path) -> None:
    out = tmp_path / "d.jsonl"
    run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "1", "-q")
    n1 = len(read_dataset(out))
    r = run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "1", "--append", "-q")
    assert r.exit_code == 0 and "in the file" in r.output
    ds = read_dataset(out)
    assert len(ds) > n1 and {x.episode for x in ds.records} == {0, 1}


def test_explore_takes_random_actions_and_stops_at_dead_ends(tmp_path: Path) -> None:
    out = tmp_path / "x.jsonl"
    r = run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "4", "--explore", "1.0", "-q")
    assert r.exit_code == 0, r.output
    ds = read_dataset(out)
    live = [x for x in ds.records if not x.done]
    assert live and all(x.explored for x in live)
    ends = [x for x in ds.records if x.done]
    assert len(ends) == 4 and any(x.dead_end for x in ends)
    # an episode ends at its first dead end: nothing after it in that episode
    for e in ends:
        assert e.step == max(x.step for x in ds.records if x.episode == e.episode)


def hook_on_step(
    monkeypatch: pytest.MonkeyPatch, hook: Callable[[CollectStats, Callable], None]
) -> None:
    """Run `relplan collect` with ``hook(stats, on_step)`` in place of its step callback."""
    real = collect_cli.collect

    def hooked(*args, **kwargs):
        inner = kwargs["on_step"]
        kwargs["on_step"] = lambda stats: hook(stats, inner)
        return real(*args, **kwargs)

    monkeypatch.setattr(collect_cli, "collect", hooked)


def test_ctrl_c_keeps_every_completed_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "i.jsonl"

    def interrupt(stats: CollectStats, on_step: Callable) -> None:
        on_step(stats)
        if stats.records == 7:
            raise KeyboardInterrupt

    hook_on_step(monkeypatch, interrupt)
    r = run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "5", "-q")
    assert r.exit_code == 130
    assert "interrupted: kept 7 states" in r.output
    assert len(read_dataset(out)) == 7
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_between_steps_not_inside_the_planner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signame: str
) -> None:
    # A KeyboardInterrupt raised where the signal lands can land inside numba's rollout
    # kernel, which turns it into a SystemError (a traceback, exit 1). The signal must only
    # ask to stop; the collection stops at the next step boundary.
    sig = getattr(signal, signame)
    before = signal.getsignal(sig)
    out = tmp_path / "s.jsonl"
    carried_on: list[int] = []

    def signal_mid_step(stats: CollectStats, on_step: Callable) -> None:
        if stats.records == 5:
            signal.raise_signal(sig)  # as if it arrived in the middle of planning
            carried_on.append(stats.records)  # the planner's code runs on undisturbed
        on_step(stats)

    hook_on_step(monkeypatch, signal_mid_step)
    r = run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "5", "--twin", "-q")
    assert carried_on == [5]
    assert r.exit_code == 130 and "interrupted: kept 5 states" in r.output
    assert len(read_dataset(out)) == 5 and not list(tmp_path.glob(".*.tmp"))
    assert signal.getsignal(sig) == before  # the command's handler is gone again


def test_an_interrupt_wrapped_by_numba_is_still_an_interrupt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "w.jsonl"

    def numba_wrapped_interrupt(stats: CollectStats, on_step: Callable) -> None:
        on_step(stats)
        if stats.records == 3:
            try:  # what numba's dispatcher does with an exception in a callback
                raise KeyboardInterrupt
            except KeyboardInterrupt as exc:
                raise SystemError("returned a result with an exception set") from exc

    hook_on_step(monkeypatch, numba_wrapped_interrupt)
    r = run(TOOLBOX, "-o", str(out), "-n", "10", "-e", "5", "-q")
    assert r.exit_code == 130 and "interrupted: kept 3 states" in r.output
    assert len(read_dataset(out)) == 3


def test_bad_input(tmp_path: Path) -> None:
    r = run(TOOLBOX, "-o", str(tmp_path / "no" / "d.jsonl"), "-q")
    assert r.exit_code == 1 and "does not exist" in r.output
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{oops\n")
    r = run(TOOLBOX, "-o", str(bad), "--append", "-q")
    assert r.exit_code == 1 and "bad.jsonl:1: not valid JSON" in r.output
    other = tmp_path / "other.jsonl"
    other.write_text(
        '{"v": 1, "domain": "x", "domain_hash": "0000", "episode": 0, "step": 0, "facts": []}\n'
    )
    r = run(TOOLBOX, "-o", str(other), "--append", "-q")
    assert r.exit_code == 1 and "holds data of domain 'x'" in r.output
    assert len(read_dataset(other)) == 1
    r = run(TOOLBOX, "-o", str(tmp_path / "z.jsonl"), "--explore", "1.5", "-q")
    assert r.exit_code != 0
    r = run(str(tmp_path / "missing.rules"), "-o", str(tmp_path / "z.jsonl"), "-q")
    assert r.exit_code == 1
