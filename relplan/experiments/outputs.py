"""Tables an experiment leaves in its output folder: runs, χ per λ, the summary.

* ``runs.csv`` (and ``runs.jsonl``, written as the runs finish): one row per planning run.
* ``chi.csv``: one row per fit, feature kind and λ (χ_train, χ_cv, χ_test, and the test
  targets' noise floor ``chi_floor``, empty when the test set has no twin estimates).
* ``fits.csv``: one row per fit: chosen λ, feature count, training rows, the training rows
  left out as unreached (``dropped``, 0 unless the fit has ``drop_unreached``), χ,
  ``chi_floor``, fit time.
* ``summary.csv`` / ``summary.json`` / ``summary.md``: one row per planner setting ×
  dead-end variant × rollouts: success rate (with its binomial standard error), dead
  ends, truncated runs, steps over the *successful* runs (mean and population sd, as
  ``relplan run`` reports them and as the thesis's Figures 6.2 and 6.5 plot them), mean
  return, and planning time per decision.

All files are written atomically.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from typing import Any

from relplan.experiments.config import ExperimentConfig
from relplan.experiments.runner import ExperimentResult
from relplan.experiments.store import atomic_write_text

RUN_COLUMNS = (
    "planner",
    "rollouts",
    "rollout_dead_ends",
    "run",
    "seed",
    "success",
    "dead_end",
    "truncated",
    "steps",
    "return_",
    "seconds",
    "seconds_per_decision",
    "cpu_seconds",
    "sim_time",
)
SUMMARY_COLUMNS = (
    "planner",
    "label",
    "rollout_dead_ends",
    "rollouts",
    "runs",
    "successes",
    "success_rate",
    "success_se",
    "dead_ends",
    "truncated",
    "mean_steps",
    "sd_steps",
    "mean_return",
    "seconds_per_decision",
    "cpu_seconds_per_decision",
    "seconds_per_run",
)

CHI_COLUMNS = (
    "fit",
    "features",
    "lambda",
    "chi_train",
    "chi_cv",
    "chi_test",
    "chi_floor",
    "chosen",
)
# fits.csv and the summary.md fit table show the same columns
FIT_COLUMNS = (
    "fit",
    "features",
    "lambda",
    "n_features",
    "n_rows",
    "dropped",
    "chi_train",
    "chi_test",
    "chi_floor",
    "seconds",
)


def _csv(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    return buf.getvalue()


def _mean(xs: Sequence[float]) -> float | None:
    return sum(xs) / len(xs) if xs else None


def _sd(xs: Sequence[float]) -> float | None:
    if not xs:
        return None
    m = sum(xs) / len(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))


def summarise(config: ExperimentConfig, runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary row per planner × dead-end variant × rollouts, in config order."""
    groups: dict[tuple[str, bool, int], list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(
            (r["planner"], bool(r["rollout_dead_ends"]), int(r["rollouts"])), []
        ).append(r)
    planning = config.planning
    out = []
    if planning is None:
        return out
    for pname, p in config.planners.items():
        for rde in planning.rollout_dead_ends:
            for n in planning.rollouts:
                rows = groups.get((pname, rde, n), [])
                if not rows:
                    continue
                k = len(rows)
                succ = [r for r in rows if r["success"]]
                rate = len(succ) / k
                steps = [float(r["steps"]) for r in succ]
                decisions = sum(int(r["steps"]) for r in rows)
                seconds = sum(float(r["seconds"]) for r in rows)
                cpu = sum(float(r.get("cpu_seconds", 0.0)) for r in rows)
                out.append(
                    {
                        "planner": pname,
                        "label": p.label or pname,
                        "rollout_dead_ends": rde,
                        "rollouts": n,
                        "runs": k,
                        "successes": len(succ),
                        "success_rate": rate,
                        "success_se": math.sqrt(rate * (1 - rate) / k),
                        "dead_ends": sum(1 for r in rows if r["dead_end"]),
                        "truncated": sum(1 for r in rows if r["truncated"]),
                        "mean_steps": _mean(steps),
                        "sd_steps": _sd(steps),
                        "mean_return": _mean([float(r["return_"]) for r in rows]),
                        "seconds_per_decision": seconds / decisions if decisions else None,
                        "cpu_seconds_per_decision": cpu / decisions if decisions else None,
                        "seconds_per_run": seconds / k,
                    }
                )
    return out


def chi_rows(result: ExperimentResult) -> list[dict[str, Any]]:
    rows = []
    for ref, fit in result.fits.items():
        name, _, feature = ref.partition("/")
        for c in fit["chi"]:
            rows.append(
                {
                    "fit": name,
                    "features": feature,
                    "lambda": c["lambda"],
                    "chi_train": c["chi_train"],
                    "chi_cv": c["chi_cv"],
                    "chi_test": c["chi_test"],
                    "chi_floor": fit.get("chi_floor"),
                    "chosen": c["lambda"] == fit["lambda"],
                }
            )
    return rows


def fit_rows(result: ExperimentResult) -> list[dict[str, Any]]:
    rows = []
    for ref, fit in result.fits.items():
        name, _, feature = ref.partition("/")
        chosen = next((c for c in fit["chi"] if c["lambda"] == fit["lambda"]), {})
        rows.append(
            {
                "fit": name,
                "features": feature,
                "lambda": fit["lambda"],
                "n_features": fit["n_features"],
                "n_rows": fit["n_rows"],
                # training rows left out as unreached; fits stored before the option dropped none
                "dropped": fit.get("dropped", 0),
                "chi_train": chosen.get("chi_train"),
                "chi_test": chosen.get("chi_test"),
                # fits stored before chi_floor existed have none (their test sets no twins)
                "chi_floor": fit.get("chi_floor"),
                "seconds": fit["seconds"],
            }
        )
    return rows


def dataset_rows(result: ExperimentResult) -> list[dict[str, Any]]:
    rows = []
    for name, records in result.datasets.items():
        rows.append(
            {
                "dataset": name,
                "states": len(records),
                "episodes": len({r["episode"] for r in records}),
                "dead_end_states": sum(1 for r in records if r["dead_end"]),
                "goal_states": sum(1 for r in records if r["success"]),
            }
        )
    return rows


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
            return f"{v:.{digits}g}"
        return f"{v:.{digits}f}".rstrip("0").rstrip(".") if "." in f"{v:.{digits}f}" else f"{v}"
    return str(v)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |")
    return "\n".join(lines) + "\n"


SUMMARY_MD_COLUMNS = (
    "label",
    "rollout_dead_ends",
    "rollouts",
    "runs",
    "success_rate",
    "dead_ends",
    "truncated",
    "mean_steps",
    "sd_steps",
    "mean_return",
    "seconds_per_decision",
    "cpu_seconds_per_decision",
)


def write_outputs(config: ExperimentConfig, result: ExperimentResult) -> list[dict[str, Any]]:
    """Write every table; return the summary rows."""
    out = result.out_dir
    summary = summarise(config, result.runs)
    if result.runs:
        atomic_write_text(out / "runs.csv", _csv(result.runs, RUN_COLUMNS))
        atomic_write_text(out / "summary.csv", _csv(summary, SUMMARY_COLUMNS))
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    if result.fits:
        atomic_write_text(
            out / "chi.csv",
            _csv(
                chi_rows(result),
                CHI_COLUMNS,
            ),
        )
        atomic_write_text(
            out / "fits.csv",
            _csv(fit_rows(result), FIT_COLUMNS),
        )
    md = [f"# {config.name}\n", f"{config.description}\n" if config.description else ""]
    if result.datasets:
        md += [
            "\n## Datasets\n\n",
            markdown_table(
                dataset_rows(result),
                ("dataset", "states", "episodes", "dead_end_states", "goal_states"),
            ),
        ]
    if result.fits:
        md += [
            "\n## Fits (chosen λ)\n\n",
            markdown_table(fit_rows(result), FIT_COLUMNS),
        ]
    if summary:
        md += ["\n## Planning\n\n", markdown_table(summary, SUMMARY_MD_COLUMNS)]
    md += [
        "\n## Wall time of this invocation\n\n",
        markdown_table(
            [{"stage": k} | vars(v) for k, v in result.timing.items()],
            ("stage", "seconds", "cpu_seconds", "computed", "reused"),
        ),
    ]
    atomic_write_text(out / "summary.md", "".join(md))
    atomic_write_text(
        out / "timing.json",
        json.dumps(
            {"executor": result.executor} | {k: vars(v) for k, v in result.timing.items()},
            indent=2,
        )
        + "\n",
    )
    return summary
