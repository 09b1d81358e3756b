"""Learning speed: fitting FF2A with 5-fold CV over 7 λ, and batched ridge-F / Q evaluation.

    python benchmarks/bench_learn.py            # full run (well under a minute)
    python benchmarks/bench_learn.py --quick    # smaller baselines
    python benchmarks/bench_learn.py --json out.json

Measured in one run so that the ratios compare like with like on a noisy machine:

- **fit**: FF2A on data of the thesis's size (section 4.7: 500 states, about 1,500
  state-action pairs, about 6,600 features), from dataset records to the chosen model:
  fact/action lists, the sparse design matrix, 5-fold cross validation over the 7 default
  λ values, the χ table and the final fit. Synthetic records with the toolbox data's shape
  (about 12 facts per state out of 114, 3 actions per state) stand in for the thesis's
  file. Baseline: the same CV solving each (fold, λ) system directly with a Cholesky
  factorisation of the dual system (35 factorisations instead of 6 eigendecompositions).
  Target (issue 5): under 2 s. The fit is timed twice: in this process (BLAS with its
  default thread count) and in a subprocess with ``OPENBLAS_NUM_THREADS=1``: on a shared,
  oversubscribed machine a multi-threaded BLAS is several times *slower* for matrices of a
  few hundred rows (its threads wait for cores), so both figures are reported.
- **evaluation**: ridge-F on batches of real toolbox states (from mc episodes), states per
  second, for B = 1,000 and 10,000. Baseline: the straightforward path through the
  dataset code (each state's facts as text, encoded with the model's fact list, one sparse
  product). Target: at least 100,000 states/s.
- **Q evaluation**: ridge-FA and ridge-FxA, V̂ = max over the applicable actions of Q̂, as
  the planner asks for it, on the same states. Baseline: one design row per (state,
  applicable action) through the dataset code, one sparse product, a max per state.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.learn.dataset import ActionRecord, Dataset, StateRecord, state_facts
from relplan.learn.features import FeatureKind, FeatureSpace
from relplan.learn.heuristic import RidgeHeuristic
from relplan.learn.ridge import DEFAULT_LAMBDAS, fold_ids
from relplan.learn.train import fit_model
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.sim import make_simulator
from relplan.sim.batch import BatchState

DOMAINS = Path(__file__).resolve().parents[1] / "domains"
TARGET_FIT_S = 2.0
TARGET_STATES_PER_S = 100_000


def thesis_size_records(
    n_states: int = 500, n_facts: int = 114, n_actions: int = 30, seed: int = 0
) -> list[StateRecord]:
    """Synthetic records shaped like the toolbox data: ~12 of ``n_facts`` facts per state
    (FF2A columns: 114 + 114·113/2 + 30 = 6,585), 3 actions each, returns ~ linear + noise."""
    rng = np.random.default_rng(seed)
    facts = [f"(p{i} A B)" for i in range(n_facts)]
    actions = [f"act{j} A B" for j in range(n_actions)]
    w = rng.normal(scale=3.0, size=n_facts)
    wa = rng.normal(scale=3.0, size=n_actions)
    records = []
    for s in range(n_states):
        ids = rng.choice(n_facts, size=rng.integers(8, 17), replace=False)
        base = 80 + float(w[ids].sum())
        acts = []
        for a in rng.choice(n_actions, size=3, replace=False):
            y = base + float(wa[a]) + float(rng.normal())
            acts.append(ActionRecord(action=actions[a], best=y, mean=y - 5, rollouts=80))
        records.append(
            StateRecord(
                domain="bench", domain_hash="bench", episode=s // 14, step=s % 14,
                facts=[facts[i] for i in ids], actions=acts,
            )
        )  # fmt: skip
    return records


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def cholesky_cv(ds: Dataset, kind: FeatureKind, k: int = 5) -> np.ndarray:
    """The baseline: the same CV with one dual Cholesky solve per (fold, λ)."""
    space = FeatureSpace.from_records(kind, ds.records)
    d = space.design(ds.records)
    X, y = d.X.tocsr(), d.y
    folds = fold_ids(d.groups, k, np.random.default_rng(0))
    sse = np.zeros(len(DEFAULT_LAMBDAS))
    for f in range(k):
        tr, te = np.flatnonzero(folds != f), np.flatnonzero(folds == f)
        Xt = X[tr]
        xm = np.asarray(Xt.mean(axis=0)).ravel()
        K = (Xt @ Xt.T).toarray()
        r = K.mean(axis=1)
        Kc = K - r[:, None] - r[None, :] + r.mean()
        yc = y[tr] - y[tr].mean()
        for li, lam in enumerate(DEFAULT_LAMBDAS):
            alpha = sla.cho_solve(sla.cho_factor(Kc + lam * np.eye(len(tr))), yc)
            beta = np.asarray(Xt.T @ alpha).ravel() - xm * alpha.sum()
            pred = np.asarray(X[te] @ beta).ravel() + y[tr].mean() - xm @ beta
            sse[li] += float(np.sum((y[te] - pred) ** 2))
    return sse / len(y)


def fit_seconds_single_thread(repeats: int) -> float:
    """The FF2A fit timed in a subprocess whose BLAS runs one thread."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    here = str(Path(__file__).parent)
    code = (
        f"import sys; sys.path.insert(0, {here!r})\n"
        "from bench_learn import _time_fit\n"
        f"print(_time_fit({repeats}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return float(out.stdout.strip().splitlines()[-1])


def _time_fit(repeats: int) -> float:
    ds = Dataset(path="<synthetic>", records=thesis_size_records())
    fit_model(ds, FeatureKind.FF2A)  # warm-up
    return best_of(lambda: fit_model(ds, FeatureKind.FF2A), repeats)


def bench_fit(quick: bool) -> dict:
    records = thesis_size_records()
    ds = Dataset(path="<synthetic>", records=records)
    space = FeatureSpace.from_records(FeatureKind.FF2A, records)
    result = fit_model(ds, FeatureKind.FF2A)  # warm-up (imports, BLAS threads)
    seconds = best_of(lambda: fit_model(ds, FeatureKind.FF2A), 1 if quick else 3)
    single = fit_seconds_single_thread(1 if quick else 3)
    base = best_of(lambda: cholesky_cv(ds, FeatureKind.FF2A), 1)
    return {
        "what": "fit FF2A, 5-fold CV over 7 λ",
        "states": len(records),
        "pairs": ds.n_pairs,
        "features": space.n_features,
        "solver": result.fit.solver,
        "seconds": seconds,
        "baseline_cholesky_cv_seconds": base,
        "speedup": base / seconds,
        "seconds_single_thread_blas": single,
        "target_seconds": TARGET_FIT_S,
        "meets_target": min(seconds, single) < TARGET_FIT_S,
    }


def toolbox_states(n: int) -> tuple[object, BatchState]:
    task = ground(load_file(DOMAINS / "toolbox.rules").domain, 10**6)
    planner = MCPlanner(task, MCOptions(rollouts=20))
    states, ep = [], 0
    while len(states) < 400:
        res = run_episode(task, planner, seed=1, episode=ep, explore=0.3, keep_records=True)
        states += [r.state for r in res.records]
        ep += 1
    bs = BatchState.from_states(task, states)
    return task, bs.take(np.arange(n) % len(bs))


def text_records(task, bs: BatchState, m: int) -> list[StateRecord]:  # noqa: ANN001
    """The baselines' path: the first ``m`` states as dataset records (facts as text)."""
    return [
        StateRecord(
            domain="t", domain_hash="t", episode=0, step=0,
            facts=state_facts(task, bs.state(b)),
        )
        for b in range(m)
    ]  # fmt: skip


def bench_eval(quick: bool, task, big: BatchState) -> list[dict]:  # noqa: ANN001
    rows = []
    # a model on real toolbox data (values do not matter for speed, the mapping does)
    recs = []
    for b in range(400):
        s = big.state(b)
        recs.append(
            StateRecord(
                domain=task.name, domain_hash=task.domain_hash, episode=0, step=b,
                facts=state_facts(task, s),
                actions=[ActionRecord(action="WAIT", best=float(b % 17), mean=0.0, rollouts=1)],
            )
        )  # fmt: skip
    model = fit_model(Dataset(path="<toolbox>", records=recs), FeatureKind.F).model
    h = RidgeHeuristic(model, task)
    sim = make_simulator(task)
    for n in (1_000, 10_000):
        bs = big.take(np.arange(n))
        app = sim.applicable(bs)
        h.state_values(bs, app)
        reps = max(3, 200_000 // n)
        sec = best_of(
            lambda bs=bs, app=app, reps=reps: [h.state_values(bs, app) for _ in range(reps)], 3
        )
        rate = n * reps / sec
        m = min(n, 300 if quick else 1_000)

        def naive(m: int = m, bs: BatchState = bs) -> np.ndarray:
            rs = text_records(task, bs, m)
            return model.space.encode_states(rs) @ model.coef + model.intercept

        base_rate = m / best_of(naive, 1)
        # the two paths agree
        ref = naive()
        assert np.allclose(h.state_values(bs.take(np.arange(m)), app[:m]), ref)
        rows.append(
            {
                "what": f"ridge-F evaluation, B = {n}",
                "states_per_second": rate,
                "baseline_states_per_second": base_rate,
                "speedup": rate / base_rate,
                "target_states_per_second": TARGET_STATES_PER_S,
                "meets_target": rate >= TARGET_STATES_PER_S,
            }
        )
    return rows


def bench_eval_q(quick: bool, task, big: BatchState) -> list[dict]:  # noqa: ANN001
    rows = []
    sim = make_simulator(task)
    app_all = sim.applicable(big)
    recs = []
    for b in range(400):
        acts = [task.decisions[d].name for d in np.flatnonzero(app_all[b])]
        recs.append(
            StateRecord(
                domain=task.name, domain_hash=task.domain_hash, episode=0, step=b,
                facts=state_facts(task, big.state(b)),
                actions=[
                    ActionRecord(action=a, best=float((b + 3 * i) % 17), mean=0.0, rollouts=1)
                    for i, a in enumerate(acts)
                ],
            )
        )  # fmt: skip
    ds = Dataset(path="<toolbox>", records=recs)
    for kind in (FeatureKind.FA, FeatureKind.FxA):
        model = fit_model(ds, kind, lam=1.0).model
        h = RidgeHeuristic(model, task)
        for n in (1_000, 10_000):
            bs = big.take(np.arange(n))
            app = app_all[:n]
            h.state_values(bs, app)
            reps = max(3, 100_000 // n)
            sec = best_of(
                lambda h=h, bs=bs, app=app, reps=reps: [
                    h.state_values(bs, app) for _ in range(reps)
                ],
                3,
            )
            rate = n * reps / sec
            m = min(n, 200 if quick else 500)

            def naive(
                m: int = m,
                bs: BatchState = bs,
                app: np.ndarray = app,
                model=model,  # noqa: ANN001
            ) -> np.ndarray:
                rs = text_records(task, bs, m)
                pairs = [
                    (b, task.decisions[d].name) for b in range(m) for d in np.flatnonzero(app[b])
                ]
                q = model.space.state_action_rows(rs, pairs) @ model.coef + model.intercept
                out = np.full(m, -np.inf)
                np.maximum.at(out, np.array([b for b, _ in pairs]), q)
                return out

            base_rate = m / best_of(naive, 1)
            assert np.allclose(h.state_values(bs.take(np.arange(m)), app[:m]), naive())
            rows.append(
                {
                    "what": f"ridge-{kind.value} evaluation (max over actions), B = {n}",
                    "states_per_second": rate,
                    "baseline_states_per_second": base_rate,
                    "speedup": rate / base_rate,
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, smaller baselines")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args()
    fit = bench_fit(args.quick)
    print(
        f"fit FF2A: {fit['states']} states, {fit['pairs']} pairs, {fit['features']} features "
        f"({fit['solver']}), 5-fold CV x 7 λ: {fit['seconds']:.2f} s, "
        f"{fit['seconds_single_thread_blas']:.2f} s with single-threaded BLAS "
        f"(target < {TARGET_FIT_S:g} s: {'ok' if fit['meets_target'] else 'MISSED'}); "
        f"Cholesky-per-λ baseline {fit['baseline_cholesky_cv_seconds']:.2f} s, "
        f"speedup {fit['speedup']:.1f}x"
    )
    task, big = toolbox_states(10_000)  # real toolbox states, shared by both evaluations
    evals = bench_eval(args.quick, task, big)
    for r in evals:
        print(
            f"{r['what']}: {r['states_per_second']:,.0f} states/s "
            f"(target >= {TARGET_STATES_PER_S:,}: {'ok' if r['meets_target'] else 'MISSED'}); "
            f"text-encoding baseline {r['baseline_states_per_second']:,.0f} states/s, "
            f"speedup {r['speedup']:.0f}x"
        )
    q_evals = bench_eval_q(args.quick, task, big)
    for r in q_evals:
        print(
            f"{r['what']}: {r['states_per_second']:,.0f} states/s; per-pair text-encoding "
            f"baseline {r['baseline_states_per_second']:,.0f} states/s, "
            f"speedup {r['speedup']:.0f}x"
        )
    if args.json:
        doc = {"fit": fit, "evaluation": evals, "q_evaluation": q_evals}
        args.json.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
