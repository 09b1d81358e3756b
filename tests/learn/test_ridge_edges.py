"""Ridge's small helpers at their edges, where mutation testing found them loose
(docs/testing.md lists the mutants each test kills)."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from relplan.learn import ridge
from relplan.learn.errors import LearnError
from relplan.learn.ridge import RidgePath, chi, sample_variance


def test_sample_variance_is_the_unbiased_one_and_nan_below_two_values() -> None:
    assert sample_variance(np.array([1.0, 3.0])) == 2.0  # (1 + 1) / (2 - 1)
    assert sample_variance(np.array([1, 2, 3, 4])) == pytest.approx(5 / 3)  # ints too
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "degrees of freedom <= 0" from numpy either
        assert math.isnan(sample_variance(np.array([3.0])))
        assert math.isnan(sample_variance(np.array([])))


def test_chi_is_the_mse_over_sigma2_and_nan_without_a_spread() -> None:
    y, pred = np.array([1.0, 2.0, 4.0]), np.array([1.0, 3.0, 2.0])
    assert chi(y, pred, 2.5) == pytest.approx((0 + 1 + 4) / 3 / 2.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for sigma2 in (0.0, -1.0, float("nan"), float("inf")):
            assert math.isnan(chi(y, pred, sigma2)), sigma2


def test_coef_at_lambda_zero_is_the_least_squares_fit_and_negative_is_refused() -> None:
    rng = np.random.default_rng(4)
    X = rng.normal(size=(12, 3))
    y = X @ np.array([1.0, -2.0, 0.5]) + 3.0 + 0.01 * rng.normal(size=12)
    beta, b = RidgePath(X, y).coef(0.0)
    A = np.hstack([X, np.ones((12, 1))])
    ref = np.linalg.lstsq(A, y, rcond=None)[0]
    assert np.abs(beta - ref[:3]).max() < 1e-8 and abs(b - ref[3]) < 1e-8
    with pytest.raises(ValueError, match="λ must be >= 0"):
        RidgePath(X, y).coef(-1e-3)


def test_bad_input_is_refused_with_its_message() -> None:
    """Each message whole (``match`` searches, so it is anchored): a mutation that
    garbles one is caught."""
    X, y = np.ones((4, 2)), np.arange(4.0)
    cases = [
        (lambda: RidgePath(X, y[:3]), ValueError, "X has 4 rows but y has 3 values"),
        (
            lambda: RidgePath(np.zeros((0, 2)), y[:0]),
            LearnError,
            "cannot fit a ridge regression on zero rows",
        ),
        (lambda: RidgePath(X, y, "cholesky"), ValueError, "unknown solver 'cholesky'"),
        (
            lambda: RidgePath(X, y, groups=np.zeros(3), state_columns=1),
            ValueError,
            "groups has 3 entries for 4 rows",
        ),
        (
            lambda: RidgePath(X, y, "factored"),
            ValueError,
            "the factored solver needs groups and state_columns",
        ),
        (lambda: RidgePath(X, y).coef(-1e-3), ValueError, "λ must be >= 0"),
    ]
    for call, kind, message in cases:
        with pytest.raises(kind, match=f"^{re.escape(message)}$"):
            call()


def test_one_used_column_is_fitted_and_none_is_the_empty_solver() -> None:
    """One nonzero column: the closed form β = Σ xc yc / (Σ xc² + λ); every column zero:
    the "empty" solver, β = 0 and the intercept ȳ (the other columns never reach a solver)."""
    x = np.array([0.0, 1.0, 2.0, 4.0])
    y = np.array([1.0, 2.0, 2.0, 5.0])
    X = np.column_stack([np.zeros(4), x, np.zeros(4)])
    xc, yc = x - x.mean(), y - y.mean()
    for lam in (0.0, 0.5):
        beta, b = RidgePath(X, y).coef(lam)
        slope = (xc @ yc) / (xc @ xc + lam)
        assert beta[[0, 2]].tolist() == [0.0, 0.0]
        assert beta[1] == pytest.approx(slope, abs=1e-12)
        assert b == pytest.approx(y.mean() - slope * x.mean(), abs=1e-12)
    empty = RidgePath(np.zeros((4, 3)), y)
    assert empty.solver == "empty"
    beta, b = empty.coef(1.0)
    assert beta.tolist() == [0.0, 0.0, 0.0] and b == y.mean()


def test_the_decomposing_solvers_never_fall_back_to_lsqr(monkeypatch: pytest.MonkeyPatch) -> None:
    """primal, dual, factored and empty serve every λ from their one decomposition: the
    iterative LSQR path (which would give the same β, slower) is never taken."""

    def no_lsqr(*args, **kwargs):
        raise AssertionError("LSQR called")

    monkeypatch.setattr(ridge, "_lsqr", no_lsqr)
    rng = np.random.default_rng(5)
    groups = np.repeat(np.arange(4), 3)
    S = rng.normal(size=(4, 5))[groups]
    A = rng.normal(size=(12, 2))
    X = np.hstack([S, A])
    y = rng.normal(size=12)
    paths = {
        "primal": RidgePath(X[:, :3], y),
        "dual": RidgePath(rng.normal(size=(5, 8)), y[:5]),
        "factored": RidgePath(X, y, groups=groups, state_columns=5),
        "empty": RidgePath(np.zeros((12, 2)), y),
    }
    for solver, path in paths.items():
        assert path.solver == solver
        for lam in (1e-3, 1.0):
            path.coef(lam)
    with pytest.raises(AssertionError, match="LSQR called"):
        RidgePath(X, y, "iterative").coef(1.0)


def test_grouped_rows_take_the_factored_solver_only_when_its_rank_is_smaller() -> None:
    """The factored system has m + q columns (m states, q action columns): worth it only
    below min(rows, used columns)."""
    rng = np.random.default_rng(6)

    def design(states: int, rows_each: int) -> tuple[np.ndarray, np.ndarray]:
        groups = np.repeat(np.arange(states), rows_each)
        X = np.hstack([rng.normal(size=(states, 5))[groups], rng.normal(size=(len(groups), 2))])
        return X, groups

    X, groups = design(4, 3)  # 12 rows, 7 columns: 4 + 2 = 6 < 7
    assert RidgePath(X, np.ones(12), groups=groups, state_columns=5).solver == "factored"
    X, groups = design(6, 2)  # 12 rows, 7 columns: 6 + 2 = 8 >= 7
    assert RidgePath(X, np.ones(12), groups=groups, state_columns=5).solver == "primal"
