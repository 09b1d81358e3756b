"""The `drop_unreached` fit option: it parses, keeps old spec hashes, reaches fit_model, and
fits.csv / fits.jsonl say how many training rows it left out."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from testsupport import ROOT, TOOLBOX, experiment_output

from relplan.experiments import load_config
from relplan.experiments.config import ConfigError, FitSpec, parse_config
from relplan.learn.dataset import read_dataset
from relplan.learn.features import FeatureKind
from relplan.learn.model import load_model
from relplan.learn.train import fit_model

LAMBDAS = (1e-2, 1.0)

# Few rollouts with a short horizon: many states and actions have no rollout that reached
# the goal, so there is something to drop, and some that did, so something is left.
CONFIG = f"""
name = "drop"
domain = "{TOOLBOX}"
seed = 4

[datasets.train]
rollouts = 20
states = 30
rollout_horizon = 25

[datasets.test]
rollouts = 20
states = 12
rollout_horizon = 25

[fits.all]
train = "train"
test = "test"
features = ["F", "FA"]
lambdas = [1e-2, 1.0]
folds = 2

[fits.reached]
train = "train"
test = "test"
features = ["F", "FA"]
lambdas = [1e-2, 1.0]
folds = 2
choose = "best-test"
drop_unreached = true
"""


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return experiment_output(tmp_path_factory, "drop", CONFIG)


def test_the_option_parses_and_is_left_out_of_the_dump_when_false() -> None:
    cfg = parse_config(CONFIG)
    assert cfg.fits["reached"].drop_unreached
    assert not cfg.fits["all"].drop_unreached
    # a fit without the option dumps as before it existed: its spec hash, the stored fit
    # and the planning runs that use its model stay valid
    plain = FitSpec(train="a", features=("F",))
    assert "drop_unreached" not in plain.model_dump(mode="json")
    assert "drop_unreached" not in json.dumps(cfg.model_dump(mode="json")["fits"]["all"])
    assert FitSpec(train="a", features=("F",), drop_unreached=True).model_dump()["drop_unreached"]
    bad = CONFIG.replace("drop_unreached = true", 'drop_unreached = "sometimes"')
    with pytest.raises(ConfigError, match=r"fits\.reached\.drop_unreached"):
        parse_config(bad)


def test_the_shipped_planning_configs_add_a_reached_fit_beside_the_old_one() -> None:
    for name in ("thesis-planning.toml", "thesis-planning-deadend-rollouts.toml"):
        cfg = load_config(ROOT / "experiments" / name)
        old, new = cfg.fits["dead-end"], cfg.fits["dead-end-reached"]
        assert not old.drop_unreached and new.drop_unreached
        assert new.model_copy(update={"drop_unreached": False}) == old
        models = {p.model for p in cfg.planners.values() if p.model}
        assert {"dead-end-reached/F", "dead-end-reached/FA"} <= models


def test_drop_unreached_reaches_fit_model(out: Path) -> None:
    train = read_dataset(out / "datasets" / "train.jsonl")
    test = read_dataset(out / "datasets" / "test.jsonl")
    fits = {(r["fit"], r["features"]): r for r in _csv(out / "fits.csv")}
    rows = {
        json.loads(x)["key"]: json.loads(x) for x in (out / "fits.jsonl").read_text().splitlines()
    }
    for kind in ("F", "FA"):
        whole = fit_model(train, FeatureKind(kind), test=test, lambdas=LAMBDAS, folds=2)
        reached = fit_model(
            train, FeatureKind(kind), test=test, lambdas=LAMBDAS, folds=2, drop_unreached=True
        )
        dropped = reached.train.dropped
        assert 0 < dropped < whole.train.X.shape[0]  # the data make the option matter
        all_row, reached_row = fits[("all", kind)], fits[("reached", kind)]
        assert int(all_row["dropped"]) == 0
        assert int(all_row["n_rows"]) == whole.train.X.shape[0]
        assert int(reached_row["dropped"]) == dropped
        assert int(reached_row["n_rows"]) == whole.train.X.shape[0] - dropped
        assert rows[f"fit:reached/{kind}"]["dropped"] == dropped
        assert rows[f"fit:all/{kind}"]["dropped"] == 0
        # the χ table is the drop_unreached fit's, test rows left out alike
        chi = [r for r in _csv(out / "chi.csv") if r["fit"] == "reached" and r["features"] == kind]
        for r, expect in zip(chi, reached.fit.rows, strict=True):
            assert float(r["chi_train"]) == pytest.approx(expect.chi_train)
            assert float(r["chi_test"]) == pytest.approx(expect.chi_test)
        # the model file says so too
        info = load_model(out / "models" / f"reached-{kind}").meta.training
        assert info.drop_unreached and info.dropped == dropped
        assert not load_model(out / "models" / f"all-{kind}").meta.training.drop_unreached
    assert "dropped" in (out / "summary.md").read_text()


def test_fits_stored_before_the_option_count_no_dropped_rows(out: Path) -> None:
    from relplan.experiments.outputs import fit_rows
    from relplan.experiments.runner import ExperimentResult

    row = json.loads((out / "fits.jsonl").read_text().splitlines()[0])
    row.pop("dropped")  # as a fits.jsonl line written before the option existed
    result = ExperimentResult(out, fits={"all/F": row})
    assert fit_rows(result)[0]["dropped"] == 0
