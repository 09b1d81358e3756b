"""Ridge regression: agreement with lstsq on the augmented system, CV's choice of λ, χ."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from relplan.learn.errors import LearnError
from relplan.learn.ridge import (
    DEFAULT_LAMBDAS,
    Ridge,
    RidgePath,
    chi,
    choose_solver,
    cross_validate,
    fit_ridge,
    fold_ids,
    sample_variance,
)


def lstsq_ridge(X: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, float]:
    """The reference: least squares on [X 1; √λ I 0] [β; b] = [y; 0] (intercept unpenalised)."""
    n, p = X.shape
    A = np.block([[X, np.ones((n, 1))], [np.sqrt(lam) * np.eye(p), np.zeros((p, 1))]])
    sol = np.linalg.lstsq(A, np.concatenate([y, np.zeros(p)]), rcond=None)[0]
    return sol[:p], float(sol[p])


@pytest.mark.parametrize("lam", [1e-6, 1e-2, 1.0, 100.0])
@pytest.mark.parametrize(
    ("n", "p", "solver"),
    [(120, 30, "primal"), (30, 120, "dual"), (120, 30, "iterative"), (30, 120, "iterative")],
)
def test_matches_lstsq_on_the_augmented_system(n: int, p: int, solver: str, lam: float) -> None:
    rng = np.random.default_rng(n * 1000 + p)
    X = rng.normal(size=(n, p))
    y = X @ rng.normal(size=p) + rng.normal(size=n) + 5.0
    beta, b = RidgePath(X, y, solver).coef(lam)
    ref_beta, ref_b = lstsq_ridge(X, y, lam)
    assert np.abs(beta - ref_beta).max() < 1e-8
    assert abs(b - ref_b) < 1e-8


@pytest.mark.parametrize(("n", "p"), [(200, 40), (40, 200)])
def test_sparse_binary_input_gives_the_dense_answer(n: int, p: int) -> None:
    rng = np.random.default_rng(7)
    X = (rng.random((n, p)) < 0.1).astype(float)
    X[:, 3] = 0.0  # a column that never occurs: coefficient exactly 0
    y = rng.normal(size=n)
    for lam in (1e-4, 0.1, 10.0):
        beta_s, b_s = RidgePath(sp.csr_matrix(X), y).coef(lam)
        ref_beta, ref_b = lstsq_ridge(X, y, lam)
        assert np.abs(beta_s - ref_beta).max() < 1e-8 and abs(b_s - ref_b) < 1e-8
        assert beta_s[3] == 0.0


def test_auto_solver_choice() -> None:
    assert choose_solver(100, 99) == "primal"
    assert choose_solver(100, 100) == "dual"  # centring costs a rank: p = n is not regular
    assert choose_solver(1500, 6600) == "dual"
    assert choose_solver(10**5, 10**4) == "iterative"
    assert RidgePath(np.ones((5, 2)), np.arange(5.0)).solver == "primal"


def test_intercept_is_not_penalised() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3))
    y = 1000.0 + rng.normal(size=50)
    m = Ridge(lam=1e6).fit(X, y)
    # a huge penalty shrinks β to ~0 but the intercept still carries the mean
    assert np.abs(m.coef_).max() < 1e-3
    assert m.intercept_ == pytest.approx(y.mean(), abs=1e-2)
    assert m.predict(X) == pytest.approx(np.full(50, y.mean()), abs=0.05)


def known_lambda_problem(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """y = Xβ + ε with β ~ N(0, τ²), ε ~ N(0, σ²): the Bayes-optimal ridge λ is σ²/τ² = 100."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(300, 100))
    beta = rng.normal(scale=0.1, size=100)  # τ² = 0.01
    return X, X @ beta + rng.normal(size=300) + 3.0  # σ² = 1


@pytest.mark.parametrize("solver", ["primal", "dual"])
def test_cv_picks_the_known_lambda(solver: str) -> None:
    grid = (1e-2, 1.0, 100.0, 1e4, 1e6)
    # the dual path solves 240×240 kernels on these tall data: one seed is enough for it
    for seed in range(3 if solver == "primal" else 1):
        X, y = known_lambda_problem(seed)
        fit = fit_ridge(X, y, lambdas=grid, rng=np.random.default_rng(seed), solver=solver)
        assert fit.lam == 100.0 and fit.chose_by == "cv"
        cv = [r.chi_cv for r in fit.rows]
        assert grid[int(np.argmin(cv))] == 100.0 and cv[2] < 0.9 * min(cv[1], cv[3])


