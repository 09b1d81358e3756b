"""The experiment configuration: a TOML file validated by pydantic models.

A config names a domain and a seed and declares up to three stages, each optional:

* ``[datasets.NAME]``: training / test data collected by the ``mc`` planner, one or more
  *parts* (e.g. the thesis's dead-end data: 5 exploring episodes + 5 standard ones). A part
  asks either for a number of ``episodes`` or for a number of ``states`` (whole episodes
  are collected until there are enough, then the first ``states`` records are kept).
* ``[fits.NAME]``: ridge regressions of one dataset for one or more feature kinds, with
  χ_train / χ_test per λ (the test set is another dataset) and a chosen λ.
* ``[planners.NAME]`` with ``[planning]``: the planner settings compared, the rollout
  budgets, the number of runs per setting, and whether rollouts see dead ends.

``[[figures]]`` lists the figures to draw; without it every stage gets default figures.
Paths in the file are relative to the file. Every table rejects unknown keys, so a typo is
an error with its location rather than a silently ignored setting.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from relplan.errors import RelplanError

FeatureKind = Literal["F", "FF2", "FA", "FF2A", "FxA"]
Ties = Literal["random", "first"]
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
DEFAULT_LAMBDAS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)


class ConfigError(RelplanError):
    """A config file that cannot be used: ``message`` says what and where, ``hint`` how to fix."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    # Options added after results were first stored: at their default they are left out of
    # the dump, so the spec hashes (and fingerprints) of specs without them are what they
    # were before the option existed, and their stored results stay valid.
    _omit_when_default: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _omit_new_options(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        data: dict[str, Any] = handler(self)
        for key in self._omit_when_default:
            if getattr(self, key) == type(self).model_fields[key].default:
                data.pop(key, None)
        return data


def _check_name(value: str) -> str:
    if not NAME_RE.match(value):
        raise ValueError(
            f"{value!r} is not a valid name: use letters, digits and _ . + = - "
            "(it becomes part of file names)"
        )
    return value


class DatasetPart(_Strict):
    """Episodes of the ``mc`` planner recorded state by state."""

    rollouts: int = Field(ge=1, description="rollouts per real step")
    episodes: int | None = Field(default=None, ge=1)
    states: int | None = Field(default=None, ge=1)
    explore: float = Field(default=0.0, ge=0.0, le=1.0)
    # The collecting planner's rollouts: the thesis's C++ rollouts knew nothing of dead ends.
    rollout_dead_ends: bool = False
    # None: rollouts end at the real episode's horizon; H: H decisions from their own start
    # (the thesis's C++ rollouts: 100)
    rollout_horizon: int | None = Field(default=None, ge=1)
    backup: Literal["max", "mean"] = "max"
    first_action: Literal["random", "round-robin"] = "random"
    # Equal Q estimates: a random one (relplan's default) or the lowest decision index, as
    # the C++ original's planner took (`relplan collect --ties first`).
    ties: Ties = "random"
    # Plan every recorded state a second time with independent random numbers and keep
    # each action's best return there (`relplan collect --twin`): the test sets' noise
    # floor, `chi_floor` in fits.csv / chi.csv. About doubles the part's collection time.
    twin: bool = False
    _omit_when_default: ClassVar[tuple[str, ...]] = ("twin", "ties")

    @model_validator(mode="after")
    def _one_size(self) -> DatasetPart:
        if (self.episodes is None) == (self.states is None):
            raise ValueError("give exactly one of `episodes` or `states`")
        return self


class DatasetSpec(_Strict):
    parts: tuple[DatasetPart, ...] = Field(min_length=1)
    description: str = ""

    @model_validator(mode="before")
    @classmethod
    def _single_part(cls, data: Any) -> Any:
        # `[datasets.x] rollouts = 100, states = 100` is shorthand for one part.
        if isinstance(data, dict) and "parts" not in data:
            desc = data.get("description", "")
            part = {k: v for k, v in data.items() if k != "description"}
            return {"parts": [part], "description": desc}
        return data


LambdaChoice = Literal["cv", "best-test"] | float


class FitSpec(_Strict):
    train: str
    test: str | None = None
    features: tuple[FeatureKind, ...] = Field(min_length=1)
    lambdas: tuple[float, ...] = DEFAULT_LAMBDAS
    # "best-test": the λ with the lowest χ_test, as the thesis chose (needs `test`);
    # "cv": k-fold cross validation on the training data; a number: that λ.
    choose: LambdaChoice = "cv"
    folds: int = Field(default=5, ge=2)
    # Leave out the rows no rollout reached the goal for (`relplan fit --drop-unreached`,
    # `fit_model(..., drop_unreached=True)`), in the training and the test data alike; their
    # target is the return of failed rollouts, not a distance to the goal. Needs data with
    # success counts (every dataset the runner collects has them).
    drop_unreached: bool = False
    _omit_when_default: ClassVar[tuple[str, ...]] = ("drop_unreached",)
    description: str = ""

    @field_validator("features", mode="before")
    @classmethod
    def _listify(cls, v: Any) -> Any:
        return [v] if isinstance(v, str) else v

    @field_validator("lambdas")
    @classmethod
    def _positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not v or any(x <= 0 for x in v):
            raise ValueError("lambdas must be a non-empty list of positive numbers")
        return tuple(sorted(v))

    @model_validator(mode="after")
    def _needs_test(self) -> FitSpec:
        if self.choose == "best-test" and self.test is None:
            raise ValueError('choose = "best-test" needs a `test` dataset')
        if isinstance(self.choose, float) and self.choose <= 0:
            raise ValueError("a fixed λ must be positive")
        return self


class PlannerSpec(_Strict):
    planner: Literal["mc", "uct", "random"] = "mc"
    depth: int | None = Field(default=None, ge=1, description="MC steps before the heuristic")
    heuristic: str = "none"
    # "FIT/FEATURE", e.g. "dead-end/F": the model of that fit (needed by ridge-* heuristics).
    model: str | None = None
    backup: Literal["max", "mean"] = "max"
    first_action: Literal["random", "round-robin"] = "random"
    # mc: equal Q estimates go to a random one, or to the first (`relplan run --ties`)
    ties: Ties = "random"
    thesis_terminal: bool = False
    rollout_horizon: int | None = Field(default=None, ge=1)
    label: str = ""
    color: str | None = None
    _omit_when_default: ClassVar[tuple[str, ...]] = ("ties",)

    @model_validator(mode="after")
    def _model_for_ridge(self) -> PlannerSpec:
        if self.ties != "random" and self.planner != "mc":
            raise ValueError(f'ties = "{self.ties}" is an mc setting (planner is {self.planner})')
        if self.heuristic.startswith("ridge-") and self.model is None:
            raise ValueError(f'heuristic {self.heuristic} needs `model = "FIT/FEATURE"`')
        if self.heuristic != "none" and self.depth is None:
            raise ValueError(f"heuristic {self.heuristic} needs `depth` (MC steps before it)")
        return self


class PlanningSpec(_Strict):
    rollouts: tuple[int, ...] = Field(min_length=1)
    runs: int = Field(ge=1)
    # The thesis (false): rollouts ignore dead ends, real episodes still end at them.
    rollout_dead_ends: tuple[bool, ...] = (False,)

    @field_validator("rollout_dead_ends", mode="before")
    @classmethod
    def _listify(cls, v: Any) -> Any:
        return [v] if isinstance(v, bool) else v

    @field_validator("rollouts")
    @classmethod
    def _pos(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(x < 1 for x in v):
            raise ValueError("rollouts must be positive")
        return v


class FigureSpec(_Strict):
    name: str
    kind: Literal["success", "steps", "chi"]
    title: str = ""
    planners: tuple[str, ...] = ()
    rollout_dead_ends: bool = False
    fits: tuple[str, ...] = ()  # "FIT" (all its features) or "FIT/FEATURE"
    which: tuple[Literal["train", "test"], ...] = ("train", "test")
    yscale: Literal["linear", "log"] = "linear"
    # a horizontal reference line, e.g. the optimum of 13 decisions in a steps figure
    hline: float | None = None
    hline_label: str = ""

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return _check_name(v)


class ExperimentConfig(_Strict):
    name: str
    domain: Path
    seed: int = 0
    description: str = ""
    datasets: dict[str, DatasetSpec] = {}
    fits: dict[str, FitSpec] = {}
    planners: dict[str, PlannerSpec] = {}
    planning: PlanningSpec | None = None
    figures: tuple[FigureSpec, ...] = ()
    source: Path | None = Field(default=None, exclude=True)

    @field_validator("datasets", "fits", "planners")
    @classmethod
    def _names(cls, v: dict[str, Any]) -> dict[str, Any]:
        for k in v:
            _check_name(k)
        return v

    @model_validator(mode="after")
    def _references(self) -> ExperimentConfig:
        for fname, fit in self.fits.items():
            for ref in (fit.train, fit.test):
                if ref is not None and ref not in self.datasets:
                    raise ValueError(
                        f"fits.{fname}: no dataset {ref!r} (datasets: {sorted(self.datasets)})"
                    )
        for pname, p in self.planners.items():
            if p.model is not None:
                fit_name, _, feature = p.model.partition("/")
                fit = self.fits.get(fit_name)
                if fit is None or feature not in fit.features:
                    raise ValueError(
                        f"planners.{pname}: model {p.model!r} is not a fit of this config "
                        f"(models: {sorted(self.model_names())})"
                    )
                if p.heuristic.startswith("ridge-") and p.heuristic != f"ridge-{feature}":
                    raise ValueError(
                        f"planners.{pname}: heuristic {p.heuristic} does not match the "
                        f"model's features {feature}"
                    )
        if self.planners and self.planning is None:
            raise ValueError("planners are given but no [planning] table (rollouts, runs)")
        if self.planning is not None and not self.planners:
            raise ValueError("[planning] is given but no [planners.NAME] table")
        for fig in self.figures:
            for p in fig.planners:
                if p not in self.planners:
                    raise ValueError(f"figure {fig.name}: no planner {p!r}")
            for f in fig.fits:
                fit_name, _, feature = f.partition("/")
                if fit_name not in self.fits or (
                    feature and feature not in self.fits[fit_name].features
                ):
                    raise ValueError(f"figure {fig.name}: no fit {f!r}")
        return self

    def model_names(self) -> list[str]:
        return [f"{n}/{k}" for n, fit in self.fits.items() for k in fit.features]

    def domain_path(self) -> Path:
        base = self.source.parent if self.source is not None else Path.cwd()
        return (base / self.domain).resolve()

    def fingerprint(self) -> str:
        """A hash of everything that decides the numbers (not the figures, not descriptions)."""
        data = self.model_dump(
            mode="json", exclude={"figures", "description", "source", "domain", "name"}
        )
        return stable_hash(data)


def stable_hash(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _format_location(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def load_config(path: Path) -> ExperimentConfig:
    """Read and validate an experiment config; raise :class:`ConfigError` with the location."""
    try:
        text = path.read_text("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file", "check the path of the config") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    return parse_config(text, path)


def parse_config(text: str, path: Path | None = None) -> ExperimentConfig:
    where = str(path) if path is not None else "<config>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}", "fix the TOML syntax") from None
    try:
        config = ExperimentConfig.model_validate(data | {"source": path})
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            loc = _format_location(tuple(x for x in e["loc"] if x not in ("function-after",)))
            lines.append(f"{where}: {loc}: {e['msg']}")
        raise ConfigError(
            "\n".join(lines), "see docs/results.md (experiment configs) for the schema"
        ) from None
    if not config.domain_path().is_file():
        raise ConfigError(
            f"{where}: domain: no such file {config.domain_path()}",
            "the domain path is relative to the config file",
        )
    return config
