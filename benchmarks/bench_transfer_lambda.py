"""Does choosing λ by cross validation over episodes overfit a lifted model?

    python benchmarks/bench_transfer_lambda.py           # delivery, the default planner's data
    python benchmarks/bench_transfer_lambda.py --data FILE.jsonl --holdout 3x8x4

Fits ridge on WL features (``fit_model``, as ``relplan fit --features WL``) on a transfer
training set without one instance (``--holdout``, the records' ``instance``), and prints
for every λ of the grid χ on the training rows, the CV's χ (folds of whole episodes) and χ
on the held-out instance: the λ the CV chose should be near the best held-out one. Writes
``lambda-holdout-<data>.json`` and ``.md`` next to the data (``--out``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from relplan.learn.dataset import Dataset, read_dataset
from relplan.learn.features import FeatureKind
from relplan.learn.train import fit_model

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results-data" / "transfer" / "train-delivery-train-thts.jsonl"


def split(ds: Dataset, holdout: str) -> tuple[Dataset, Dataset]:
    train = [r for r in ds.records if r.instance != holdout]
    test = [r for r in ds.records if r.instance == holdout]
    if not test or not train:
        names = sorted({str(r.instance) for r in ds.records})
        raise SystemExit(f"--holdout {holdout}: not one of the data's instances {names}")
    return (
        Dataset(path=f"{ds.path} without {holdout}", records=train),
        Dataset(path=f"{ds.path}: {holdout}", records=test),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=DATA)
    p.add_argument("--holdout", default="3x8x4", help="the instance left out and tested on")
    p.add_argument("--kind", default="WL")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="default: the data's folder")
    args = p.parse_args(argv)
    ds = read_dataset(args.data)
    train, test = split(ds, args.holdout)
    res = fit_model(train, FeatureKind(args.kind), test=test, seed=args.seed)
    rows = [
        {"lambda": r.lam, "chi_train": r.chi_train, "chi_cv": r.chi_cv, "chi_test": r.chi_test}
        for r in res.fit.rows
    ]
    best = min(rows, key=lambda r: r["chi_test"])
    result = {
        "data": args.data.name,
        "holdout": args.holdout,
        "kind": args.kind,
        "train_rows": int(res.train.X.shape[0]),
        "test_rows": int(res.test.X.shape[0]) if res.test is not None else 0,
        "columns": res.model.meta.n_features,
        "chosen_lambda": res.fit.lam,
        "best_test_lambda": best["lambda"],
        "rows": rows,
    }
    lines = [
        f"{args.kind} on {args.data.name} without {args.holdout} "
        f"({result['train_rows']} rows, {result['columns']} columns), tested on {args.holdout} "
        f"({result['test_rows']} rows); CV chose λ = {res.fit.lam:g}",
        "",
        "| λ | χ train | χ CV (episodes) | χ held-out |",
        "| --- | --- | --- | --- |",
    ]
    for r in rows:
        mark = " (CV's)" if r["lambda"] == res.fit.lam else ""
        lines.append(
            f"| {r['lambda']:g}{mark} | {r['chi_train']:.3f} | {r['chi_cv']:.3f} | "
            f"{r['chi_test']:.3f} |"
        )
    out = args.out or args.data.parent
    stem = f"lambda-holdout-{args.data.stem}-{args.holdout}"
    (out / f"{stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
