"""Dataset -> features -> ridge -> model: the one function ``relplan fit``, the ridge
heuristics and the cache all call."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from relplan.ground.task import WAIT_NAME
from relplan.learn.dataset import DECISION_PREFIX, Dataset, StateRecord
from relplan.learn.errors import LearnError
from relplan.learn.features import Design, FeatureKind, FeatureSpace
from relplan.learn.lifted import DEFAULT_HASH, DEFAULT_ITERATIONS, LiftedSpace
from relplan.learn.model import RidgeModel, SignatureInfo, TrainingInfo
from relplan.learn.noise import NoiseFloor, noise_floor
from relplan.learn.ridge import DEFAULT_FOLDS, DEFAULT_LAMBDAS, FitResult, fit_ridge
from relplan.learn.state_graph import parse_atom, parse_decision


@dataclass
class TrainResult:
    model: RidgeModel
    fit: FitResult
    space: FeatureSpace | LiftedSpace
    train: Design
    test: Design | None
    # the test set's (without one, the training set's) noise floor against the training σ²;
    # None when those data have no twin estimates (`collect --twin`)
    noise_floor: NoiseFloor | None = None


def fit_model(
    train: Dataset,
    kind: FeatureKind,
    *,
    lam: float | None = None,
    lambdas: Sequence[float] = DEFAULT_LAMBDAS,
    folds: int = DEFAULT_FOLDS,
    test: Dataset | None = None,
    seed: int = 0,
    drop_unreached: bool = False,
    iterations: int = DEFAULT_ITERATIONS,
    wl_hash: str = DEFAULT_HASH,
) -> TrainResult:
    """Fit ``kind`` on ``train`` (λ by ``folds``-fold CV unless ``lam`` is given).

    The fact and action lists come from the training data only; a test set must be from
    the same domain and is encoded with the training lists. ``drop_unreached`` leaves out
    the rows whose rollouts never reached the goal, in the training and the test data alike
    (:meth:`FeatureSpace.design`).
    """
    if not train.records:
        raise LearnError(
            f"{train.path}: the dataset is empty", "collect data with `relplan collect`"
        )
    if kind.lifted:
        _check_lifted_data(train, test)
    elif test is not None and test.records and test.domain_hash != train.domain_hash:
        raise LearnError(
            f"{test.path}: the test data come from domain {test.domain!r} "
            f"(hash {test.domain_hash[:12]}), "
            f"the training data from {train.domain!r} (hash {train.domain_hash[:12]})",
            "collect the test set on the same domain as the training set",
        )
    space: FeatureSpace | LiftedSpace
    if kind.lifted:
        space = LiftedSpace.from_records(kind.value, train.records, iterations, wl_hash)
    else:
        space = FeatureSpace.from_records(kind, train.records)
    if kind.actions and not space.actions:
        raise LearnError(
            f"{train.path}: no state lists any action, so {kind.value} has nothing to learn from",
            "collect the data with `relplan collect` (it records every applicable action)",
        )
    d_train = space.design(
        train.records, what=f"training data {train.path}", drop_unreached=drop_unreached
    )
    d_test = (
        space.design(test.records, what=f"test data {test.path}", drop_unreached=drop_unreached)
        if test is not None
        else None
    )
    fit = fit_ridge(
        d_train.X,
        d_train.y,
        lambdas=lambdas,
        lam=lam,
        k=folds,
        groups=cv_groups(train.records, d_train.groups, folds) if kind.lifted else d_train.groups,
        X_test=None if d_test is None else d_test.X,
        y_test=None if d_test is None else d_test.y,
        rng=np.random.default_rng(seed),
        # a state's action rows share its state columns: lets ridge use the factored solver
        state_columns=(
            space.action_offset if isinstance(space, FeatureSpace) and kind.actions else None
        ),
    )
    row = fit.row(fit.lam)
    info = TrainingInfo(
        dataset=train.path,
        records=len(train.records),
        rows=int(d_train.X.shape[0]),
        sigma2=_finite(fit.sigma2),
        chi_train=_finite(row.chi_train),
        chi_cv=_finite(row.chi_cv),
        chi_test=_finite(row.chi_test),
        test_dataset=None if test is None else test.path,
        solver=fit.solver,
        chose_lambda_by=fit.chose_by,
        folds=folds,
        seed=seed,
        drop_unreached=drop_unreached,
        dropped=d_train.dropped,
    )
    first = train.records[0]
    model = RidgeModel.create(
        space,
        fit.coef,
        fit.intercept,
        fit.lam,
        domain=first.domain,
        domain_hash=first.domain_hash,
        problem=first.problem,
        training=info,
        signature=signature_info(train) if kind.lifted else None,
    )
    floor_data = test if test is not None else train
    floor = None
    # With drop_unreached the floor is over the rows both evaluations reached the goal for
    # (σ² is then the kept rows' too); twins without success counts (data of an older
    # relplan) cannot say which those are, and give no floor.
    if any(r.has_twins for r in floor_data.records):
        try:
            floor = noise_floor(
                floor_data.records,
                "Q" if kind.actions else "V",
                sigma2=fit.sigma2,
                drop_unreached=drop_unreached,
            )
        except LearnError:  # no comparable twins, or (dropping) no counts to drop by
            floor = None
    return TrainResult(model, fit, space, d_train, d_test, floor)


def episode_groups(records: Sequence[StateRecord], rows: np.ndarray) -> np.ndarray:
    """One group per (instance, episode) for the records ``rows``: the CV folds of a lifted
    fit hold out whole episodes. The states of one episode are near-copies of each other
    (one object moved), so folds by state let the CV choose a λ that interpolates: on the
    delivery data collected with thts, λ = 1e-6 over 19,389 colours and 681 rows (χ_cv
    0.06), a fit that rates unseen states by their nearest neighbour."""
    keys: dict[tuple[str | None, int], int] = {}
    out = np.empty(len(rows), dtype=np.int64)
    for i, ri in enumerate(rows):
        r = records[int(ri)]
        out[i] = keys.setdefault((r.instance or r.problem, r.episode), len(keys))
    return out


def cv_groups(records: Sequence[StateRecord], rows: np.ndarray, folds: int) -> np.ndarray:
    """The CV groups of a lifted fit: its episodes (:func:`episode_groups`), or its states
    when the data hold fewer episodes than folds (one episode cannot be split in two)."""
    groups = episode_groups(records, rows)
    return groups if len(np.unique(groups)) >= folds else rows


def _check_lifted_data(train: Dataset, test: Dataset | None) -> None:
    if train.signature is None:
        raise LearnError(
            f"{train.path}: the records carry no domain signature, which lifted features "
            "need (data of an older relplan)",
            "collect the data again with this relplan",
        )
    if test is not None and test.records and test.signature != train.signature:
        raise LearnError(
            f"{test.path}: the test data come from another domain than the training data "
            f"(signature {str(test.signature)[:12]} against {train.signature[:12]})",
            "test on instances of the training data's domain",
        )


def signature_info(ds: Dataset) -> SignatureInfo:
    """What a lifted model records of its training domain (see :class:`SignatureInfo`)."""
    preds: dict[str, None] = {}
    rules: dict[str, None] = {}
    instances: dict[str, None] = {}
    for r in ds.records:
        instances.setdefault(r.instance or r.problem or r.domain_hash, None)
        for f in (*r.facts, *(r.goal or ()), *(r.static or ())):
            if f.startswith(DECISION_PREFIX):
                rules.setdefault(parse_decision(f[len(DECISION_PREFIX) : f.rfind(")")])[0], None)
            else:
                preds.setdefault(parse_atom(f)[0].removeprefix("Terminate "), None)
        for a in r.actions:
            rules.setdefault(parse_decision(a.action)[0], None)
    rules.pop(WAIT_NAME, None)  # WAIT is every domain's, not a rule of this one
    assert ds.signature is not None
    return SignatureInfo(
        hash=ds.signature, predicates=list(preds), rules=list(rules), instances=list(instances)
    )


def _finite(v: float | None) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)
