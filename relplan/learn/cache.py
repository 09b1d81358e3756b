"""The user cache for out-of-the-box ridge heuristics.

``relplan run FILE --heuristic ridge-F`` with neither ``--model`` nor ``--data`` needs
training data and a model. They are built once per domain and recipe with the thesis's
recipe (section 4.7: states visited by a near-optimal mc planner, about 500 of them), scaled
to take seconds: exploring mc episodes at 500 rollouts per step (random action with
probability ``explore``, stopping at the first dead end: the thesis's "new training data"
of section 6.1), then greedy ones, then a fit with λ by 5-fold cross validation that
leaves out the states none of whose rollouts reached the goal (see :class:`Recipe`). Both
are kept in the cache directory::

    $RELPLAN_CACHE  or  $XDG_CACHE_HOME/relplan  or  ~/.cache/relplan
        <domain hash>/data-<key>.jsonl
        <domain hash>/model-<kind>-<key>.npz / .json

``<key>`` hashes the recipe (and the dataset schema), so changing the recipe or relplan's
data format never reuses stale files. The training seed is fixed (it is part of the
recipe), so every run of a domain shares one cached model whatever its own ``--seed``.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from relplan.ground.task import GroundTask
from relplan.learn.collect import collect
from relplan.learn.dataset import SCHEMA_VERSION, DatasetWriter, read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.model import FORMAT_VERSION, RidgeModel, load_model, save_model
from relplan.learn.train import fit_model
from relplan.plan.mc import MCOptions


@dataclass(frozen=True)
class Recipe:
    """How the default training set is collected and fitted."""

    rollouts: int = 500
    # The thesis's dead-end exploration (ch. 6.1: random actions, episodes that stop at a
    # dead end) followed by greedy episodes. The exploring episodes put states off the
    # near-optimal path into the data -- where truncated rollouts ask the heuristic -- and
    # a few doomed ones (two arms fetching screws) whose every rollout fails. Those targets
    # (≈ -100 against ≈ +85 elsewhere) are left out of the fit (`drop_unreached`): the
    # linear F model cannot express "doomed", and with them in, they dominate its
    # least-squares fit (χ_cv 0.1 -> 0.9, and planning fails) -- see docs/heuristics.md.
    # The rollouts themselves stop at dead ends and pay the dead-end cost.
    explore_episodes: int = 10
    explore: float = 0.5
    greedy_episodes: int = 25
    drop_unreached: bool = True
    folds: int = 5
    seed: int = 0

    def key(self) -> str:
        text = json.dumps(
            {
                "recipe": asdict(self),
                # the planner's defaults shape the data too: a change to them is a new key
                "planner": asdict(MCOptions(rollouts=self.rollouts)),
                "schema": SCHEMA_VERSION,
                "model": FORMAT_VERSION,
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]


DEFAULT_RECIPE = Recipe()


def cache_root() -> Path:
    env = os.environ.get("RELPLAN_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return Path(xdg).expanduser() / "relplan"
    return Path.home() / ".cache" / "relplan"


def cache_dir(task: GroundTask) -> Path:
    return cache_root() / task.domain_hash[:16]


def cached_paths(
    task: GroundTask, kind: FeatureKind, recipe: Recipe = DEFAULT_RECIPE
) -> tuple[Path, Path]:
    """(dataset file, model base path) in the cache for this task, kind and recipe."""
    d = cache_dir(task)
    key = recipe.key()
    return d / f"data-{key}.jsonl", d / f"model-{kind.value}-{key}"


def collect_default_data(task: GroundTask, path: Path, recipe: Recipe = DEFAULT_RECIPE) -> int:
    """Collect the recipe's dataset into ``path`` (atomically); returns the record count."""
    writer = DatasetWriter(path)
    try:
        stats = collect(
            task,
            writer,
            rollouts=recipe.rollouts,
            episodes=recipe.explore_episodes,
            explore=recipe.explore,
            seed=recipe.seed,
        )
        stats2 = collect(
            task,
            writer,
            rollouts=recipe.rollouts,
            episodes=recipe.greedy_episodes,
            explore=0.0,
            seed=recipe.seed,
            first_episode=recipe.explore_episodes,
        )
    except BaseException:
        writer.discard()  # a half-collected default set must not be cached as complete
        raise
    writer.close()
    return stats.records + stats2.records


def default_model(
    task: GroundTask,
    kind: FeatureKind,
    *,
    recipe: Recipe | None = None,
) -> tuple[RidgeModel, str]:
    """The cached default model for ``task`` (built if missing) and a one-line report."""
    recipe = recipe if recipe is not None else DEFAULT_RECIPE
    data, base = cached_paths(task, kind, recipe)
    try:
        data.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LearnError(
            f"cannot create the cache directory {data.parent}: {exc.strerror}",
            "set RELPLAN_CACHE to a writable directory, or pass --model / --data",
        ) from None
    if base.with_name(base.name + ".json").exists():
        try:
            model = load_model(base)
            if model.meta.domain_hash == task.domain_hash:
                return model, f"using the cached default model {base}.json"
        except LearnError:
            pass  # a damaged cache entry is rebuilt below
    t0 = time.perf_counter()
    collected = ""
    if not data.exists():
        n = collect_default_data(task, data, recipe)
        episodes = f"{recipe.greedy_episodes} greedy"
        if recipe.explore_episodes:
            episodes = f"{recipe.explore_episodes} exploring + " + episodes
        collected = (
            f"collected {n} states ({episodes} mc episodes, {recipe.rollouts} rollouts) and "
        )
    try:
        ds = read_dataset(data)
    except LearnError:
        data.unlink(missing_ok=True)  # damaged: collect afresh
        n = collect_default_data(task, data, recipe)
        ds = read_dataset(data)
    result = fit_model(
        ds, kind, folds=recipe.folds, seed=recipe.seed, drop_unreached=recipe.drop_unreached
    )
    save_model(result.model, base)
    dt = time.perf_counter() - t0
    return result.model, (
        f"no --model or --data given: {collected}fitted a default model "
        f"(λ = {result.model.meta.lam:g}) in {dt:.1f} s; cached in {data.parent}"
    )
