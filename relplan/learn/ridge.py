"""Ridge regression with an unpenalised intercept, λ by k-fold cross validation, and χ.

``β = (XcᵀXc + λI)⁻¹ Xcᵀ yc`` on the centred data (``Xc = X - x̄``, ``yc = y - ȳ``) and
``intercept = ȳ - x̄ᵀβ``: exactly the least-squares solution of the augmented system
``[X 1; √λ I 0] [β; b] ≈ [y; 0]``, i.e. the intercept is not penalised.

Three solvers, one answer:

* **primal** (features ≤ rows): eigendecomposition of the centred Gram matrix XcᵀXc (p×p);
* **dual** (features > rows): eigendecomposition of the centred kernel XcXcᵀ (n×n), then
  ``β = Xcᵀ (XcXcᵀ + λI)⁻¹ yc`` -- the thesis's FF2A (6,600 features, 1,500 rows) is this case;
* **factored** (state-action rows, FA / FF2A): the rows of one state share their state
  columns, so ``X = [G S | A]`` with ``G`` the row-to-state map, ``S`` the m distinct state
  rows and ``A`` the action columns. With ``SSᵀ = VΛVᵀ`` and ``W = SᵀVΛ^(-1/2)`` (orthonormal
  columns), ``X = [G VΛ^(1/2) | A] · blockdiag(W, I)ᵀ``: ridge on the n×(m+q) matrix
  ``Z = H[G VΛ^(1/2) | A]`` gives ω and ``β = blockdiag(W, I) ω`` exactly (ridge is invariant
  under an orthonormal change of basis of the row space). For the thesis's FF2A data this
  replaces 1,500×1,500 decompositions by 500×500 and 530×530 ones;
* **iterative** (both large): LSQR on the centred operator with damping √λ, never
  forming a dense matrix.

The eigendecomposition is computed once per fit (and once per fold in cross validation)
and then serves every λ of the grid at the cost of a matrix-vector product, which is why
a 7-value, 5-fold search costs about six decompositions. Columns that are zero in every
training row are dropped before solving: their coefficient is exactly 0 for any λ > 0.

χ = L/σ² (thesis section 4.7): L the mean squared error, σ² the sample variance (n-1) of
the *training* targets, used for the test set too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from relplan.learn.errors import LearnError

Solver = Literal["auto", "primal", "dual", "factored", "iterative"]
DEFAULT_LAMBDAS: tuple[float, ...] = (1e-6, 1e-4, 1e-2, 1e-1, 1.0, 10.0, 100.0)
DEFAULT_FOLDS = 5
# Above this many rows *and* features a dense decomposition no longer pays: go iterative.
DENSE_LIMIT = 6000

Matrix = np.ndarray | sp.spmatrix | sp.sparray


def _as_matrix(X: Matrix) -> sp.csr_matrix | np.ndarray:
    if sp.issparse(X):
        return sp.csr_matrix(X, dtype=np.float64)
    A = np.asarray(X, dtype=np.float64)
    if A.ndim != 2:
        raise ValueError(f"X must be 2-dimensional, got shape {A.shape}")
    return A


def _dense(A: np.ndarray | sp.spmatrix) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def choose_solver(
    n_rows: int, n_features: int, solver: Solver = "auto", factored_rank: int | None = None
) -> str:
    """``factored_rank`` is m + q for state-action rows (None when the rows are not grouped)."""
    if solver != "auto":
        return solver
    small = min(n_rows, n_features)
    if factored_rank is not None and factored_rank < small and factored_rank <= DENSE_LIMIT:
        return "factored"
    if small > DENSE_LIMIT:
        return "iterative"
    # Centring removes one rank: the p×p Gram is regular only when p < n.
    return "primal" if n_features < n_rows else "dual"


class RidgePath:
    """A ridge fit prepared for many λ: decompose once, then ``coef(λ)`` is cheap."""

    def __init__(
        self,
        X: Matrix,
        y: np.ndarray,
        solver: Solver = "auto",
        *,
        groups: np.ndarray | None = None,
        state_columns: int | None = None,
    ):
        """``groups`` and ``state_columns``: rows of one group are equal in the columns
        ``[0, state_columns)`` (one state's action rows); they enable the factored solver."""
        X = _as_matrix(X)
        y = np.asarray(y, dtype=np.float64).ravel()
        n, p = X.shape
        if n != len(y):
            raise ValueError(f"X has {n} rows but y has {len(y)} values")
        if n == 0:
            raise LearnError("cannot fit a ridge regression on zero rows")
        self.n_features = p
        self.y_mean = float(y.mean())
        yc = y - self.y_mean
        # Columns that are zero in every row get coefficient 0: solve without them.
        if sp.issparse(X):
            used = np.flatnonzero(np.diff(X.tocsc().indptr))
        else:
            used = np.flatnonzero(np.any(X != 0, axis=0))
        self.used = used
        Xu = X[:, used]
        self.x_mean = np.asarray(Xu.mean(axis=0)).ravel()
        fact_rank = None
        c0 = 0
        if groups is not None and state_columns is not None:
            groups = np.asarray(groups)
            if len(groups) != n:
                raise ValueError(f"groups has {len(groups)} entries for {n} rows")
            c0 = int(np.searchsorted(used, state_columns))  # state columns among the used ones
            fact_rank = len(np.unique(groups)) + (len(used) - c0)
        elif solver == "factored":
            raise ValueError("the factored solver needs groups and state_columns")
        self.solver = choose_solver(n, len(used), solver, fact_rank)
        self._Xu = Xu
        self._yc = yc
        xm = self.x_mean
        if len(used) == 0:
            self.solver = "empty"
        elif self.solver == "primal":
            G = _dense(Xu.T @ Xu) - n * np.outer(xm, xm)
            r = np.asarray(Xu.T @ yc).ravel()  # Σ yc = 0, so no mean correction is needed
            self._w, V = _eigh(G)
            self._V = V
            self._Vr = V.T @ r
        elif self.solver == "dual":
            K = _dense(Xu @ Xu.T)
            row = K.mean(axis=1)
            Kc = K - row[:, None] - row[None, :] + row.mean()
            self._w, U = _eigh(Kc)
            self._U = U
            self._Uy = U.T @ yc
        elif self.solver == "factored":
            assert groups is not None
            self._prepare_factored(Xu, yc, groups, c0)
        elif self.solver != "iterative":
            raise ValueError(f"unknown solver {solver!r}")

    def _prepare_factored(
        self, Xu: np.ndarray | sp.csr_matrix, yc: np.ndarray, groups: np.ndarray, c0: int
    ) -> None:
        _, first, inverse = np.unique(groups, return_index=True, return_inverse=True)
        S = Xu[first][:, :c0]  # the distinct state rows (m × state columns)
        A = _dense(Xu[:, c0:])  # the per-row (action) columns
        lam_s, V = _eigh(_dense(S @ S.T))
        keep = lam_s > 1e-10 * max(float(lam_s.max(initial=0.0)), 1.0)
        V, root = V[:, keep], np.sqrt(lam_s[keep])
        U = np.hstack([(V * root)[inverse], A])
        Z = U - U.mean(axis=0)
        self._w, Q = _eigh(Z.T @ Z)
        self._Q = Q
        self._Qy = Q.T @ (Z.T @ yc)
        self._S = S
        self._Vs = V / root  # W ω_s = Sᵀ (V Λ^(-1/2) ω_s)

    def coef(self, lam: float) -> tuple[np.ndarray, float]:
        """(β over all columns, intercept) for penalty ``lam``."""
        if lam < 0:
            raise ValueError("λ must be >= 0")
        beta_u = self._coef_used(float(lam))
        beta = np.zeros(self.n_features)
        beta[self.used] = beta_u
        intercept = self.y_mean - float(self.x_mean @ beta_u)
        return beta, intercept

    def _coef_used(self, lam: float) -> np.ndarray:
        if self.solver == "empty":
            return np.zeros(0)
        if self.solver == "primal":
            return self._V @ (self._Vr / _shift(self._w, lam))
        if self.solver == "dual":
            alpha = self._U @ (self._Uy / _shift(self._w, lam))
            # Xcᵀα = Xᵀα - x̄ Σα: written this way the centring's null direction cancels.
            return np.asarray(self._Xu.T @ alpha).ravel() - self.x_mean * alpha.sum()
        if self.solver == "factored":
            omega = self._Q @ (self._Qy / _shift(self._w, lam))
            r = self._Vs.shape[1]
            beta_s = np.asarray(self._S.T @ (self._Vs @ omega[:r])).ravel()
            return np.concatenate([beta_s, omega[r:]])
        return _lsqr(self._Xu, self.x_mean, self._yc, lam)


def _shift(w: np.ndarray, lam: float) -> np.ndarray:
    d = w + lam
    # λ = 0 on a rank-deficient system: the minimum-norm solution (pseudo-inverse).
    tiny = max(float(np.abs(w).max(initial=0.0)), 1.0) * 1e-12
    return np.where(np.abs(d) > tiny, d, np.inf)


def _eigh(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    A = (A + A.T) * 0.5
    w, V = sla.eigh(A, driver="evd", overwrite_a=True, check_finite=False)
    return np.maximum(w, 0.0), V  # a Gram matrix is PSD; clip round-off negatives


def _lsqr(X: np.ndarray | sp.csr_matrix, xm: np.ndarray, yc: np.ndarray, lam: float) -> np.ndarray:
    n, p = X.shape
    op = spla.LinearOperator(
        (n, p),
        matvec=lambda v: np.asarray(X @ v).ravel() - float(xm @ v),
        rmatvec=lambda u: np.asarray(X.T @ u).ravel() - xm * float(np.sum(u)),
        dtype=np.float64,
    )
    res = spla.lsqr(op, yc, damp=float(np.sqrt(lam)), atol=1e-14, btol=1e-14, iter_lim=20 * (n + p))
    return res[0]


class Ridge:
    """Ridge regression, scikit-learn style: ``Ridge(lam).fit(X, y).predict(X)``."""

    def __init__(self, lam: float = 1.0, solver: Solver = "auto"):
        self.lam = float(lam)
        self.solver = solver
        self.coef_: np.ndarray | None = None
        self.intercept_: float = 0.0
        self.solver_: str = ""

    def fit(self, X: Matrix, y: np.ndarray) -> Ridge:
        path = RidgePath(X, y, self.solver)
        self.coef_, self.intercept_ = path.coef(self.lam)
        self.solver_ = path.solver
        return self

    def predict(self, X: Matrix) -> np.ndarray:
        if self.coef_ is None:
            raise RuntimeError("call fit() first")
        return predict(X, self.coef_, self.intercept_)


def predict(X: Matrix, coef: np.ndarray, intercept: float) -> np.ndarray:
    return np.asarray(X @ coef).ravel() + intercept


def sample_variance(y: np.ndarray) -> float:
    """σ² of the thesis: 1/(n-1) Σ (y - μ)²; NaN with fewer than two values."""
    y = np.asarray(y, dtype=np.float64)
    return float(np.var(y, ddof=1)) if len(y) > 1 else float("nan")


def chi(y: np.ndarray, prediction: np.ndarray, sigma2: float) -> float:
    """χ = L/σ² with L the mean squared error (NaN when σ² is 0 or undefined)."""
    if not np.isfinite(sigma2) or sigma2 <= 0:
        return float("nan")
    return float(np.mean((np.asarray(y) - np.asarray(prediction)) ** 2) / sigma2)


def fold_ids(groups: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """A fold number per row; rows of one group (one state's actions) share a fold."""
    uniq, inverse = np.unique(groups, return_inverse=True)
    if len(uniq) < 2:
        raise LearnError(
            "cross validation needs data from at least two states", "collect more data"
        )
    k = min(k, len(uniq))
    order = rng.permutation(len(uniq))
    fold_of_group = np.empty(len(uniq), dtype=np.int64)
    fold_of_group[order] = np.arange(len(uniq)) % k
    return fold_of_group[inverse]


def cross_validate(
    X: Matrix,
    y: np.ndarray,
    lambdas: Sequence[float] = DEFAULT_LAMBDAS,
    *,
    k: int = DEFAULT_FOLDS,
    groups: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    solver: Solver = "auto",
    state_columns: int | None = None,
) -> np.ndarray:
    """Mean squared error on held-out rows for each λ (k-fold, one decomposition per fold).

    With ``state_columns`` the groups' rows share those columns (see :class:`RidgePath`)."""
    X = _as_matrix(X)
    y = np.asarray(y, dtype=np.float64).ravel()
    if k < 2:
        raise LearnError(f"cross validation needs at least 2 folds, got {k}")
    given = groups is not None
    groups = np.arange(len(y)) if groups is None else np.asarray(groups)
    folds = fold_ids(groups, k, rng if rng is not None else np.random.default_rng(0))
    sse = np.zeros(len(lambdas))
    for f in np.unique(folds):
        train = np.flatnonzero(folds != f)
        test = np.flatnonzero(folds == f)
        path = RidgePath(
            X[train],
            y[train],
            solver,
            groups=groups[train] if given else None,
            state_columns=state_columns if given else None,
        )
        Xt = X[test]
        for li, lam in enumerate(lambdas):
            beta, b = path.coef(lam)
            sse[li] += float(np.sum((y[test] - predict(Xt, beta, b)) ** 2))
    return sse / len(y)


@dataclass
class LambdaRow:
    lam: float
    chi_train: float
    chi_cv: float
    chi_test: float | None


@dataclass
class FitResult:
    """A fit over a λ grid: the chosen λ's coefficients and the χ table."""

    lam: float
    coef: np.ndarray
    intercept: float
    sigma2: float
    solver: str
    rows: list[LambdaRow] = field(default_factory=list)
    chose_by: str = "cv"  # "cv" or "given"

    def row(self, lam: float) -> LambdaRow:
        return next(r for r in self.rows if r.lam == lam)


def fit_ridge(
    X: Matrix,
    y: np.ndarray,
    *,
    lambdas: Sequence[float] = DEFAULT_LAMBDAS,
    lam: float | None = None,
    k: int = DEFAULT_FOLDS,
    groups: np.ndarray | None = None,
    X_test: Matrix | None = None,
    y_test: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    solver: Solver = "auto",
    state_columns: int | None = None,
) -> FitResult:
    """Fit over the grid (plus ``lam`` if given), report χ per λ, keep the chosen λ.

    With ``lam`` None the λ with the lowest cross-validated error is chosen; otherwise
    ``lam`` is used and the grid only fills the table.
    """
    X = _as_matrix(X)
    y = np.asarray(y, dtype=np.float64).ravel()
    grid = sorted(set(float(v) for v in lambdas) | ({float(lam)} if lam is not None else set()))
    if not grid:
        raise LearnError("the λ grid is empty")
    sigma2 = sample_variance(y)
    path = RidgePath(
        X, y, solver, groups=groups, state_columns=state_columns if groups is not None else None
    )
    n_groups = len(np.unique(groups)) if groups is not None else len(y)
    if n_groups >= 2:
        cv = cross_validate(
            X, y, grid, k=k, groups=groups, rng=rng, solver=solver, state_columns=state_columns
        )
    elif lam is None:
        raise LearnError(
            "choosing λ by cross validation needs at least two states", "give --lambda VALUE"
        )
    else:
        cv = np.full(len(grid), np.nan)
    rows = []
    fits = {}
    for li, g in enumerate(grid):
        beta, b = path.coef(g)
        fits[g] = (beta, b)
        test = None
        if X_test is not None and y_test is not None:
            test = chi(y_test, predict(X_test, beta, b), sigma2)
        rows.append(
            LambdaRow(g, chi(y, predict(X, beta, b), sigma2), _chi_of_mse(cv[li], sigma2), test)
        )
    if lam is None:
        chosen = grid[int(np.nanargmin(cv))]
    else:
        chosen = float(lam)
    beta, b = fits[chosen]
    return FitResult(chosen, beta, b, sigma2, path.solver, rows, "cv" if lam is None else "given")


def _chi_of_mse(mse: float, sigma2: float) -> float:
    if not np.isfinite(sigma2) or sigma2 <= 0 or not np.isfinite(mse):
        return float("nan")
    return float(mse / sigma2)
