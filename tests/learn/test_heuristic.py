"""The ridge-* heuristics: batched evaluation agrees with the model on dataset rows."""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from relplan.learn import cache
from relplan.learn.collect import final_record, step_record
from relplan.learn.features import FeatureKind
from relplan.learn.heuristic import RidgeHeuristic, make_ridge_heuristic
from relplan.learn.model import save_model
from relplan.learn.train import fit_model
from relplan.plan.episode import run_episode
from relplan.plan.heuristic import Heuristic, HeuristicError, HeuristicRequest, make_heuristic
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.sim import make_simulator
from relplan.sim.batch import BatchState


@pytest.fixture(scope="module")
def episode(toolbox):
    """States of a fresh exploring episode (not the training data) with their records."""
    planner = MCPlanner(toolbox, MCOptions(rollouts=30))
    result = run_episode(toolbox, planner, seed=11, explore=0.5, keep_records=True)
    states = [r.state for r in result.records] + [result.final_state]
    records = [step_record(toolbox, 0, r) for r in result.records] + [final_record(toolbox, result)]
    return states, records, result


@pytest.mark.parametrize("kind", [k for k in FeatureKind if not k.lifted])
def test_batched_values_equal_the_model_on_records(toolbox, toolbox_dataset, episode, kind) -> None:
    states, records, result = episode
    model = fit_model(toolbox_dataset, kind, lam=0.1).model
    h = RidgeHeuristic(model, toolbox)
    assert isinstance(h, Heuristic)
    assert h.kind == ("action" if kind.actions else "state")
    live = states[:-1]  # the final state is done (worth 0)
    bs = BatchState.from_states(toolbox, live)
    app = make_simulator(toolbox).applicable(bs)
    d = model.space.design(records[:-1])
    pred = np.asarray(d.X @ model.coef).ravel() + model.intercept
    if kind.actions:
        q = h.action_values(bs, app)
        assert q.shape == (len(live), toolbox.n_decisions)
        assert np.isneginf(q[~app]).all()
        # design rows follow the records' action order: applicable decisions by index
        expect = [q[g, toolbox.decision_index(a)] for g, r in enumerate(records[:-1])
                  for a in (x.action for x in r.actions if x.best is not None)]  # fmt: skip
        assert np.allclose(expect, pred, atol=1e-9)
        assert np.allclose(h.state_values(bs, app), np.where(app, q, -np.inf).max(axis=1))
    else:
        v = h.state_values(bs, app)
        assert np.allclose(v, pred, atol=1e-9)
        with pytest.raises(NotImplementedError):
            h.action_values(bs, app)
    # done rows are worth 0
    final = BatchState.from_states(toolbox, [states[-1]])
    final.success[:] = result.success
    final.dead_end[:] = result.dead_end
    final.truncated[:] = result.truncated
    assert final.done[0]
    assert h.state_values(final, make_simulator(toolbox).applicable(final)).tolist() == [0.0]


def test_facts_the_model_never_saw_count_as_absent(toolbox, toolbox_dataset) -> None:
    model = fit_model(toolbox_dataset, FeatureKind.F, lam=0.1).model
    h = RidgeHeuristic(model, toolbox)
    unseen = [i for i, f in enumerate(toolbox.facts) if f not in model.space.facts]
    assert unseen, "toolbox has facts a small dataset never visits"
    bs = BatchState.empty(2, toolbox.n_facts)
    bs.facts[1, unseen] = True
    v = h.state_values(bs, np.ones((2, toolbox.n_decisions), dtype=bool))
    assert v[0] == v[1] == pytest.approx(model.intercept)
    assert 0 < h.coverage < 1


