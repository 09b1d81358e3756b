"""The `ties` setting of dataset parts and planners: it parses, keeps old spec hashes, and
reaches the mc planner of the collection and of the planning runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from testsupport import DOMAINS, TOOLBOX, experiment_output, load_task

from relplan.experiments import library, load_config
from relplan.experiments.config import ConfigError, DatasetPart, PlannerSpec, parse_config
from relplan.learn.dataset import read_dataset
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import TIE_TOLERANCE

# Few rollouts on the thesis's toolbox with rollouts that ignore dead ends: most steps have
# no rollout that reached the goal, so every tried action ties and the rule decides.
CONFIG = f"""
name = "ties"
domain = "{TOOLBOX}"
seed = 3

[datasets.first]
rollouts = 8
episodes = 2
rollout_horizon = 30
ties = "first"

[datasets.random]
rollouts = 8
episodes = 2
rollout_horizon = 30

[planning]
rollouts = [8]
runs = 6
rollout_dead_ends = false

[planners.mc-first]
rollout_horizon = 30
ties = "first"

[planners.mc-random]
rollout_horizon = 30
"""


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return experiment_output(tmp_path_factory, "ties", CONFIG)


def test_the_option_parses_and_is_left_out_of_the_dump_at_its_default() -> None:
    cfg = parse_config(CONFIG)
    assert cfg.datasets["first"].parts[0].ties == "first"
    assert cfg.datasets["random"].parts[0].ties == "random"
    assert cfg.planners["mc-first"].ties == "first" and cfg.planners["mc-random"].ties == "random"
    # without the option a spec dumps as before it existed: stored results stay valid
    dump = cfg.model_dump(mode="json")
    assert "ties" not in json.dumps(dump["datasets"]["random"]) and "ties" not in json.dumps(
        dump["planners"]["mc-random"]
    )
    assert dump["datasets"]["first"]["parts"][0]["ties"] == "first"
    assert dump["planners"]["mc-first"]["ties"] == "first"
    assert "ties" not in DatasetPart(rollouts=1, episodes=1).model_dump(mode="json")
    assert "ties" not in PlannerSpec().model_dump(mode="json")


@pytest.mark.parametrize(
    ("edit", "where"),
    [
        (('ties = "first"\n\n[datasets.random]', 'ties = "lowest"\n\n[datasets.random]'), "ties"),
        (
            (
                "[planners.mc-random]\n",
                '[planners.mc-random]\nplanner = "random"\nties = "first"\n',
            ),
            "is an mc setting",
        ),
    ],
)
def test_bad_ties_are_config_errors(edit: tuple[str, str], where: str) -> None:
    with pytest.raises(ConfigError, match=where):
        parse_config(CONFIG.replace(*edit))


def _first_of_the_best(record) -> str:
    """The action the 'first' rule takes in a record: the lowest-index tried action at the
    max best return (the record lists its actions in decision-index order)."""
    tried = [a for a in record.actions if a.rollouts > 0]
    top = max(a.best for a in tried)
    return next(a.action for a in tried if a.best >= top - TIE_TOLERANCE * max(1.0, abs(top)))


def test_datasets_are_collected_with_their_rule(out: Path) -> None:
    first = [r for r in read_dataset(out / "datasets" / "first.jsonl").records if r.actions]
    rand = [r for r in read_dataset(out / "datasets" / "random.jsonl").records if r.actions]
    assert first and rand
    assert all(r.taken == _first_of_the_best(r) for r in first)
    assert any(r.taken != _first_of_the_best(r) for r in rand)


def test_planning_runs_use_their_planners_rule(out: Path) -> None:
    with (out / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["planner"] for r in rows} == {"mc-first", "mc-random"} and len(rows) == 12
    task = load_task(DOMAINS / "toolbox.rules")
    for ties in ("first", "random"):
        spec = PlannerSpec(rollout_horizon=30, ties=ties).model_dump(mode="json")
        # a planning run is the mc planner with the spec's rule, seed for seed
        opts = MCOptions(rollouts=8, rollout_horizon=30, rollout_dead_ends=False, ties=ties)
        for seed in (5, 6, 7):
            ran = library.plan_episode(
                task,
                domain_path=None,
                planner=spec,
                rollouts=8,
                rollout_dead_ends=False,
                model_path=None,
                model_hash=None,
                seed=seed,
            )
            direct = run_episode(task, MCPlanner(task, opts), seed, 0, keep_records=False)
            assert (ran.steps, ran.success) == (direct.steps, direct.success)


def test_the_thesis_configs_take_the_first_maximum_and_keep_random_ties_as_a_variant() -> None:
    root = DOMAINS.parent / "experiments"
    for name in (
        "thesis-features",
        "thesis-planning",
        "thesis-planning-deadend-rollouts",
        "thesis-planning-ablations",
    ):
        cfg = load_config(root / f"{name}.toml")
        parts = [part for d in cfg.datasets.values() for part in d.parts]
        assert parts and all(part.ties == "first" for part in parts), name
        assert all(p.ties == "first" for p in cfg.planners.values()), name
    thesis = load_config(root / "thesis-planning.toml")
    variant = load_config(root / "thesis-planning-random-ties.toml")
    as_random = thesis.model_copy(
        update={
            "datasets": {
                k: d.model_copy(
                    update={
                        "parts": tuple(p.model_copy(update={"ties": "random"}) for p in d.parts)
                    }
                )
                for k, d in thesis.datasets.items()
            },
            "planners": {
                k: p.model_copy(update={"ties": "random"}) for k, p in thesis.planners.items()
            },
        }
    )
    # the same experiment but for the rule (figures and names aside)
    assert variant.fingerprint() == as_random.fingerprint()
    assert {f.name for f in variant.figures} == {f"{f.name}-random-ties" for f in thesis.figures}
