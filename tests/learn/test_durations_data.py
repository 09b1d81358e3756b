"""Datasets of a task with random durations record the drawn lengths (as the running
activities' remaining times), and the features ignore them."""

from __future__ import annotations

import re
from pathlib import Path

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.learn.collect import collect
from relplan.learn.dataset import DatasetWriter, fact_key, read_dataset

ROOT = Path(__file__).resolve().parents[2]


def test_records_show_the_drawn_grasp_lengths_and_features_ignore_them(tmp_path: Path) -> None:
    task = ground(load_file(ROOT / "domains" / "toolbox-durations.rules").domain)
    path = tmp_path / "d.jsonl"
    with DatasetWriter(path) as w:
        collect(task, w, rollouts=20, episodes=4, explore=0.5, seed=1, engine="fast")
    data = read_dataset(path)
    # right after its start a grasp's remaining time is the drawn length: 1, 2 or 3
    started = set()
    for rec in data.records:
        taken = rec.facts[-1] if rec.facts and rec.facts[-1].startswith("decision(") else ""
        m = re.match(r"decision\(activate_grasping (\S+) (\S+)\)", taken)
        if m:
            lit = next(f for f in rec.facts if f.startswith(f"(grasping {m[1]} {m[2]})="))
            started.add(float(lit.rsplit("=", 1)[1]))
    assert started == {1.0, 2.0, 3.0}
    assert fact_key("(grasping A1 Handle)=3") == fact_key("(grasping A1 Handle)=1")