def test_factory_with_model_file(tmp_path: Path, toolbox, toolbox_dataset) -> None:
    model = fit_model(toolbox_dataset, FeatureKind.FA).model
    save_model(model, tmp_path / "fa")
    h = make_heuristic("ridge-FA", HeuristicRequest(task=toolbox, model=tmp_path / "fa.json"))
    assert isinstance(h, RidgeHeuristic) and h.kind == "action"
    with pytest.raises(HeuristicError, match="has features FA"):
        make_heuristic("ridge-F", HeuristicRequest(task=toolbox, model=tmp_path / "fa"))
    other = toolbox.__class__(**{**toolbox.__dict__, "domain_hash": "f" * 16})
    with pytest.raises(HeuristicError, match="was trained on domain") as exc:
        make_heuristic("ridge-FA", HeuristicRequest(task=other, model=tmp_path / "fa"))
    assert "--force" in (exc.value.hint or "")
    make_heuristic("ridge-FA", HeuristicRequest(task=other, model=tmp_path / "fa", force=True))


def test_factory_with_data_file(toolbox, toolbox_data: Path, caplog) -> None:
    caplog.set_level(logging.INFO, logger="relplan")
    h = make_ridge_heuristic("ridge-F", HeuristicRequest(task=toolbox, data=toolbox_data))
    assert h.kind == "state" and "fitted on" in caplog.text
    other = toolbox.__class__(**{**toolbox.__dict__, "domain_hash": "f" * 16})
    with pytest.raises(HeuristicError, match="the data come from domain"):
        make_ridge_heuristic("ridge-F", HeuristicRequest(task=other, data=toolbox_data))
    with pytest.raises(HeuristicError, match="not a ridge heuristic"):
        make_ridge_heuristic("lasso-F", HeuristicRequest(task=toolbox, data=toolbox_data))


def test_data_with_success_counts_are_fitted_without_unreached_rows(
    toolbox, toolbox_data: Path, tmp_path: Path
) -> None:
    from relplan.learn.heuristic import fit_from_data

    model = fit_from_data(toolbox_data, FeatureKind.F, toolbox)
    assert model.meta.training.drop_unreached and model.meta.training.dropped > 0
    # the same data without their counts (as an older relplan wrote them): fitted whole
    old = tmp_path / "old.jsonl"
    lines = []
    for line in toolbox_data.read_text().splitlines():
        r = json.loads(line)
        for a in r["actions"]:
            a.pop("successes", None)
        lines.append(json.dumps(r))
    old.write_text("\n".join(lines) + "\n")
    whole = fit_from_data(old, FeatureKind.F, toolbox)
    assert not whole.meta.training.drop_unreached
    assert whole.meta.training.rows == model.meta.training.rows + model.meta.training.dropped


def test_factory_default_model_is_built_once_and_cached(
    tmp_path: Path, toolbox, monkeypatch: pytest.MonkeyPatch, caplog
) -> None:
    # the notices go to the `relplan` logger (the CLI prints its INFO lines)
    caplog.set_level(logging.INFO, logger="relplan")
    monkeypatch.setenv("RELPLAN_CACHE", str(tmp_path / "cache"))
    small = cache.Recipe(rollouts=20, explore_episodes=2, greedy_episodes=1)
    monkeypatch.setattr(cache, "DEFAULT_RECIPE", small)
    h = make_heuristic("ridge-F", HeuristicRequest(task=toolbox))
    assert len(caplog.messages) == 1
    assert "no --model or --data given" in caplog.messages[0] and "cached in" in caplog.text
    caplog.clear()
    data, base = cache.cached_paths(toolbox, FeatureKind.F, small)
    assert data.exists() and base.with_name(base.name + ".npz").exists()
    assert str(data).startswith(str(tmp_path / "cache"))
    h2 = make_heuristic("ridge-F", HeuristicRequest(task=toolbox))
    assert "using the cached default model" in caplog.text
    assert np.array_equal(h.model.coef, h2.model.coef)
    # another kind reuses the cached data, a quiet request says nothing
    caplog.clear()
    make_heuristic("ridge-FA", HeuristicRequest(task=toolbox, quiet=True))
    assert caplog.messages == []
    assert len(list(data.parent.glob("data-*.jsonl"))) == 1


