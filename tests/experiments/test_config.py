"""The experiment config schema: the shipped configs load, bad ones say what and where."""

from __future__ import annotations

from pathlib import Path

import pytest

from relplan.experiments.config import ConfigError, load_config, parse_config
from relplan.experiments.tasks import derive_seed

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = str(ROOT / "domains" / "toolbox.rules")


def _cfg(body: str) -> str:
    return f'name = "t"\ndomain = "{DOMAIN}"\nseed = 1\n' + body


@pytest.mark.parametrize(
    "path", sorted((ROOT / "experiments").glob("*.toml")), ids=lambda p: p.name
)
def test_shipped_configs_load(path: Path) -> None:
    cfg = load_config(path)
    assert cfg.domain_path().is_file()
    assert cfg.datasets or cfg.planners


def test_thesis_planning_has_the_thesis_settings() -> None:
    cfg = load_config(ROOT / "experiments" / "thesis-planning.toml")
    assert cfg.planning is not None
    assert cfg.planning.rollouts == (10, 50, 100)
    assert cfg.planning.runs == 100
    assert cfg.planning.rollout_dead_ends == (False,)  # the thesis's C++ rollouts
    depths = sorted({p.depth for p in cfg.planners.values() if p.depth is not None})
    assert depths == [5, 10]
    variant = load_config(ROOT / "experiments" / "thesis-planning-deadend-rollouts.toml")
    assert variant.planning is not None and variant.planning.rollout_dead_ends == (True,)
    # same data and planners, only the rollouts' knowledge of dead ends differs
    assert variant.datasets == cfg.datasets
    assert variant.planners == cfg.planners


def test_dataset_shorthand_is_one_part() -> None:
    cfg = parse_config(_cfg("[datasets.a]\nrollouts = 10\nstates = 5\n"))
    assert len(cfg.datasets["a"].parts) == 1
    assert cfg.datasets["a"].parts[0].states == 5


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("[datasets.a]\nrollouts = 10\n", "exactly one of `episodes` or `states`"),
        ("[datasets.a]\nrollouts = 10\nstates = 5\nepisodes = 2\n", "exactly one of"),
        ("[datasets.a]\nrollouts = 0\nstates = 5\n", "datasets.a.parts[0].rollouts"),
        ("[datasets.a]\nrollouts = 10\nstates = 5\nexplore = 2\n", "explore"),
        ("[datasets.a]\nrollout = 10\nstates = 5\n", "rollout"),  # a typo is an error
        ('[fits.f]\ntrain = "nope"\nfeatures = "F"\n', "no dataset 'nope'"),
        (
            '[datasets.a]\nrollouts = 10\nstates = 5\n[fits.f]\ntrain = "a"\nfeatures = "F"\n'
            'choose = "best-test"\n',
            "needs a `test` dataset",
        ),
        (
            '[datasets.a]\nrollouts = 10\nstates = 5\n[fits.f]\ntrain = "a"\nfeatures = "FX"\n',
            "features",
        ),
        ("[planning]\nrollouts = [10]\nruns = 2\n", "no [planners.NAME]"),
        (
            '[planners.p]\nheuristic = "ridge-F"\ndepth = 2\n'
            "[planning]\nrollouts = [10]\nruns = 2\n",
            "needs `model",
        ),
        (
            '[planners.p]\nheuristic = "ridge-F"\nmodel = "x/F"\ndepth = 2\n'
            "[planning]\nrollouts = [10]\nruns = 2\n",
            "not a fit of this config",
        ),
        ("[planners.p]\n[planning]\nrollouts = [10]\nruns = 0\n", "planning.runs"),
        (
            "[planners.p]\n[planning]\nrollouts = [10]\nruns = 1\n"
            '[[figures]]\nname = "x"\nkind = "success"\nplanners = ["q"]\n',
            "no planner 'q'",
        ),
        ('[datasets."a b"]\nrollouts = 10\nstates = 5\n', "not a valid name"),
    ],
)
def test_bad_configs_say_what_and_where(body: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(_cfg(body))
    assert needle in info.value.message


def test_bad_toml_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        parse_config("name = \n")
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "x.toml"
    bad.write_text('name = "x"\ndomain = "nowhere.rules"\n')
    with pytest.raises(ConfigError, match="domain: no such file"):
        load_config(bad)


def test_fingerprint_ignores_presentation_only() -> None:
    a = parse_config(_cfg('description = "one"\n[datasets.a]\nrollouts = 10\nstates = 5\n'))
    b = parse_config(_cfg('description = "two"\n[datasets.a]\nrollouts = 10\nstates = 5\n'))
    c = parse_config(_cfg("[datasets.a]\nrollouts = 11\nstates = 5\n"))
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()


def test_seeds_come_from_identity_not_order() -> None:
    s = derive_seed(7, "run:mc|N=10|rde=0|3")
    assert s == derive_seed(7, "run:mc|N=10|rde=0|3")
    assert s != derive_seed(8, "run:mc|N=10|rde=0|3")
    assert s != derive_seed(7, "run:mc|N=10|rde=0|4")
    assert 0 <= s < 2**63
