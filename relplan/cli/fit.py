"""`relplan fit TRAIN.jsonl --features F -o MODEL`: ridge regression on a dataset."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.table import Table

from relplan.atomic import atomic_file
from relplan.cli.app import app, err, fail, out
from relplan.learn.dataset import read_dataset
from relplan.learn.errors import LearnError
from relplan.learn.features import parse_kind
from relplan.learn.lifted import DEFAULT_HASH, DEFAULT_ITERATIONS, WL_HASHES, LiftedSpace
from relplan.learn.model import model_paths, save_model
from relplan.learn.ridge import DEFAULT_FOLDS, DEFAULT_LAMBDAS, FitResult
from relplan.learn.train import fit_model

PLOT_FORMATS = ("png", "pdf", "svg")


def _parse_lambda(text: str) -> float | None:
    if text.strip().lower() == "auto":
        return None
    try:
        v = float(text)
    except ValueError:
        raise fail(
            f"--lambda {text!r} is neither 'auto' nor a number", "e.g. --lambda 0.01"
        ) from None
    if not math.isfinite(v) or v < 0:
        raise fail(f"--lambda {text} must be a finite number >= 0")
    return v


def _parse_grid(text: str | None) -> tuple[float, ...]:
    if text is None:
        return DEFAULT_LAMBDAS
    try:
        vals = tuple(float(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        raise fail(
            f"--lambdas {text!r} is not a comma-separated list of numbers",
            "e.g. --lambdas 1e-4,0.01,1",
        ) from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise fail(f"--lambdas {text!r}: give one or more finite numbers >= 0")
    return vals


def _fmt(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4f}"


def chi_table(fit: FitResult, with_test: bool) -> Table:
    t = Table(title=None, show_edge=False, pad_edge=False)
    t.add_column("λ", justify="right")
    t.add_column("χ_train", justify="right")
    t.add_column("χ_cv", justify="right")
    if with_test:
        t.add_column("χ_test", justify="right")
    t.add_column("")
    for r in fit.rows:
        cells = [f"{r.lam:g}", _fmt(r.chi_train), _fmt(r.chi_cv)]
        if with_test:
            cells.append(_fmt(r.chi_test))
        cells.append("← chosen" if r.lam == fit.lam else "")
        t.add_row(*cells)
    return t


def save_plot(fit: FitResult, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lams = [r.lam for r in fit.rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(lams, [r.chi_train for r in fit.rows], "o-", label="χ train")
    if any(not math.isnan(r.chi_cv) for r in fit.rows):
        ax.plot(lams, [r.chi_cv for r in fit.rows], "s--", label="χ cv")
    if any(r.chi_test is not None for r in fit.rows):
        ax.plot(
            lams,
            [math.nan if r.chi_test is None else r.chi_test for r in fit.rows],
            "^-",
            label="χ test",
        )
    ax.axvline(fit.lam, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("λ")
    ax.set_ylabel("χ = L / σ²")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    try:
        with atomic_file(path, "wb") as fh:
            fig.savefig(fh, format=path.suffix.lstrip(".").lower())
    finally:
        plt.close(fig)


@app.command("fit")
def fit_command(
    train: Path = typer.Argument(
        ..., help="Training dataset (JSON Lines from `relplan collect`).", show_default=False
    ),
    features: str = typer.Option(
        ...,
        "--features",
        "-f",
        help="F, FF2, FA, FF2A or FxA (facts × action, beyond the thesis); WL or PC "
        "(lifted: colour counts of the state graph, for every instance of the domain).",
        show_default=False,
    ),
    output: Path = typer.Option(
        ...,
        "--output",
        "-o",
        help="Model base path: writes MODEL.npz and MODEL.json.",
        show_default=False,
    ),
    lam: str = typer.Option(
        "auto", "--lambda", help="'auto' (k-fold cross validation over the grid) or a value."
    ),
    lambdas: str | None = typer.Option(
        None,
        "--lambdas",
        help="The λ grid, comma-separated [default: 1e-6,1e-4,0.01,0.1,1,10,100].",
    ),
    test: Path | None = typer.Option(None, "--test", help="Test dataset (same domain) for χ_test."),
    folds: int = typer.Option(
        DEFAULT_FOLDS, "--folds", "-k", min=2, help="Cross-validation folds."
    ),
    seed: int = typer.Option(0, "--seed", "-s", help="Seed of the fold assignment."),
    drop_unreached: bool = typer.Option(
        False,
        "--drop-unreached",
        help="Leave out the rows (in training and test data) none of whose rollouts reached "
        "the goal: their target is the return of failed rollouts, not a distance to the goal.",
    ),
    plot: Path | None = typer.Option(
        None, "--plot", help="Write the χ-λ curves to this figure (.png/.pdf/.svg)."
    ),
    iterations: int = typer.Option(
        DEFAULT_ITERATIONS,
        "--iterations",
        min=0,
        max=8,
        help="WL: colour-refinement iterations (the others ignore it).",
    ),
    wl_hash: str = typer.Option(
        DEFAULT_HASH,
        "--hash",
        help="WL: hash each node's neighbour colours as a multiset (counts) or a set "
        "(which colours, not how many: wlplan's default). The others ignore it.",
    ),
) -> None:
    """Fit a ridge model with the thesis's features; print χ per λ; write the model files."""
    try:
        kind = parse_kind(features)
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    if wl_hash not in WL_HASHES:
        raise fail(f"--hash {wl_hash!r}: not a WL hash", f"use one of {', '.join(WL_HASHES)}")
    value = _parse_lambda(lam)
    grid = _parse_grid(lambdas)
    if plot is not None:
        if plot.suffix.lstrip(".").lower() not in PLOT_FORMATS:
            raise fail(
                f"--plot {plot}: unknown figure format", "use a .png, .pdf or .svg file name"
            )
        if not plot.parent.is_dir():
            raise fail(f"--plot {plot}: directory {plot.parent} does not exist")
    npz, js = model_paths(output)
    if not npz.parent.is_dir():
        raise fail(f"-o {output}: directory {npz.parent} does not exist", "create it first")
    try:
        ds = read_dataset(train)
        ts = read_dataset(test) if test is not None else None
        result = fit_model(
            ds,
            kind,
            lam=value,
            lambdas=grid,
            folds=folds,
            test=ts,
            seed=seed,
            drop_unreached=drop_unreached,
            iterations=iterations,
            wl_hash=wl_hash,
        )
        save_model(result.model, output)
    except LearnError as exc:
        raise fail(exc.message, exc.hint) from None
    fit = result.fit
    space = result.space
    rows = "state-action pairs" if kind.actions else "rows (states with rollouts)"
    if isinstance(space, LiftedSpace):
        columns = f"{space.n_features} colours"
        if kind.value == "WL":
            columns += f" after {space.iterations} iterations ({space.hash} hash)"
        instances = len(ds.instances)
        out.print(
            f"{train}: {len(ds)} states of {instances} instance{'s' * (instances != 1)}, "
            f"{result.train.X.shape[0]} {rows}; {kind.value}: {columns} ({fit.solver} solver)",
            markup=False,
        )
    else:
        out.print(
            f"{train}: {len(ds)} states, {result.train.X.shape[0]} {rows}; {kind.value}: "
            f"{space.n_facts} facts, {len(space.actions)} actions, {space.n_features} features "
            f"({fit.solver} solver)",
            markup=False,
        )
    if ts is not None and result.test is not None:
        out.print(f"{test}: {len(ts)} states, {result.test.X.shape[0]} rows", markup=False)
    if drop_unreached:
        left_out = f"{result.train.dropped} training rows"
        if result.test is not None:
            left_out += f" and {result.test.dropped} test rows"
        out.print(f"left out {left_out} that no rollout reached the goal for", markup=False)
    out.print(chi_table(fit, ts is not None))
    how = f"{folds}-fold cross validation" if fit.chose_by == "cv" else "--lambda"
    out.print(
        f"chosen λ = {fit.lam:g} (by {how}); σ² of the training targets = {fit.sigma2:.4g}",
        markup=False,
    )
    twinned = any(r.has_twins for r in (ts if ts is not None else ds).records)
    if drop_unreached and twinned and result.noise_floor is None:
        out.print(
            "noise floor: not measured with --drop-unreached (the twin estimates carry no "
            "success counts to leave out the same rows by)",
            markup=False,
        )
    if result.noise_floor is not None:
        nf = result.noise_floor
        floor = "-" if not math.isfinite(nf.chi) else f"{nf.chi:.3g}"
        out.print(
            f"noise floor of the {'test' if ts is not None else 'training'} targets: "
            f"χ ≥ {floor} ({nf.rows} {nf.unit} with twin estimates)",
            markup=False,
        )
    out.print(f"wrote {npz} and {js}", markup=False)
    if plot is not None:
        try:
            save_plot(fit, plot, f"{ds.domain}: {kind.value}")
        except (OSError, ValueError) as exc:
            raise fail(f"--plot {plot}: cannot write the figure ({exc})") from None
        err.print(f"wrote {plot}", markup=False)
