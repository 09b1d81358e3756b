"""Collecting with a tree search (relplan.learn.collect, ``planner=``): the records keep
the planner's Q per action, and a state's target is the best Q, which weighs a risky
action's dead ends where the best rollout return does not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testsupport import SHORTCUT, task_from_text

from relplan.learn.collect import collect, default_planner
from relplan.learn.dataset import DatasetWriter, read_dataset


def test_thts_records_carry_its_q_and_the_target_is_the_best_q(tmp_path: Path) -> None:
    task = task_from_text(SHORTCUT)
    out = tmp_path / "d.jsonl"
    with DatasetWriter(out) as w:
        stats = collect(task, w, rollouts=0, episodes=3, seed=2, planner=default_planner(task, 60))
    assert stats.episodes == 3
    live = [r for r in read_dataset(out).records if r.actions]
    assert live and all(a.q is not None for r in live for a in r.actions)
    for r in live:
        assert r.value() == max(a.q for a in r.actions)
    # the start state: the risky shortcut ends in a dead end 0.4 of the time; its Q weighs
    # that (an expectation over outcomes, here from the risk-valued initialisation, with no
    # visit), far below the safe start's
    start = live[0]
    risky = [a for a in start.actions if a.action.startswith("start_risky")]
    safe = [a for a in start.actions if a.action.startswith("start_safe")]
    assert risky and safe and max(a.q for a in risky) < min(a.q for a in safe) - 50
    # mc's target of the same state is the shortcut's lucky outcome, above every thts Q
    with DatasetWriter(tmp_path / "m.jsonl") as w:
        collect(task, w, rollouts=60, episodes=1, seed=2)
    mc_start = read_dataset(tmp_path / "m.jsonl").records[0]
    assert mc_start.facts == start.facts
    lucky = max(a.best for a in mc_start.actions if a.action.startswith("start_risky"))
    assert mc_start.value() == lucky > start.value()


def test_mc_records_are_as_before_and_twins_stay_mc_only(tmp_path: Path) -> None:
    task = task_from_text(SHORTCUT)
    out = tmp_path / "m.jsonl"
    with DatasetWriter(out) as w:
        collect(task, w, rollouts=20, episodes=1, seed=2)
    recs = [r for r in read_dataset(out).records if r.actions]
    assert all(a.q is None for r in recs for a in r.actions)
    assert '"q"' not in out.read_text()  # mc data keep their bytes
    for r in recs:
        assert r.value() == max(a.best for a in r.actions if a.best is not None)
    with DatasetWriter(tmp_path / "t.jsonl") as w, pytest.raises(ValueError, match="twin"):
        collect(task, w, rollouts=0, episodes=1, twin=True, planner=default_planner(task))
    assert np.isfinite(recs[0].value())
