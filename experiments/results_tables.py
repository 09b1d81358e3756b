"""The markdown tables of docs/results.md, from the output folders of `relplan experiment`.

    python experiments/results_tables.py planning DIR [--other DIR2] [--rollout-dead-ends]
    python experiments/results_tables.py chi DIR [--other DIR2]
    python experiments/results_tables.py compare NEW OLD [--rollout-dead-ends]
    python experiments/results_tables.py compare-chi NEW OLD

DIR is an experiment's output folder (or its copy under docs/results-data/): `planning` reads
its `summary.csv`, `chi` its `chi.csv` and `fits.csv`.

- `planning`: one row per planner and rollout budget (success, dead ends with the runs that
  hit the horizon, steps of the successful runs as mean ± population sd, mean return, CPU
  milliseconds per decision). With `--other`, two more columns give the success and steps of
  the same planner and budget in the other folder (results.md: the random-ties run).
- `chi`: one row per fit and feature kind: the training and test set, the feature length,
  χ_train and χ_test at the smallest λ, the lowest χ_test with its λ and the noise floor of
  the test targets. With `--other`, the lowest χ_test (its λ) of the other folder's fit.
- `compare`: a rerun (NEW) against a previous run (OLD) of the same config: success with the
  95 % Wilson interval of OLD, steps with OLD's mean ± 1.96·sd/√n; a figure is flagged
  `beyond` when NEW's lies outside OLD's interval, and `differs` when the two-sample test
  (difference over the combined standard error, |z| > 1.96) rejects equality.
- `compare-chi`: the lowest χ_test and its λ of both runs, with the difference.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path

Z95 = 1.959963984540054

#: The test set of each fit of experiments/thesis-features.toml, and the training set where
#: the fit's name is not the training set's.
TEST_SETS = {"small": "test-100", "small-vs-test": "test", "large": "test", "dead-end": "test"}
TRAIN_SETS = {"small-vs-test": "small"}


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file as dictionaries; a clear error if the file is missing."""
    if not path.is_file():
        raise SystemExit(f"error: {path} not found (is it an experiment's output folder?)")
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def summary(folder: Path, rollout_dead_ends: bool) -> dict[tuple[str, int], dict[str, str]]:
    """`summary.csv` rows of one dead-end variant, keyed by (planner, rollouts), in file order."""
    want = str(rollout_dead_ends)
    return {
        (r["planner"], int(r["rollouts"])): r
        for r in read_csv(folder / "summary.csv")
        if r["rollout_dead_ends"] == want
    }


def _num(text: str) -> float | None:
    if text in ("", "nan"):
        return None
    value = float(text)
    return None if math.isnan(value) else value


def _signed(value: float, digits: int = 1) -> str:
    """A number with a typographic minus sign, as results.md writes them."""
    return f"{value:.{digits}f}".replace("-", "\u2212")


def steps_text(row: dict[str, str]) -> str:
    mean, sd = _num(row["mean_steps"]), _num(row["sd_steps"])
    return "–" if mean is None or sd is None else f"{mean:.1f} ± {sd:.1f}"


def dead_ends_text(row: dict[str, str]) -> str:
    truncated = int(row["truncated"])
    tail = f" ({truncated} hit the horizon)" if truncated else ""
    return f"{row['dead_ends']}{tail}"


def percent(row: dict[str, str]) -> str:
    return f"{100 * float(row['success_rate']):.0f} %"


def planning_table(folder: Path, other: Path | None, rollout_dead_ends: bool) -> list[str]:
    rows = summary(folder, rollout_dead_ends)
    others = summary(other, rollout_dead_ends) if other else {}
    head = "| planner | N | success | dead ends | steps (successful) | mean return | CPU ms/dec |"
    rule = "| --- | --- | --- | --- | --- | --- | --- |"
    if other:
        head += " random ties: success | steps |"
        rule += " --- | --- |"
    lines = [head, rule]
    for key, r in rows.items():
        cpu = 1000 * float(r["cpu_seconds_per_decision"])
        line = (
            f"| {r['label']} | {r['rollouts']} | {percent(r)} | {dead_ends_text(r)} | "
            f"{steps_text(r)} | {_signed(float(r['mean_return']))} | {cpu:.2f} |"
        )
        if other:
            o = others.get(key)
            line += f" {percent(o)} | {steps_text(o)} |" if o else " | |"
        lines.append(line)
    return lines


def chi_summary(folder: Path) -> dict[tuple[str, str], tuple[dict[str, str], dict[str, str], str]]:
    """Per (fit, features): the smallest λ's chi.csv row, the lowest χ_test's row, the length."""
    by_fit: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in read_csv(folder / "chi.csv"):
        by_fit.setdefault((r["fit"], r["features"]), []).append(r)
    lengths = {(r["fit"], r["features"]): r["n_features"] for r in read_csv(folder / "fits.csv")}
    out = {}
    for key, rows in by_fit.items():
        rows.sort(key=lambda r: float(r["lambda"]))
        tested = [r for r in rows if _num(r["chi_test"]) is not None] or rows
        best = min(tested, key=lambda r: _num(r["chi_test"]) or math.inf)
        out[key] = (rows[0], best, lengths.get(key, ""))
    return out


def _g3(text: str) -> str:
    value = _num(text)
    return "" if value is None else f"{value:#.3g}"


def _best(row: dict[str, str]) -> str:
    return f"{_g3(row['chi_test'])} ({float(row['lambda']):g})"


