"""Fixtures of the learning tests: the toolbox task and a small dataset collected on it."""

from __future__ import annotations

from pathlib import Path

import pytest

from relplan.ground import ground
from relplan.ground.task import GroundTask
from relplan.lang.load import load_file
from relplan.learn.collect import collect
from relplan.learn.dataset import Dataset, DatasetWriter, read_dataset

ROOT = Path(__file__).resolve().parents[2]
TOOLBOX = ROOT / "domains" / "toolbox.rules"


@pytest.fixture(scope="session")
def toolbox() -> GroundTask:
    result = load_file(TOOLBOX)
    assert result.domain is not None
    return ground(result.domain, 10**6)


@pytest.fixture(scope="session")
def toolbox_data(toolbox: GroundTask, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A few exploring and greedy mc episodes (small rollouts: fast, yet every kind of row)."""
    path = tmp_path_factory.mktemp("data") / "toolbox.jsonl"
    with DatasetWriter(path) as w:
        collect(toolbox, w, rollouts=40, episodes=3, explore=0.4, seed=3)
        collect(toolbox, w, rollouts=40, episodes=2, seed=3, first_episode=3)
    return path


@pytest.fixture(scope="session")
def toolbox_dataset(toolbox_data: Path) -> Dataset:
    return read_dataset(toolbox_data)