def test_cache_root_resolution(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("RELPLAN_CACHE", str(tmp_path / "a"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "b"))
    assert cache.cache_root() == tmp_path / "a"
    monkeypatch.delenv("RELPLAN_CACHE")
    assert cache.cache_root() == tmp_path / "b" / "relplan"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "relplan"
    assert cache.Recipe().key() != cache.Recipe(rollouts=7).key()


def test_default_recipe_stops_at_its_time_limit(tmp_path: Path, toolbox) -> None:
    """The collection keeps what it has when the limit passes (here: at the second step;
    the clock starts after the first, whose planning compiles numba's code on a new
    installation)."""
    from relplan.learn.dataset import read_dataset

    capped = cache.Recipe(rollouts=5, explore_episodes=1, greedy_episodes=3, time_limit=0.0)
    stats = cache.collect_default_data(toolbox, tmp_path / "d.jsonl", capped)
    assert stats.timed_out and stats.records == 2 and stats.episodes == 0
    assert len(read_dataset(tmp_path / "d.jsonl")) == 2
    whole = cache.Recipe(rollouts=5, explore_episodes=1, greedy_episodes=1, time_limit=600.0)
    stats = cache.collect_default_data(toolbox, tmp_path / "e.jsonl", whole)
    assert not stats.timed_out and stats.episodes == 2
    assert cache.Recipe().key() != cache.Recipe(time_limit=1.0).key()
    assert cache.random_reach(toolbox, 200) > 0  # toolbox gets the thesis's recipe


def test_default_lifted_model_is_trained_on_small_family_instances(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog
) -> None:
    import relplan
    from relplan.gen import toolbox_family as tf
    from relplan.learn.dataset import read_dataset

    caplog.set_level(logging.INFO, logger="relplan")
    monkeypatch.setenv("RELPLAN_CACHE", str(tmp_path / "cache"))
    small = cache.Recipe(rollouts=10, explore_episodes=0, greedy_episodes=1, time_limit=600)
    monkeypatch.setattr(cache, "LIFTED_RECIPE", small)
    big = relplan.ground(relplan.load_text(tf.whole_text(5, 5)).domain)
    h = make_heuristic("ridge-WL", HeuristicRequest(task=big))
    assert len(caplog.messages) == 1
    message = caplog.messages[0]
    assert "on toolbox_family3x3, toolbox_family3x4, toolbox_family4x4" in message
    (data,) = (tmp_path / "cache").glob("signature-*/data-*.jsonl")
    ds = read_dataset(data)
    assert len(ds.instances) == 3 and big.domain_hash not in ds.instances
    # the same model serves another instance of the domain from the cache
    other = relplan.ground(relplan.load_text(tf.whole_text(6, 6)).domain)
    h2 = make_heuristic("ridge-WL", HeuristicRequest(task=other))
    assert "using the cached default model" in caplog.messages[-1]
    assert np.array_equal(h.model.coef, h2.model.coef)


def test_default_recipe_falls_back_to_guided_episodes(
    tmp_path: Path, toolbox, monkeypatch: pytest.MonkeyPatch, caplog
) -> None:
    """When no random episode reaches the goal (here: none is run), the data are mc
    episodes with truncated rollouts valued by hff; all rows are fitted."""
    monkeypatch.setenv("RELPLAN_CACHE", str(tmp_path / "cache"))
    recipe = cache.Recipe(
        rollouts=5, probe_rollouts=0, guided_rollouts=5, guided_episodes=1, time_limit=600
    )
    monkeypatch.setattr(cache, "DEFAULT_RECIPE", recipe)
    caplog.set_level(logging.INFO, logger="relplan")
    h = make_heuristic("ridge-F", HeuristicRequest(task=toolbox))
    message = caplog.messages[0]
    assert "none of 0 random episodes reached the goal" in message
    # how many of the one guided episode's rollouts reach the goal depends on the draws
    assert "valued by hff" in message and re.search(r"; \d+ reached the goal\)", message)
    data, _ = cache.cached_paths(toolbox, FeatureKind.F, recipe)
    assert data.with_suffix(".guided").exists()
    assert not h.model.meta.training.drop_unreached
    # another kind on the same cached data knows they are guided
    h2 = make_heuristic("ridge-FA", HeuristicRequest(task=toolbox, quiet=True))
    assert not h2.model.meta.training.drop_unreached