def test_cv_matches_a_naive_fold_loop() -> None:
    rng = np.random.default_rng(5)
    X = rng.normal(size=(60, 8))
    y = rng.normal(size=60)
    groups = np.repeat(np.arange(20), 3)
    folds = fold_ids(groups, 4, np.random.default_rng(1))
    # a state's rows share a fold
    assert all(len(set(folds[groups == g])) == 1 for g in range(20))
    cv = cross_validate(X, y, (0.1, 1.0), k=4, groups=groups, rng=np.random.default_rng(1))
    for li, lam in enumerate((0.1, 1.0)):
        sse = 0.0
        for f in range(4):
            tr, te = folds != f, folds == f
            m = Ridge(lam).fit(X[tr], y[tr])
            sse += float(np.sum((y[te] - m.predict(X[te])) ** 2))
        assert cv[li] == pytest.approx(sse / 60, rel=1e-10)


def test_chi_is_mse_over_training_variance() -> None:
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert sample_variance(y) == pytest.approx(np.var(y, ddof=1))
    assert chi(y, np.full(4, y.mean()), sample_variance(y)) == pytest.approx(3 / 4)  # (n-1)/n
    assert chi(y, y, 1.0) == 0.0
    assert np.isnan(chi(y, y, 0.0))


def test_fit_reports_chi_per_lambda_and_honours_a_given_lambda() -> None:
    X, y = known_lambda_problem(0)
    Xt, yt = known_lambda_problem(1)
    fit = fit_ridge(X, y, lam=0.5, X_test=Xt, y_test=yt)
    assert fit.lam == 0.5 and fit.chose_by == "given"
    assert [r.lam for r in fit.rows] == sorted(set(DEFAULT_LAMBDAS) | {0.5})
    assert all(r.chi_test is not None and r.chi_test > r.chi_train for r in fit.rows)
    ref_beta, ref_b = lstsq_ridge(X, y, 0.5)
    assert np.abs(fit.coef - ref_beta).max() < 1e-8
    # χ_train grows with λ (least squares is best on the training data at λ → 0)
    chis = [r.chi_train for r in fit.rows]
    assert chis == sorted(chis)


def test_degenerate_inputs() -> None:
    with pytest.raises(LearnError, match="zero rows"):
        RidgePath(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(LearnError, match="at least two states"):
        fit_ridge(np.ones((3, 2)), np.ones(3), groups=np.zeros(3, dtype=int))
    # all-zero design: only the intercept
    beta, b = RidgePath(np.zeros((4, 3)), np.array([1.0, 2.0, 3.0, 4.0])).coef(1.0)
    assert beta.tolist() == [0, 0, 0] and b == 2.5


def state_action_design(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """FA-shaped rows: 3 action rows per state, sharing the state's columns."""
    rng = np.random.default_rng(seed)
    m, q, ps = 40, 8, 150
    S = (rng.random((m, ps)) < 0.15).astype(float)
    rows, groups = [], []
    for g in range(m):
        for a in rng.choice(q, 3, replace=False):
            rows.append(np.concatenate([S[g], np.eye(q)[a]]))
            groups.append(g)
    X = np.array(rows)
    y = X @ rng.normal(size=ps + q) + rng.normal(size=len(X)) + 10
    return X, y, np.array(groups), ps


@pytest.mark.parametrize(("lam", "tol"), [(1e-6, 1e-6), (1e-2, 1e-8), (1.0, 1e-8), (100.0, 1e-8)])
def test_factored_solver_for_state_action_rows_matches_lstsq(lam: float, tol: float) -> None:
    X, y, groups, ps = state_action_design()
    path = RidgePath(sp.csr_matrix(X), y, groups=groups, state_columns=ps)
    assert path.solver == "factored"  # 40 states + 8 actions < 120 rows < 158 columns
    beta, b = path.coef(lam)
    ref_beta, ref_b = lstsq_ridge(X, y, lam)
    assert np.abs(beta - ref_beta).max() < tol and abs(b - ref_b) < tol


def test_factored_cv_equals_dual_cv() -> None:
    X, y, groups, ps = state_action_design(1)
    grid = (1e-3, 0.1, 10.0)
    kw = dict(k=4, groups=groups, state_columns=ps)
    a = cross_validate(X, y, grid, rng=np.random.default_rng(2), **kw)
    b = cross_validate(X, y, grid, rng=np.random.default_rng(2), solver="dual", **kw)
    assert np.allclose(a, b, rtol=1e-8)
