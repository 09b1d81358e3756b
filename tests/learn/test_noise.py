"""Twin estimates (`collect --twin`) and the noise floor of the targets (relplan.learn.noise)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from relplan.ground.task import GroundTask
from relplan.learn.collect import collect, twin_generator
from relplan.learn.dataset import (
    ActionRecord,
    Dataset,
    DatasetWriter,
    StateRecord,
    read_dataset,
)
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.noise import noise_floor, twin_pairs
from relplan.learn.train import fit_model
from relplan.plan.episode import episode_seeds

# A record as relplan wrote them before twins existed (docs/data.md's example, one line).
OLD_LINE = (
    '{"v":1,"domain":"toolbox","problem":null,"domain_hash":"bb902179ee951f69","episode":0,'
    '"step":1,"time":0.0,"facts":["(busy A1)","(grasping A1 Handle)=1",'
    '"decision(activate_grasping A1 Handle)"],"success":false,"dead_end":false,'
    '"truncated":false,"actions":[{"action":"WAIT","best":87.0,"mean":12.4,"rollouts":83},'
    '{"action":"activate_graspingscrew A3","best":null,"mean":null,"rollouts":0}],'
    '"taken":"WAIT","explored":false}'
)


def _collect(task: GroundTask, path: Path, *, twin: bool, seed: int = 3) -> list[StateRecord]:
    with DatasetWriter(path) as w:
        stats = collect(task, w, rollouts=12, episodes=2, explore=0.3, seed=seed, twin=twin)
    records = read_dataset(path).records
    assert stats.twins == (sum(1 for r in records if not r.done) if twin else 0)
    return records


def _without_twins(r: StateRecord) -> StateRecord:
    return r.model_copy(
        update={
            "actions": [
                a.model_copy(update={"twin": None, "twin_successes": None}) for a in r.actions
            ]
        }
    )


@pytest.fixture(scope="module")
def twinned(toolbox: GroundTask, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("twin") / "twin.jsonl"
    _collect(toolbox, path, twin=True)
    return path


# -- the dataset field ---------------------------------------------------------------------


def test_an_old_file_without_twins_reads_and_writes_unchanged(tmp_path: Path) -> None:
    path = tmp_path / "old.jsonl"
    path.write_text(OLD_LINE + "\n")
    (rec,) = read_dataset(path).records
    assert all(a.twin is None for a in rec.actions) and not rec.has_twins
    # a missing twin is not written back as null: the line is byte for byte the same
    assert rec.model_dump_json() == OLD_LINE
    assert "twin" not in json.dumps(rec.model_dump(mode="json"))


def test_a_twin_is_validated_like_best(tmp_path: Path) -> None:
    ok = ActionRecord(action="WAIT", best=1.0, mean=0.5, rollouts=2, twin=3.0)
    assert json.loads(ok.model_dump_json())["twin"] == 3.0
    # the other evaluation may have tried an action this one did not
    assert ActionRecord(action="WAIT", best=None, mean=None, rollouts=0, twin=3.0).twin == 3.0
    with pytest.raises(ValueError, match="finite"):
        ActionRecord(action="WAIT", best=1.0, mean=0.5, rollouts=2, twin=math.inf)
    obj = json.loads(OLD_LINE)
    obj["actions"][0]["twin"] = "high"
    path = tmp_path / "bad.jsonl"
    path.write_text(OLD_LINE + "\n" + json.dumps(obj) + "\n")
    with pytest.raises(LearnError, match=r"bad\.jsonl:2: invalid record: actions\.0\.twin"):
        read_dataset(path)


# -- collecting twins ----------------------------------------------------------------------


def test_twins_leave_every_other_field_unchanged(
    toolbox: GroundTask, twinned: Path, tmp_path: Path
) -> None:
    plain = _collect(toolbox, tmp_path / "plain.jsonl", twin=False)
    twins = read_dataset(twinned).records
    assert len(plain) == len(twins) > 4
    assert [_without_twins(r) for r in twins] == plain
    assert not any(r.has_twins for r in plain)
    # every decision state has twins, final states (no actions) none
    assert all(r.has_twins == (not r.done) for r in twins)
    # same seed, same twins
    again = _collect(toolbox, tmp_path / "again.jsonl", twin=True)
    assert again == twins


def test_twins_are_an_independent_second_evaluation(twinned: Path) -> None:
    records = read_dataset(twinned).records
    pairs = [(a.best, a.twin) for r in records for a in r.actions]
    both = [(b, t) for b, t in pairs if b is not None and t is not None]
    assert len(both) > 20
    # independent draws: the twin differs from best somewhere (12 rollouts: often)
    assert any(b != t for b, t in both)
    # and an action's twin is None exactly where the second evaluation gave it no rollout,
    # which is not always where the first gave it none
    assert any((b is None) != (t is None) for b, t in pairs)


def test_the_twin_generator_is_a_fourth_stream_of_the_episode_seed() -> None:
    child = np.random.SeedSequence([5, 2]).spawn(4)[3]
    a = twin_generator(5, 2).random(4)
    assert np.array_equal(a, np.random.default_rng(child).random(4))
    for g in episode_seeds(5, 2):  # none of the world / planner / explore streams
        assert not np.array_equal(a, g.random(4))
    assert not np.array_equal(a, twin_generator(5, 3).random(4))


# -- the noise floor -----------------------------------------------------------------------


def _rec(step: int, *actions: tuple[float | None, float | None]) -> StateRecord:
    """A hand-made record; each action is (best, twin)."""
    return StateRecord(
        domain="d",
        domain_hash="h",
        episode=0,
        step=step,
        facts=[],
        actions=[
            ActionRecord(
                action=f"a{i}",
                best=b,
                mean=b,
                rollouts=0 if b is None else 1,
                twin=t,
            )
            for i, (b, t) in enumerate(actions)
        ],
    )


HAND = [
    _rec(0, (10.0, 12.0), (5.0, 1.0)),  # V: 10 vs 12; Q: 10/12, 5/1
    _rec(1, (0.0, 0.0), (None, None)),  # V: 0 vs 0; Q: 0/0 (the untried action: no row)
    _rec(2, (3.0, None), (2.0, 4.0)),  # V: not comparable (a0 only in the first); Q: 2/4
    _rec(3),  # a final state: nothing
]


def test_noise_floor_of_q_targets_by_hand() -> None:
    nf = noise_floor(HAND, "Q")
    # pairs (10,12) (5,1) (0,0) (2,4): squared differences 4 16 0 4, mean 6, half of it 3
    assert nf.target == "Q" and nf.rows == 4 and nf.unit == "state-action pairs"
    assert nf.noise_var == pytest.approx(3.0)
    assert nf.sigma2 == pytest.approx(np.var([10, 5, 0, 2], ddof=1))
    assert nf.chi == pytest.approx(3.0 / np.var([10, 5, 0, 2], ddof=1))
    fixed = noise_floor(HAND, "Q", sigma2=12.0)
    assert fixed.sigma2 == 12.0 and fixed.chi == pytest.approx(0.25)


def test_noise_floor_of_v_targets_by_hand() -> None:
    y, y2 = twin_pairs(HAND, "V")
    assert y.tolist() == [10.0, 0.0] and y2.tolist() == [12.0, 0.0]
    nf = noise_floor(HAND, "V")
    # differences -2 and 0: mean square 2, noise variance 1; σ² of (10, 0) is 50
    assert nf.rows == 2 and nf.unit == "states"
    assert nf.noise_var == pytest.approx(1.0)
    assert nf.chi == pytest.approx(1.0 / 50.0)
    assert noise_floor(HAND, "V", sigma2=4.0).chi == pytest.approx(0.25)
    assert math.isnan(noise_floor(HAND, "V", sigma2=0.0).chi)


def test_noise_floor_needs_twins() -> None:
    plain = [_rec(0, (1.0, None), (2.0, None)), _rec(1)]
    for target in ("V", "Q"):
        with pytest.raises(LearnError) as exc:
            noise_floor(plain, target)  # type: ignore[arg-type]
        assert "no record has twin estimates" in exc.value.message
        assert "--twin" in exc.value.hint
    # twins, but never over the same action set: no V row
    with pytest.raises(LearnError, match="different sets of actions"):
        noise_floor([HAND[2]], "V")
    with pytest.raises(ValueError, match="target"):
        noise_floor(HAND, "W")  # type: ignore[arg-type]


def test_fit_model_reports_the_test_sets_floor_against_the_training_variance(
    toolbox_dataset: Dataset, twinned: Path
) -> None:
    test = read_dataset(twinned)
    for kind, target in ((FeatureKind.F, "V"), (FeatureKind.FA, "Q")):
        result = fit_model(toolbox_dataset, kind, test=test, lambdas=(0.01, 1.0))
        nf = result.noise_floor
        assert nf is not None and nf.target == target
        assert nf.sigma2 == pytest.approx(result.fit.sigma2)
        assert nf == noise_floor(test.records, target, sigma2=result.fit.sigma2)  # type: ignore[arg-type]
        # the training data (no twins) are not what the floor is about
        assert fit_model(toolbox_dataset, kind, lambdas=(1.0,)).noise_floor is None
        # without a test set, the training set's own twins give it
        own = fit_model(test, kind, lambdas=(1.0,)).noise_floor
        assert own is not None and own.rows == nf.rows
    # a test set without twins: no floor, even if the training data have twins
    assert fit_model(test, FeatureKind.F, test=toolbox_dataset, lambdas=(1.0,)).noise_floor is None


def test_dropping_unreached_keeps_the_rows_both_evaluations_reached() -> None:
    def a(name: str, best: float, twin: float, ok: int, twin_ok: int) -> ActionRecord:
        return ActionRecord(
            action=name, best=best, mean=best, rollouts=5, twin=twin, successes=ok,
            twin_successes=twin_ok,
        )  # fmt: skip

    recs = [
        StateRecord(
            domain="d", domain_hash="h", episode=0, step=0, facts=[],
            actions=[a("WAIT", 80, 84, 2, 1), a("x", 70, -100, 1, 0), a("y", -100, -100, 0, 0)],
        ),
        StateRecord(
            domain="d", domain_hash="h", episode=0, step=1, facts=[],
            actions=[a("WAIT", -100, 60, 0, 1)],  # reached by the twin only: left out
        ),
    ]  # fmt: skip
    y, y2 = twin_pairs(recs, "Q", drop_unreached=True)
    assert y.tolist() == [80] and y2.tolist() == [84]
    assert twin_pairs(recs, "Q")[0].tolist() == [80, 70, -100, -100]
    v, v2 = twin_pairs(recs, "V", drop_unreached=True)
    assert v.tolist() == [80] and v2.tolist() == [84]
    f = noise_floor(recs, "Q", sigma2=4.0, drop_unreached=True)
    assert (f.rows, f.noise_var, f.chi) == (1, 8.0, 2.0)
    bare = [r.model_copy(update={"actions": [x.model_copy(update={"twin_successes": None})
                                              for x in r.actions]}) for r in recs]  # fmt: skip
    with pytest.raises(LearnError, match="no success counts"):
        noise_floor(bare, "Q", drop_unreached=True)
