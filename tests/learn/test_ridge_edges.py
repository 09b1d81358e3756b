"""Ridge's small helpers at their edges, where mutation testing found them loose
(docs/testing.md lists the mutants each test kills)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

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
