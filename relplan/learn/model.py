"""Model files: ``MODEL.npz`` (the coefficient array) plus ``MODEL.json`` (everything else).

The JSON half says what the coefficients mean: the feature kind, the fact list and action
list that define the columns, λ, the intercept, the domain (name and content hash) it was
trained on, the relplan version, and a summary of the training data and fit. It also holds
the SHA-256 of the coefficient bytes, so a model whose two halves do not belong together,
or whose ``.npz`` was edited, is refused with a clear message.

Arrays are saved with ``numpy.savez`` and loaded with ``allow_pickle=False``: nothing is
ever unpickled. Both files are written atomically (temp file in the same directory, then
``os.replace``); the JSON is written last.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    model_serializer,
)

from relplan.atomic import atomic_file, atomic_write_text
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind, FeatureSpace
from relplan.learn.lifted import LiftedSpace

FORMAT = "relplan-ridge-model"
FORMAT_VERSION = 1


class TrainingInfo(BaseModel):
    model_config = ConfigDict(extra="forbid")

    dataset: str | None = None
    records: int = 0
    rows: int = 0
    sigma2: float | None = None
    chi_train: float | None = None
    chi_cv: float | None = None
    chi_test: float | None = None
    test_dataset: str | None = None
    solver: str = ""
    chose_lambda_by: str = "cv"
    folds: int | None = None
    seed: int | None = None
    drop_unreached: bool = False  # rows no rollout reached the goal for were left out
    dropped: int = 0  # how many training rows that left out


class SignatureInfo(BaseModel):
    """The domain a lifted model was trained on: the signature's hash
    (:mod:`relplan.ground.signature`) and the predicates, activities and rules the training
    states use (what a refused task's domain is compared with, to say what differs)."""

    model_config = ConfigDict(extra="forbid")

    hash: str = Field(min_length=1)
    predicates: list[str] = Field(default_factory=list)
    rules: list[str] = Field(default_factory=list)
    instances: list[str] = Field(default_factory=list)  # the training instances (problems)


class ModelMeta(BaseModel):
    """The JSON half of a model file."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    format: str = FORMAT
    format_version: int = FORMAT_VERSION
    relplan_version: str
    kind: FeatureKind
    target: str  # "V" (F, FF2) or "Q" (FA, FF2A)
    lam: float = Field(alias="lambda", ge=0)
    intercept: float
    n_features: int = Field(ge=0)
    facts: list[str]
    actions: list[str]
    domain: str
    problem: str | None = None
    domain_hash: str
    coef_sha256: str
    training: TrainingInfo = Field(default_factory=TrainingInfo)
    # lifted kinds (WL, PC): the columns are these colours (16 hex digits each, sorted),
    # after this many WL iterations; ``facts`` and ``actions`` are empty
    iterations: int | None = Field(default=None, ge=0)
    colours: list[str] | None = None
    signature: SignatureInfo | None = None
    # WL: how its iterations hash a node's messages ("set" or "multiset"); absent in the
    # files of a relplan that had only the multiset hash, and in multiset models' (the
    # default: their bytes are unchanged)
    wl_hash: Literal["multiset", "set"] | None = None

    @model_serializer(mode="wrap")
    def _omit_unlifted(self, handler: SerializerFunctionWrapHandler) -> dict[str, object]:
        # the fields of lifted models are left out of the others' files (unchanged bytes)
        data: dict[str, object] = handler(self)
        for key in ("iterations", "colours", "signature", "wl_hash"):
            if data.get(key) is None:
                data.pop(key, None)
        return data


class RidgeModel:
    """A fitted ridge heuristic's parameters, bound to its feature space."""

    def __init__(self, meta: ModelMeta, coef: np.ndarray):
        self.meta = meta
        self.coef = coef
        self.space: FeatureSpace | LiftedSpace = space_of(meta)

    @property
    def kind(self) -> FeatureKind:
        return self.meta.kind

    @property
    def intercept(self) -> float:
        return self.meta.intercept

    @classmethod
    def create(
        cls,
        space: FeatureSpace | LiftedSpace,
        coef: np.ndarray,
        intercept: float,
        lam: float,
        *,
        domain: str,
        domain_hash: str,
        problem: str | None = None,
        training: TrainingInfo | None = None,
        signature: SignatureInfo | None = None,
    ) -> RidgeModel:
        from relplan import __version__

        coef = np.ascontiguousarray(coef, dtype=np.float64)
        if coef.shape != (space.n_features,):
            raise ValueError(
                f"coef has shape {coef.shape}, the feature space has {space.n_features} columns"
            )
        kind = FeatureKind(space.kind)
        lifted = isinstance(space, LiftedSpace)
        meta = ModelMeta(
            relplan_version=__version__,
            kind=kind,
            target=kind.target,
            lam=float(lam),
            intercept=float(intercept),
            n_features=space.n_features,
            facts=[] if lifted else list(space.facts),
            actions=[] if lifted else list(space.actions),
            domain=domain,
            problem=problem,
            domain_hash=domain_hash,
            coef_sha256=_digest(coef),
            training=training or TrainingInfo(),
            iterations=space.iterations if lifted else None,
            colours=[f"{int(c):016x}" for c in space.vocabulary] if lifted else None,
            signature=signature,
            wl_hash="set" if lifted and kind is FeatureKind.WL and space.hash == "set" else None,
        )
        return cls(meta, coef)

    @property
    def lifted(self) -> bool:
        return self.meta.kind.lifted

    def predict_records(self, records) -> np.ndarray:  # noqa: ANN001 - Sequence[StateRecord]
        """Predictions for a dataset's design rows (V per state or Q per state-action pair)."""
        d = self.space.design(records)
        return np.asarray(d.X @ self.coef).ravel() + self.intercept


def space_of(meta: ModelMeta) -> FeatureSpace | LiftedSpace:
    """The feature space a model's metadata defines (checked by :func:`load_model`)."""
    if meta.kind.lifted:
        colours = np.array([int(c, 16) for c in meta.colours or ()], dtype=np.uint64)
        return LiftedSpace(
            meta.kind.value, int(meta.iterations or 0), colours, meta.wl_hash or "multiset"
        )
    return FeatureSpace(meta.kind, tuple(meta.facts), tuple(meta.actions))


def _digest(coef: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(coef, dtype="<f8").tobytes()).hexdigest()


def model_paths(path: Path | str) -> tuple[Path, Path]:
    """(``X.npz``, ``X.json``) for ``X``, ``X.npz`` or ``X.json``."""
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def save_model(model: RidgeModel, path: Path | str) -> tuple[Path, Path]:
    npz, js = model_paths(path)
    if not npz.parent.is_dir():
        raise LearnError(f"{npz.parent}: no such directory", "create it first")
    with atomic_file(npz, "wb") as fh:
        np.savez(fh, coef=model.coef)
    text = model.meta.model_dump_json(by_alias=True, indent=2) + "\n"
    atomic_write_text(js, text)
    return npz, js


def load_model(path: Path | str) -> RidgeModel:
    """Load and cross-check both halves; any problem is a LearnError naming the file."""
    npz, js = model_paths(path)
    for p in (js, npz):
        if not p.exists():
            raise LearnError(
                f"{p}: no such file",
                "a model is a pair MODEL.npz + MODEL.json written by `relplan fit`",
            )
    try:
        raw = json.loads(js.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LearnError(
            f"{js}: not valid JSON ({exc})", "the file was cut off or edited; fit the model again"
        ) from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise LearnError(f'{js}: not a relplan model file (no "format": "{FORMAT}")')
    if raw.get("format_version") != FORMAT_VERSION:
        raise LearnError(
            f"{js}: model format version {raw.get('format_version')!r} is not supported "
            f"(this relplan reads {FORMAT_VERSION})",
            "fit the model again with this relplan",
        )
    try:
        meta = ModelMeta.model_validate(raw)
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(str(x) for x in e.get("loc", ()))
        raise LearnError(
            f"{js}: invalid model metadata: {where}: {e.get('msg')}", "fit the model again"
        ) from None
    try:
        with np.load(npz, allow_pickle=False) as data:
            if "coef" not in data.files:
                raise LearnError(f"{npz}: has no 'coef' array", "fit the model again")
            coef = np.asarray(data["coef"])
    except LearnError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise LearnError(
            f"{npz}: cannot read the coefficient array ({exc})",
            "the file was cut off or edited; fit the model again",
        ) from None
    if coef.dtype != np.float64 or coef.ndim != 1:
        raise LearnError(
            f"{npz}: 'coef' must be a 1-d float64 array, found {coef.dtype} {coef.shape}"
        )
    if meta.target != meta.kind.target:
        raise LearnError(
            f"{js}: target {meta.target!r} does not fit features {meta.kind.value} "
            f"(they estimate {meta.kind.target})",
            "the file was edited; fit the model again",
        )
    for what, names in (("fact", meta.facts), ("action", meta.actions)):
        if len(set(names)) != len(names):
            raise LearnError(
                f"{js}: the {what} list names a {what} twice, so its columns are ambiguous",
                "the file was edited; fit the model again",
            )
    if meta.kind.lifted:
        _check_lifted(meta, js)
    elif meta.colours is not None or meta.iterations is not None or meta.wl_hash is not None:
        raise LearnError(
            f"{js}: a {meta.kind.value} model has no colours or iterations (those are WL's)",
            "the file was edited; fit the model again",
        )
    space = space_of(meta)
    if meta.kind.lifted and (meta.n_features != space.n_features or len(coef) != space.n_features):
        raise LearnError(
            f"{js}: {meta.kind.value} over {space.n_features} colours has {space.n_features} "
            f"columns, but n_features is {meta.n_features} and {npz.name} holds {len(coef)}",
            "the two files do not belong together or were edited; fit the model again",
        )
    if meta.n_features != space.n_features or len(coef) != space.n_features:
        raise LearnError(
            f"{js}: {meta.kind.value} over {len(meta.facts)} facts and {len(meta.actions)} "
            f"actions has {space.n_features} columns, but n_features is {meta.n_features} "
            f"and {npz.name} holds {len(coef)}",
            "the two files do not belong together or were edited; fit the model again",
        )
    if _digest(coef) != meta.coef_sha256:
        raise LearnError(
            f"{npz}: the coefficients do not match the checksum in {js.name}",
            "the two files do not belong together or were edited; fit the model again",
        )
    if not np.all(np.isfinite(coef)) or not np.isfinite(meta.intercept):
        raise LearnError(f"{npz}: the model has non-finite coefficients", "fit the model again")
    return RidgeModel(meta, coef)


def _check_lifted(meta: ModelMeta, js: Path) -> None:
    if meta.facts or meta.actions:
        raise LearnError(
            f"{js}: a lifted {meta.kind.value} model has no fact or action list",
            "the file was edited; fit the model again",
        )
    if meta.colours is None or meta.iterations is None or meta.signature is None:
        raise LearnError(
            f"{js}: a lifted {meta.kind.value} model needs 'colours', 'iterations' and 'signature'",
            "the file was edited; fit the model again",
        )
    for c in meta.colours:
        if len(c) != 16 or any(ch not in "0123456789abcdef" for ch in c):
            raise LearnError(
                f"{js}: colour {c!r} is not 16 lower-case hex digits",
                "the file was edited; fit the model again",
            )
    if meta.wl_hash is not None and meta.kind is not FeatureKind.WL:
        raise LearnError(
            f"{js}: a {meta.kind.value} model has no 'wl_hash' (that is WL's)",
            "the file was edited; fit the model again",
        )
    if meta.colours != sorted(set(meta.colours)):
        raise LearnError(
            f"{js}: the colours are not sorted and distinct, so the columns are ambiguous",
            "the file was edited; fit the model again",
        )


def check_domain(
    model: RidgeModel, name: str, domain_hash: str, *, force: bool = False, where: str = ""
) -> None:
    """Refuse a model trained on another domain (unless forced)."""
    if model.meta.domain_hash == domain_hash or force:
        return
    raise LearnError(
        f"{where or 'the model'} was trained on domain {model.meta.domain!r} "
        f"(hash {model.meta.domain_hash[:12]}), not on {name!r} (hash {domain_hash[:12]})",
        "train a model on this domain, or pass --force to use it anyway "
        "(facts it does not know count as absent)",
    )