def chi_table(folder: Path, other: Path | None) -> list[str]:
    ours = chi_summary(folder)
    theirs = chi_summary(other) if other else {}
    head = (
        "| training set | test set | features | columns | χ_train (λ = 1e-6) | χ_test (λ = 1e-6)"
        " | lowest χ_test (its λ) | noise floor of the test targets |"
    )
    rule = "| --- | --- | --- | --- | --- | --- | --- | --- |"
    if other:
        head += " random ties: lowest χ_test (its λ) |"
        rule += " --- |"
    lines = [head, rule]
    for (fit, features), (low, best, length) in ours.items():
        floor = _num(low["chi_floor"])
        line = (
            f"| {TRAIN_SETS.get(fit, fit)} | {TEST_SETS.get(fit, '')} | {features} | {length} | "
            f"{_g3(low['chi_train'])} | {_g3(low['chi_test'])} | {_best(best)} | "
            f"{'' if floor is None else f'{floor:#.2g}'} |"
        )
        if other:
            o = theirs.get((fit, features))
            line += f" {_best(o[1])} |" if o else " |"
        lines.append(line)
    return lines


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + Z95**2 / n
    centre = (p + Z95**2 / (2 * n)) / denom
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _flag(beyond: bool, differs: bool) -> str:
    return ", ".join(w for w, on in (("beyond", beyond), ("differs", differs)) if on) or "–"


def success_cell(new: dict[str, str], old: dict[str, str]) -> tuple[str, str, bool]:
    n_new, n_old = int(new["runs"]), int(old["runs"])
    s_new, s_old = int(new["successes"]), int(old["successes"])
    lo, hi = wilson(s_old, n_old)
    p_new, p_old = s_new / n_new, s_old / n_old
    beyond = not lo <= p_new <= hi
    pooled = (s_new + s_old) / (n_new + n_old)
    se = math.sqrt(pooled * (1 - pooled) * (1 / n_new + 1 / n_old))
    differs = se > 0 and abs(p_new - p_old) / se > Z95
    text = f"{100 * p_new:.0f} % / {100 * p_old:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
    return text, _flag(beyond, differs), beyond


def steps_cell(new: dict[str, str], old: dict[str, str]) -> tuple[str, str, bool]:
    m_new, sd_new = _num(new["mean_steps"]), _num(new["sd_steps"])
    m_old, sd_old = _num(old["mean_steps"]), _num(old["sd_steps"])
    n_new, n_old = int(new["successes"]), int(old["successes"])
    if m_new is None or m_old is None or sd_new is None or sd_old is None or not n_old:
        return f"{steps_text(new)} / {steps_text(old)}", "–", False
    half = Z95 * sd_old / math.sqrt(n_old)
    beyond = abs(m_new - m_old) > half
    se = math.sqrt(sd_new**2 / max(n_new, 1) + sd_old**2 / n_old)
    differs = se > 0 and abs(m_new - m_old) / se > Z95
    text = f"{m_new:.1f} / {m_old:.1f} ± {half:.1f}"
    return text, _flag(beyond, differs), beyond


def compare_table(new: Path, old: Path, rollout_dead_ends: bool) -> list[str]:
    ours, theirs = summary(new, rollout_dead_ends), summary(old, rollout_dead_ends)
    lines = [
        "| planner | N | success new / old [old's 95 % CI] | | steps new / old ± 1.96 sd/√n | |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    beyond_success = beyond_steps = 0
    for key, r in ours.items():
        o = theirs.get(key)
        if o is None:
            continue
        s_text, s_flag, s_beyond = success_cell(r, o)
        t_text, t_flag, t_beyond = steps_cell(r, o)
        beyond_success += s_beyond
        beyond_steps += t_beyond
        lines.append(f"| {r['label']} | {key[1]} | {s_text} | {s_flag} | {t_text} | {t_flag} |")
    lines.append("")
    lines.append(
        f"{len(lines) - 3} settings: success beyond the old CI in {beyond_success}, "
        f"steps beyond it in {beyond_steps}."
    )
    return lines


def compare_chi_table(new: Path, old: Path) -> list[str]:
    ours, theirs = chi_summary(new), chi_summary(old)
    lines = [
        "| fit | features | lowest χ_test (its λ), new | old | new − old |",
        "| --- | --- | --- | --- | --- |",
    ]
    for key, (_, best, _) in ours.items():
        o = theirs.get(key)
        if o is None:
            continue
        a, b = _num(best["chi_test"]), _num(o[1]["chi_test"])
        diff = "" if a is None or b is None else f"{a - b:+.3g}".replace("-", "\u2212")
        lines.append(f"| {key[0]} | {key[1]} | {_best(best)} | {_best(o[1])} | {diff} |")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("planning", help="the planning table of a summary.csv")
    p.add_argument("folder", type=Path)
    p.add_argument("--other", type=Path, help="a second run: its success and steps columns")
    p.add_argument("--rollout-dead-ends", action="store_true", help="the dead-end variant")
    c = sub.add_parser("chi", help="the χ table of a chi.csv and fits.csv")
    c.add_argument("folder", type=Path)
    c.add_argument("--other", type=Path, help="a second run: its lowest χ_test column")
    m = sub.add_parser("compare", help="a rerun's planning figures against a previous run's")
    m.add_argument("new", type=Path)
    m.add_argument("old", type=Path)
    m.add_argument("--rollout-dead-ends", action="store_true", help="the dead-end variant")
    x = sub.add_parser("compare-chi", help="a rerun's lowest χ_test against a previous run's")
    x.add_argument("new", type=Path)
    x.add_argument("old", type=Path)
    args = parser.parse_args(argv)
    if args.what == "planning":
        lines = planning_table(args.folder, args.other, args.rollout_dead_ends)
    elif args.what == "chi":
        lines = chi_table(args.folder, args.other)
    elif args.what == "compare":
        lines = compare_table(args.new, args.old, args.rollout_dead_ends)
    else:
        lines = compare_chi_table(args.new, args.old)
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
