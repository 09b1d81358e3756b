"""Datasets: schema, validated reading with file:line, atomic writing, --append."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from relplan.learn.dataset import (
    ActionRecord,
    DatasetWriter,
    StateRecord,
    decision_fact,
    fact_key,
    read_dataset,
    state_facts,
    write_dataset,
)
from relplan.learn.errors import LearnError
from relplan.sim import reference as R


def rec(
    episode: int = 0, step: int = 0, facts=("(free A1)",), actions=None, h: str = "abc"
) -> StateRecord:
    if actions is None:
        actions = [ActionRecord(action="WAIT", best=-3.0, mean=-5.5, rollouts=4)]
    return StateRecord(
        domain="d", domain_hash=h, episode=episode, step=step, facts=list(facts), actions=actions
    )


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "d.jsonl"
    records = [rec(0, 0), rec(0, 1, ("(free A1)", "(grasping A1 H)=0.5", decision_fact("WAIT")))]
    assert write_dataset(path, records) == 2
    ds = read_dataset(path)
    assert ds.records == records
    assert ds.domain == "d" and ds.domain_hash == "abc" and ds.n_pairs == 2
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(x)["v"] == 1 for x in lines)


def test_fact_key_strips_durations_only() -> None:
    assert fact_key("(grasping A3 Long1)=5") == "(grasping A3 Long1)"
    assert fact_key("(grasping A3 Long1)=0.25") == "(grasping A3 Long1)"
    assert fact_key("(free A1)") == "(free A1)"
    assert (
        fact_key("decision(activate_grasping A3 Long1)") == "decision(activate_grasping A3 Long1)"
    )


def test_state_facts_of_an_engine_state(toolbox) -> None:
    s = R.reset(toolbox, R.RngDraws(__import__("numpy").random.default_rng(0)))
    grasp = toolbox.decision_index("activate_grasping A1 Handle")
    s2 = R.step(toolbox, s, grasp, R.RngDraws(__import__("numpy").random.default_rng(0))).state
    facts = state_facts(toolbox, s2)
    assert "(grasping A1 Handle)=1" in facts
    assert facts[-1] == "decision(activate_grasping A1 Handle)"
    assert state_facts(toolbox, s) == ["(free A1)", "(free A2)", "(free A3)"]


@pytest.mark.parametrize(
    ("line", "expect"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"v": 1, "domain": "d"}', "invalid record"),
        (
            '{"v": 1, "domain": "d", "domain_hash": "abc", "episode": 0, "step": 0, "facts": [],'
            ' "actions": [{"action": "WAIT", "best": null, "mean": null, "rollouts": 3}]}',
            "needs numeric best and mean",
        ),
        (
            '{"v": 1, "domain": "d", "domain_hash": "abc", "episode": 0, "step": 0,'
            ' "facts": ["free A1"]}',
            "neither",
        ),
        (
            '{"v": 1, "domain": "d", "domain_hash": "abc", "episode": 0, "step": 0, "facts": [],'
            ' "actions": [{"action": "WAIT", "best": 1, "mean": 1, "rollouts": 3, '
            '"successes": 4}]}',
            "more than the action's 3 rollouts",
        ),
        (
            '{"v": 7, "domain": "d", "domain_hash": "abc", "episode": 0, "step": 0, "facts": []}',
            "schema version 7",
        ),
        (
            '{"v": 1, "domain": "d", "domain_hash": "abc", "episode": 0, "step": 0,'
            ' "facts": [], "x": 1}',
            "invalid record",
        ),
    ],
)
def test_bad_line_reports_file_and_line(tmp_path: Path, line: str, expect: str) -> None:
    path = tmp_path / "bad.jsonl"
    good = rec().model_dump_json()
    path.write_text(good + "\n\n" + line + "\n" + good + "\n")
    with pytest.raises(LearnError) as exc:
        read_dataset(path)
    assert f"{path}:3:" in exc.value.message
    assert expect in exc.value.message


def test_truncated_last_line_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "cut.jsonl"
    write_dataset(path, [rec(0, 0), rec(0, 1)])
    data = path.read_bytes()
    path.write_bytes(data[:-20])
    with pytest.raises(LearnError, match=r"cut.jsonl:2: not valid JSON"):
        read_dataset(path)


def test_empty_missing_and_mixed(tmp_path: Path) -> None:
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n")
    with pytest.raises(LearnError, match="empty"):
        read_dataset(empty)
    assert len(read_dataset(empty, allow_empty=True)) == 0
    with pytest.raises(LearnError, match="no such dataset file"):
        read_dataset(tmp_path / "nope.jsonl")
    mixed = tmp_path / "mixed.jsonl"
    mixed.write_text(rec(h="abc").model_dump_json() + "\n" + rec(h="xyz").model_dump_json() + "\n")
    with pytest.raises(LearnError, match=r"mixed.jsonl:2: record from domain"):
        read_dataset(mixed)


def test_append_keeps_old_records_and_checks_domain(tmp_path: Path) -> None:
    path = tmp_path / "a.jsonl"
    write_dataset(path, [rec(0, 0), rec(0, 1)])
    with DatasetWriter(path, append=True) as w:
        assert w.existing == 2 and w.next_episode == 1 and w.domain_hash == "abc"
        w.write(rec(1, 0))
    assert [(r.episode, r.step) for r in read_dataset(path).records] == [(0, 0), (0, 1), (1, 0)]
    with pytest.raises(LearnError, match="another domain"):
        with DatasetWriter(path, append=True) as w:
            w.write(rec(2, 0, h="other"))
    assert len(read_dataset(path)) == 3
    # without --append the file is replaced
    write_dataset(path, [rec(5, 0)])
    assert [r.episode for r in read_dataset(path).records] == [5]


def test_append_to_a_file_without_final_newline(tmp_path: Path) -> None:
    path = tmp_path / "n.jsonl"
    path.write_text(rec(0, 0).model_dump_json())
    write_dataset(path, [rec(1, 0)], append=True)
    assert len(read_dataset(path)) == 2


def test_interrupted_writer_keeps_every_completed_record(tmp_path: Path) -> None:
    path = tmp_path / "i.jsonl"
    write_dataset(path, [rec(0, 0)])
    with pytest.raises(KeyboardInterrupt):
        with DatasetWriter(path, append=True) as w:
            w.write(rec(1, 0))
            w.write(rec(1, 1))
            # while the writer is open the target still holds the old, valid content
            assert len(read_dataset(path)) == 1
            raise KeyboardInterrupt
    assert [(r.episode, r.step) for r in read_dataset(path).records] == [(0, 0), (1, 0), (1, 1)]
    assert not list(tmp_path.glob(".*.tmp")), "the temp file is renamed, not left behind"


def test_discard_leaves_target_untouched(tmp_path: Path) -> None:
    path = tmp_path / "k.jsonl"
    write_dataset(path, [rec(0, 0)])
    w = DatasetWriter(path)
    w.write(rec(3, 0))
    w.discard()
    assert [r.episode for r in read_dataset(path).records] == [0]
    assert not list(tmp_path.glob(".*.tmp"))


def test_writer_needs_an_existing_directory(tmp_path: Path) -> None:
    with pytest.raises(LearnError, match="does not exist"):
        DatasetWriter(tmp_path / "no" / "such.jsonl")


def test_value_is_max_best_over_tried_actions() -> None:
    r = rec(
        actions=[
            ActionRecord(action="WAIT", best=-3.0, mean=-5.0, rollouts=2),
            ActionRecord(action="a", best=7.0, mean=1.0, rollouts=3),
            ActionRecord(action="b", best=None, mean=None, rollouts=0),
        ]
    )
    assert r.value() == 7.0
    assert rec(actions=[]).value() is None


def test_success_counts_are_written_by_collect_and_omitted_when_unknown(
    toolbox, toolbox_data
) -> None:
    lines = toolbox_data.read_text().splitlines()
    first = json.loads(lines[0])
    assert all("successes" in a for a in first["actions"])  # collect counts them
    counts = [a["successes"] for r in map(json.loads, lines) for a in r["actions"]]
    assert any(c > 0 for c in counts) and any(c == 0 for c in counts)
    bare = ActionRecord(action="WAIT", best=1.0, mean=1.0, rollouts=2)
    assert "successes" not in bare.model_dump_json()  # unknown: left out, as before


def test_a_planners_q_is_the_target_and_is_left_out_when_absent() -> None:
    """Records of a tree search carry its Q per action; the V target is then the best Q
    (an expectation over outcomes), not the best rollout return; mc records have none."""
    acts = [
        ActionRecord(action="risky", best=97.0, mean=20.0, rollouts=8, q=15.6),
        ActionRecord(action="safe", best=94.0, mean=93.5, rollouts=21, q=94.0),
        ActionRecord(action="untried", best=None, mean=None, rollouts=0, q=10.0),
    ]
    rec = StateRecord(domain="d", domain_hash="00", episode=0, step=0, facts=[], actions=acts)
    assert rec.value() == 94.0
    without = [a.model_copy(update={"q": None}) for a in acts]
    assert rec.model_copy(update={"actions": without}).value() == 97.0
    assert '"q"' not in without[0].model_dump_json()
    assert StateRecord.model_validate_json(rec.model_dump_json()) == rec
    with pytest.raises(ValueError, match="finite"):
        ActionRecord(action="a", best=1.0, mean=1.0, rollouts=1, q=float("inf"))
