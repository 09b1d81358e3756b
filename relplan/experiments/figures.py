"""The experiment's figures (matplotlib, Agg backend), each as PNG and SVG.

* ``success``: grouped bars of the success rate per rollout setting, one bar per planner
  setting, in the manner of the thesis's Figures 6.1, 6.4 and 6.6; the error bars are the
  binomial standard error ``sqrt(p(1-p)/n)``.
* ``steps``: grouped bars of the mean number of decisions of the *successful* runs with
  their standard deviation as error bars (Figures 6.2 and 6.5).
* ``chi``: χ against λ (log axis) per feature kind, χ_train solid and χ_test dashed
  (Figures 4.2–4.5 and 6.3).

Colours follow the thesis where it has them: standard MC green, regression after 10
steps blue, after 5 steps red; features F blue, FF2 green, FA red, FF2A yellow. The SVG
files carry no date and fixed element ids, so an unchanged figure is an unchanged file.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from relplan.atomic import atomic_file  # noqa: E402
from relplan.experiments.config import ExperimentConfig, FigureSpec  # noqa: E402

FEATURE_COLORS = {
    "F": "tab:blue",
    "FF2": "tab:green",
    "FA": "tab:red",
    "FF2A": "goldenrod",
    "FxA": "tab:purple",
}
Q_FEATURES = ("FA", "FF2A", "FxA")  # fits on state-action rows (Q targets)
PLANNER_PALETTE = ("tab:green", "tab:blue", "tab:red", "tab:purple", "tab:orange", "tab:brown")


def default_figures(config: ExperimentConfig) -> list[FigureSpec]:
    figs: list[FigureSpec] = []
    if config.planning is not None:
        for rde in config.planning.rollout_dead_ends:
            tag = "-rollout-dead-ends" if rde else ""
            for kind in ("success", "steps"):
                figs.append(
                    FigureSpec(
                        name=f"{kind}{tag}",
                        kind=kind,  # type: ignore[arg-type]
                        planners=tuple(config.planners),
                        rollout_dead_ends=rde,
                    )
                )
    for fit_name in config.fits:
        figs.append(FigureSpec(name=f"chi-{fit_name}", kind="chi", fits=(fit_name,)))
    return figs


def _planner_color(config: ExperimentConfig, name: str, index: int) -> str:
    c = config.planners[name].color
    return c if c else PLANNER_PALETTE[index % len(PLANNER_PALETTE)]


def _save(fig: Any, out_dir: Path, name: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext, meta in (("png", {"Software": None}), ("svg", {"Date": None, "Creator": None})):
        path = out_dir / f"{name}.{ext}"
        with atomic_file(path, "wb") as fh:
            fig.savefig(fh, format=ext, dpi=120, metadata=meta, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def bar_figure(
    config: ExperimentConfig, spec: FigureSpec, summary: Sequence[dict[str, Any]], out_dir: Path
) -> list[Path]:
    assert config.planning is not None
    planners = list(spec.planners) or list(config.planners)
    rollouts = list(config.planning.rollouts)
    index = {
        (r["planner"], r["rollouts"]): r
        for r in summary
        if bool(r["rollout_dead_ends"]) == spec.rollout_dead_ends
    }
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    width = 0.8 / max(1, len(planners))
    for j, pname in enumerate(planners):
        xs, hs, es = [], [], []
        for i, n in enumerate(rollouts):
            row = index.get((pname, n))
            if row is None:
                continue
            if spec.kind == "success":
                h, e = 100 * row["success_rate"], 100 * row["success_se"]
            else:
                if row["mean_steps"] is None:
                    continue
                h, e = row["mean_steps"], row["sd_steps"]
            xs.append(i - 0.4 + width * (j + 0.5))
            hs.append(h)
            es.append(e)
        label = config.planners[pname].label or pname
        ax.bar(
            xs,
            hs,
            width * 0.92,
            yerr=es,
            capsize=3,
            label=label,
            color=_planner_color(config, pname, config_index(config, pname)),
            edgecolor="black",
            linewidth=0.5,
        )
    ax.set_xticks(range(len(rollouts)), [str(n) for n in rollouts])
    ax.set_xlabel("rollouts per step")
    if spec.kind == "success":
        ax.set_ylabel("successful runs (%)")
        ax.set_ylim(0, 105)
    else:
        ax.set_ylabel("decisions to the goal (successful runs)")
        ax.set_ylim(bottom=0)
    if spec.hline is not None:  # labelled in the legend: a label on the plot hides bars
        ax.axhline(
            spec.hline, color="gray", linestyle=":", linewidth=1, label=spec.hline_label or None
        )
    variant = (
        "rollouts stop at dead ends" if spec.rollout_dead_ends else "rollouts ignore dead ends"
    )
    ax.set_title(spec.title or f"{config.name}: {spec.kind} ({variant})", fontsize=10)
    # below the axes: inside, the legend would hide bars
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, out_dir, spec.name)


def config_index(config: ExperimentConfig, pname: str) -> int:
    return list(config.planners).index(pname)


def chi_figure(
    config: ExperimentConfig, spec: FigureSpec, fits: dict[str, dict[str, Any]], out_dir: Path
) -> list[Path]:
    refs = []
    for f in spec.fits or tuple(config.fits):
        if "/" in f:
            refs.append(f)
        else:
            refs += [f"{f}/{k}" for k in config.fits[f].features]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    fit_names = list(dict.fromkeys(r.partition("/")[0] for r in refs))
    several = len(fit_names) > 1
    floors: dict[tuple[str, str], float] = {}
    for ref in refs:
        fit = fits.get(ref)
        if fit is None:
            continue
        name, _, feature = ref.partition("/")
        floor = fit.get("chi_floor")
        if "test" in spec.which and floor is not None and floor > 0:
            # one floor per fit and target: the Q kinds share their test set's Q targets
            floors[(name, "Q" if feature in Q_FEATURES else "V")] = float(floor)
        lams = [c["lambda"] for c in fit["chi"]]
        for which in spec.which:
            ys = [c[f"chi_{which}"] for c in fit["chi"]]
            if all(y is None for y in ys):
                continue
            label = f"{feature} χ_{which}" + (f" ({name})" if several else "")
            ax.plot(
                lams,
                [float("nan") if y is None else y for y in ys],
                marker="os^Dv"[fit_names.index(name) % 5],
                markersize=3,
                linestyle="-" if which == "train" else "--",
                color=FEATURE_COLORS.get(feature, "black"),
                label=label,
            )
    for (name, target), floor in floors.items():
        ax.axhline(
            floor,
            color="gray",
            linestyle=":" if target == "Q" else "-.",
            linewidth=1,
            label=f"noise floor of the {target} test targets" + (f" ({name})" if several else ""),
        )
    ax.set_xscale("log")
    ax.set_yscale(spec.yscale)
    ax.set_xlabel("λ")
    ax.set_ylabel("χ = L / σ²")
    ax.set_title(spec.title or f"{config.name}: χ against λ", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return _save(fig, out_dir, spec.name)


def draw_figures(
    config: ExperimentConfig,
    summary: Sequence[dict[str, Any]],
    fits: dict[str, dict[str, Any]],
    out_dir: Path,
) -> list[Path]:
    """Every figure of the config (or the defaults) into ``out_dir``; returns the paths."""
    plt.rcParams["svg.hashsalt"] = "relplan"  # stable element ids in the SVG
    specs = list(config.figures) or default_figures(config)
    paths: list[Path] = []
    for spec in specs:
        if spec.kind == "chi":
            if fits:
                paths += chi_figure(config, spec, fits, out_dir)
        elif summary:
            paths += bar_figure(config, spec, summary, out_dir)
    return paths
