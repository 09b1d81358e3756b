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
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from relplan.cachedir import cache_root
from relplan.ground.task import GroundTask
from relplan.learn.collect import CollectStats, collect
from relplan.learn.dataset import SCHEMA_VERSION, Dataset, DatasetWriter, read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.lifted import DEFAULT_ITERATIONS
from relplan.learn.model import FORMAT_VERSION, RidgeModel, load_model, save_model
from relplan.learn.train import TrainResult, fit_model
from relplan.plan.heuristic import Heuristic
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
    # Collection stops (keeping every record so far) once this many seconds have passed,
    # so that `relplan run BIG --heuristic ridge-F` does not build for ten minutes: on the
    # suite's big delivery the uncapped recipe took 670 s. Toolbox's collection takes a few
    # seconds and is unchanged.
    time_limit: float = 90.0
    # When none of `probe_rollouts` random episodes from the start state reaches the goal
    # (mc's rollouts are random episodes: its estimates would all be failures), the data are
    # guided episodes instead: mc whose rollouts are truncated after `guided_depth`
    # decisions and valued by the domain-independent `guide` heuristic, which reach the goal
    # where random rollouts never do. Their targets are estimates through the guide's
    # values, not returns of whole rollouts, so they are all fitted (no unreached rows).
    probe_rollouts: int = 200
    guide: str = "hff"
    guided_rollouts: int = 50
    guided_depth: int = 10
    guided_episodes: int = 20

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


def cache_dir(task: GroundTask) -> Path:
    return cache_root() / task.domain_hash[:16]


def cached_paths(
    task: GroundTask, kind: FeatureKind, recipe: Recipe = DEFAULT_RECIPE
) -> tuple[Path, Path]:
    """(dataset file, model base path) in the cache for this task, kind and recipe."""
    d = cache_dir(task)
    key = recipe.key()
    return d / f"data-{key}.jsonl", d / f"model-{kind.value}-{key}"


class _TimeUp(Exception):
    """The recipe's time limit has passed (raised between decision steps)."""


def collect_default_data(
    task: GroundTask | list[GroundTask],
    path: Path,
    recipe: Recipe = DEFAULT_RECIPE,
    instances: list[str] | None = None,
    *,
    time_limit: float | None = None,
    guided: bool = False,
) -> CollectStats:
    """Collect the recipe's dataset into ``path`` (atomically): its exploring, then its
    greedy episodes on each task, until the time limit; returns the statistics. With
    ``guided``, the episodes are the recipe's guided ones instead (mc with truncated
    rollouts valued by the domain-independent ``recipe.guide`` heuristic)."""
    tasks = task if isinstance(task, list) else [task]
    writer = DatasetWriter(path)
    stats = CollectStats()
    limit = recipe.time_limit if time_limit is None else time_limit
    # The clock starts once the first decision is made: that one compiles numba's code on a
    # new installation (a minute or more under load), which is not collecting, and a limit
    # spent compiling left 0-1 states to fit on (measured on delivery, load 10-14).
    deadline: float | None = None

    def on_step(_: CollectStats) -> None:
        nonlocal deadline
        if deadline is None:
            deadline = time.perf_counter() + limit
        elif time.perf_counter() > deadline:
            raise _TimeUp

    first = 0
    try:
        for i, t in enumerate(tasks):
            name = None if instances is None else instances[i]
            plan: list[tuple[int, float]] = [
                (recipe.explore_episodes, recipe.explore),
                (recipe.greedy_episodes, 0.0),
            ]
            options, heuristic = None, None
            if guided:
                plan = [(recipe.guided_episodes, 0.0)]
                options = MCOptions(rollouts=recipe.guided_rollouts, depth=recipe.guided_depth)
                heuristic = _guide(t, recipe.guide)
            for episodes, explore in plan:
                collect(
                    t,
                    writer,
                    rollouts=recipe.rollouts,
                    episodes=episodes,
                    explore=explore,
                    seed=recipe.seed,
                    first_episode=first,
                    options=options,
                    on_step=on_step,
                    stats=stats,
                    instance=name,
                    heuristic=heuristic,
                )
                first += episodes
    except _TimeUp:
        stats.timed_out = True
    except BaseException:
        writer.discard()  # a half-collected default set must not be cached as complete
        raise
    writer.close()
    return stats


