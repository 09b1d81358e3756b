"""The `twin = true` dataset option and the `chi_floor` column of fits.csv / chi.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from testsupport import DOMAINS, ROOT, TOOLBOX, domain_task, experiment_output

from relplan.experiments import library, load_config
from relplan.experiments.config import DatasetPart, parse_config
from relplan.learn.collect import collect
from relplan.learn.dataset import DatasetWriter, StateRecord, read_dataset
from relplan.learn.features import FeatureKind
from relplan.learn.train import fit_model

CONFIG = f"""
name = "twin"
domain = "{TOOLBOX}"
seed = 0

[datasets.train]
rollouts = 10
states = 14
rollout_horizon = 20

[datasets.test]
rollouts = 10
states = 16
rollout_horizon = 20
twin = true

[datasets.plain]
parts = [{{ rollouts = 10, episodes = 1, rollout_horizon = 20 }}]

[datasets.mixed]
parts = [
  {{ rollouts = 10, episodes = 1, rollout_horizon = 20, twin = true }},
  {{ rollouts = 10, episodes = 1, rollout_horizon = 20 }},
]

[fits.twin]
train = "train"
test = "test"
features = ["F", "FA"]
lambdas = [1e-2, 1.0]
folds = 2

[fits.plain]
train = "train"
test = "plain"
features = ["F"]
lambdas = [1e-2, 1.0]
folds = 2
"""


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _records(path: Path) -> list[StateRecord]:
    return [StateRecord.model_validate_json(x) for x in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return experiment_output(tmp_path_factory, "twin", CONFIG)


def test_the_option_parses_in_a_single_part_and_in_parts(tmp_path: Path) -> None:
    cfg = parse_config(CONFIG)
    assert cfg.datasets["test"].parts[0].twin
    assert not cfg.datasets["train"].parts[0].twin
    assert [p.twin for p in cfg.datasets["mixed"].parts] == [True, False]
    # a part without twins dumps as before the option existed (its spec hash is unchanged)
    part = DatasetPart(rollouts=10, states=5)
    assert "twin" not in part.model_dump(mode="json")
    assert DatasetPart(rollouts=10, states=5, twin=True).model_dump()["twin"] is True
    # the shipped features config twins exactly its two test sets
    shipped = load_config(ROOT / "experiments" / "thesis-features.toml")
    twinned = {n for n, ds in shipped.datasets.items() if any(p.twin for p in ds.parts)}
    assert twinned == {"test", "test-100"}


def test_twin_reaches_collect(out: Path) -> None:
    datasets = out / "datasets"
    test = _records(datasets / "test.jsonl")
    # every decision state has twins, no final state (it has no actions)
    assert any(r.done for r in test) and all(r.has_twins == (not r.done) for r in test)
    assert not any(r.has_twins for r in _records(datasets / "train.jsonl"))
    assert not any(r.has_twins for r in _records(datasets / "plain.jsonl"))
    # in `parts`, per part: the first part's episode (0) has twins, the second's (1) none
    mixed = _records(datasets / "mixed.jsonl")
    assert {r.episode for r in mixed} == {0, 1}
    assert all(r.has_twins == (r.episode == 0 and not r.done) for r in mixed)


def test_chi_floor_is_written(out: Path) -> None:
    fits = {(r["fit"], r["features"]): r for r in _csv(out / "fits.csv")}
    assert set(fits) == {("twin", "F"), ("twin", "FA"), ("plain", "F")}
    assert fits[("plain", "F")]["chi_floor"] == ""
    train, test = (
        read_dataset(out / "datasets" / "train.jsonl"),
        read_dataset(out / "datasets" / "test.jsonl"),
    )
    for kind in ("F", "FA"):
        floor = float(fits[("twin", kind)]["chi_floor"])
        expect = fit_model(train, FeatureKind(kind), test=test, lambdas=(1e-2, 1.0), folds=2)
        assert expect.noise_floor is not None
        assert floor == pytest.approx(expect.noise_floor.chi)
    chi = _csv(out / "chi.csv")
    assert chi and "chi_floor" in chi[0]
    for r in chi:
        assert r["chi_floor"] == fits[(r["fit"], r["features"])]["chi_floor"]
    assert "chi_floor" in (out / "summary.md").read_text()


def test_library_collects_twins_as_relplan_collect_does(tmp_path: Path) -> None:
    toolbox = domain_task(DOMAINS / "toolbox.rules")
    kw = dict(
        rollouts=12,
        explore=0.0,
        rollout_dead_ends=True,
        rollout_horizon=None,
        backup="max",
        first_action="random",
        episode=1,
        seed=5,
    )
    twin = library.collect_episode(toolbox, twin=True, **kw)  # type: ignore[arg-type]
    plain = library.collect_episode(toolbox, **kw)  # type: ignore[arg-type]
    strip = [
        r
        | {
            "actions": [
                {k: v for k, v in a.items() if k not in ("twin", "twin_successes")}
                for a in r["actions"]
            ]
        }
        for r in twin.records
    ]
    assert strip == plain.records and strip != twin.records
    path = tmp_path / "c.jsonl"
    with DatasetWriter(path) as w:
        collect(toolbox, w, rollouts=12, episodes=1, seed=5, first_episode=1, twin=True)
    assert read_dataset(path).records == [StateRecord.model_validate(r) for r in twin.records]


def test_chi_figures_draw_the_noise_floor_of_twinned_test_sets(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from relplan.experiments import figures

    drawn: list[list[tuple[str, float]]] = []

    def keep(fig, out_dir, name):  # noqa: ANN001, ANN202 - stands in for figures._save
        ax = fig.axes[0]
        drawn.append([(ln.get_label(), float(ln.get_ydata()[0])) for ln in ax.get_lines()])
        figures.plt.close(fig)
        return []

    monkeypatch.setattr(figures, "_save", keep)
    cfg = parse_config(CONFIG + '\n[[figures]]\nname = "c"\nkind = "chi"\nwhich = ["test"]\n')
    chi = [{"lambda": lam, "chi_train": 0.1, "chi_test": 0.2} for lam in (1e-2, 1.0)]
    fits = {
        "twin/F": {"chi": chi, "chi_floor": 0.01},
        "twin/FA": {"chi": chi, "chi_floor": 0.3},
        "plain/F": {"chi": chi, "chi_floor": None},  # no twins: no floor
    }
    figures.chi_figure(cfg, cfg.figures[0], fits, tmp_path)
    floors = {label: y for label, y in drawn[0] if label.startswith("noise floor")}
    assert floors == {
        "noise floor of the V test targets (twin)": 0.01,
        "noise floor of the Q test targets (twin)": 0.3,
    }