def _guide(task: GroundTask, name: str) -> Heuristic:
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    return make_heuristic(name, HeuristicRequest(task=task, quiet=True))


def collect_recipe_data(
    task: GroundTask, path: Path, recipe: Recipe = DEFAULT_RECIPE
) -> tuple[CollectStats, bool]:
    """The default data: the thesis's recipe when random rollouts reach the goal from the
    start state (:func:`random_reach`; they are what its mc planner's estimates are made
    of), else the guided recipe (a big domain, where they never do). Both stop at
    ``recipe.time_limit``. Returns the statistics and whether the data are guided."""
    if random_reach(task, recipe.probe_rollouts, recipe.seed) > 0:
        return collect_default_data(task, path, recipe), False
    return collect_default_data(task, path, recipe, guided=True), True


def random_reach(task: GroundTask, rollouts: int, seed: int = 0) -> int:
    """How many of ``rollouts`` uniformly random episodes from the start state reach the
    goal (one batch in the fast engine; about a second on the suite's big delivery)."""
    from relplan.plan.protocol import make_simulator_for, uniform_choice

    sim = make_simulator_for(task, "fast")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC0FFEE]))
    bs = sim.reset(rollouts, rng)
    for _ in range(task.options.horizon + 1):
        if bs.done.all():
            break
        sim.step(bs, uniform_choice(sim.applicable(bs), rng), rng)
    return int(bs.success.sum())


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
        _guided_marker(data).unlink(missing_ok=True)
        stats, guided = collect_recipe_data(task, data, recipe)
        if guided:
            _guided_marker(data).touch()
        collected = _collected(stats, recipe, guided=guided) + " and "
    try:
        ds = read_dataset(data)
    except LearnError:
        data.unlink(missing_ok=True)  # damaged: collect afresh
        _, guided = collect_recipe_data(task, data, recipe)
        if guided:
            _guided_marker(data).touch()
        ds = read_dataset(data)
    result = _fit(ds, kind, recipe, _guided_marker(data).exists())
    save_model(result.model, base)
    dt = time.perf_counter() - t0
    return result.model, (
        f"no --model or --data given: {collected}fitted a default model "
        f"(λ = {result.model.meta.lam:g}) in {dt:.1f} s; cached in {data.parent}"
    )


def _fit(ds: Dataset, kind: FeatureKind, recipe: Recipe, guided: bool) -> TrainResult:
    """The recipe's fit. Unreached rows are left out of data of whole rollouts; guided
    data (truncated rollouts: few reach the goal within their depth, their values come
    through the guide) and data where no rollout reached the goal anywhere are fitted whole."""
    reached = sum(1 for r in ds.records if r.reached)
    # too few reached states to fit and cross-validate on: keep every row
    drop = recipe.drop_unreached and not guided and reached >= 2 * recipe.folds
    return fit_model(ds, kind, folds=recipe.folds, seed=recipe.seed, drop_unreached=drop)


def _guided_marker(data: Path) -> Path:
    """Beside guided default data: says how they were collected (for the other kinds' fits)."""
    return data.with_suffix(".guided")


def _collected(stats: CollectStats, recipe: Recipe, where: str = "", guided: bool = False) -> str:
    episodes = f"{recipe.greedy_episodes} greedy"
    if recipe.explore_episodes:
        episodes = f"{recipe.explore_episodes} exploring + " + episodes
    if guided:
        text = (
            f"none of {recipe.probe_rollouts} random episodes reached the goal; "
            f"collected {stats.records} states{where} ({stats.episodes} mc episodes, "
            f"{recipe.guided_rollouts} rollouts truncated at depth {recipe.guided_depth} and "
            f"valued by {recipe.guide}; {stats.successes} reached the goal)"
        )
        if stats.timed_out:
            text += f" until the {recipe.time_limit:g} s limit"
        return text
    text = (
        f"collected {stats.records} states{where} ({episodes} mc episodes, "
        f"{recipe.rollouts} rollouts; {stats.successes} of {stats.episodes} reached the goal)"
    )
    if stats.timed_out:
        text += f" until the {recipe.time_limit:g} s limit"
    return text


# -- lifted models: trained on small instances of the domain's family ------------------------

# A family relplan can generate: (module, small sizes). The default lifted model of a task
# whose domain signature is a family's is collected on these instances, not on the task.
FAMILIES: tuple[tuple[str, tuple[tuple[int, ...], ...]], ...] = (
    ("relplan.gen.toolbox_family", ((3, 3), (3, 4), (4, 4))),
    ("relplan.gen.delivery", ((1, 4, 1), (2, 6, 2), (2, 6, 3), (2, 8, 4))),
)

LIFTED_RECIPE = Recipe(rollouts=200, explore_episodes=2, greedy_episodes=4, time_limit=90.0)


def family_instances(task: GroundTask) -> tuple[list[GroundTask], list[str]] | None:
    """Small generated instances of ``task``'s domain and their names, if relplan has a
    generator for it (same signature), else None."""
    import importlib

    from relplan.ground import ground
    from relplan.lang.load import load_text

    if task.signature is None:
        return None
    for module_name, sizes in FAMILIES:
        module = importlib.import_module(module_name)
        tasks, names = [], []
        for size in sizes:
            loaded = load_text(module.whole_text(*size))
            assert loaded.domain is not None
            tasks.append(ground(loaded.domain))
            names.append(f"{module_name.rsplit('.', 1)[-1]}{'x'.join(map(str, size))}")
        sig = tasks[0].signature
        if sig is not None and sig.hash == task.signature.hash:
            return tasks, names
    return None


def default_lifted_model(
    task: GroundTask, kind: FeatureKind, *, recipe: Recipe | None = None
) -> tuple[RidgeModel, str]:
    """The cached default lifted model for ``task``'s domain (built if missing) and a
    one-line report. It is collected on small generated instances of the domain when
    relplan has a generator for it (:data:`FAMILIES`), else on ``task`` itself."""
    recipe = recipe if recipe is not None else LIFTED_RECIPE
    if task.signature is None:
        raise LearnError("the task has no domain signature", "ground it with this relplan")
    key = recipe.key()
    d = cache_root() / f"signature-{task.signature.hash}"
    # the WL iterations name the model (not the data): a changed default refits, and
    # reuses the collected states
    it = f"-h{DEFAULT_ITERATIONS}" if kind is FeatureKind.WL else ""
    data, base = d / f"data-{key}.jsonl", d / f"model-{kind.value}{it}-{key}"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LearnError(
            f"cannot create the cache directory {d}: {exc.strerror}",
            "set RELPLAN_CACHE to a writable directory, or pass --model / --data",
        ) from None
    if base.with_name(base.name + ".json").exists():
        try:
            return load_model(base), f"using the cached default model {base}.json"
        except LearnError:
            pass  # a damaged cache entry is rebuilt below
    t0 = time.perf_counter()
    family = family_instances(task)
    tasks, names = family if family is not None else ([task], [task.problem or task.name])
    collected = ""
    if not data.exists():
        stats = collect_default_data(tasks, data, recipe, instances=names)
        where = f" on {', '.join(names)}" if family is not None else " on this task"
        collected = _collected(stats, recipe, where) + " and "
    ds = read_dataset(data)
    result = _fit(ds, kind, recipe, guided=False)
    save_model(result.model, base)
    dt = time.perf_counter() - t0
    return result.model, (
        f"no --model or --data given: {collected}fitted a default {kind.value} model "
        f"(λ = {result.model.meta.lam:g}) in {dt:.1f} s; cached in {d}"
    )
