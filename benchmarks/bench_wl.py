"""relplan's lifted WL features next to the anchor, ``wlplan`` (WL-GOOSE's package), in one run.

    pip install wlplan                          # the anchor (not a relplan dependency)
    python benchmarks/bench_wl.py               # toolbox family: train 3x3..4x4, test 4x5
    python benchmarks/bench_wl.py --family delivery
    python benchmarks/bench_wl.py --json out.json

Both sides see the same states and the same information: the state's facts (a running
activity is a fact of its activity's predicate, its end a ``Terminate_A`` predicate), the
last decision (a ``decision_RULE`` predicate over its arguments), the instance's static
facts and its goal; both run 2 WL iterations on WL-GOOSE's instance learning graph
(relplan: :mod:`relplan.learn.state_graph`; wlplan: ``graph_representation="ilg"``).

**Why not through PDDL.** ``relplan export-pddl`` writes these domains as PDDL 2.1 durative
actions (``--flavor strips`` refuses domains with activities), and ``wlplan``'s PDDL front
end (the ``pddl`` package, 0.4) rejects the file at ``(:requirements :durative-actions
...``. So the benchmark builds wlplan's ``Domain``, ``Problem`` and ``State`` objects
directly through its Python API from the grounded task, which is what its PDDL front end
would produce for a classical domain with the same predicates.

Measured:

- **states per second** of feature extraction on a batch of engine states of the test
  instance: relplan's batched path as the ``ridge-WL`` heuristic runs it (engine rows ->
  graphs -> colours -> column ids), and wlplan's ``embed`` on a dataset of its states
  (C++), with and without converting relplan's states to wlplan ``State`` objects;
- **χ** of ridge fits (relplan's ridge, λ by 5-fold CV, unreached rows left out) on each
  side's features, on the same training and test split (training instances / held-out
  bigger instance), from the transfer benchmark's training data
  (``benchmarks/bench_transfer.py``, or collected here if it is missing).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_transfer import FAMILIES, cpu_name, label, task_of  # noqa: E402

from relplan.ground.task import GroundTask  # noqa: E402
from relplan.learn.dataset import StateRecord, read_dataset  # noqa: E402
from relplan.learn.features import value_rows  # noqa: E402
from relplan.learn.lifted import (  # noqa: E402
    DEFAULT_ITERATIONS,
    WL_HASHES,
    LiftedSpace,
)
from relplan.learn.ridge import chi, fit_ridge, predict  # noqa: E402
from relplan.learn.state_graph import TaskGraphs, parse_atom, parse_decision  # noqa: E402
from relplan.plan.protocol import make_simulator_for, uniform_choice  # noqa: E402
from relplan.sim.batch import BatchState  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


def wl_name(pred: str) -> str:
    return pred.replace(" ", "_")


class WlplanSide:
    """wlplan's Domain / Problem / State objects for relplan tasks and records."""

    def __init__(self, tasks: list[GroundTask]):
        from wlplan.planning import Domain, Predicate

        arity: dict[str, int] = {}
        for t in tasks:
            for f in (*t.facts, *t.static_facts):
                p, a = parse_atom(f)
                arity[wl_name(p)] = len(a)
            for d in t.decisions:
                r, a = parse_decision(d.name)
                arity[f"decision_{r}"] = len(a)
        self.predicates = {n: Predicate(n, k) for n, k in sorted(arity.items())}
        self.domain = Domain(
            name="relplan",
            predicates=list(self.predicates.values()),
            functions=[],
            schemata=[],
            constant_objects=[],
        )

    def atom(self, text: str):
        from wlplan.planning import Atom

        if text.startswith("decision("):
            r, a = parse_decision(text[len("decision(") : text.rfind(")")])
            return Atom(self.predicates[f"decision_{r}"], list(a))
        p, a = parse_atom(text)
        return Atom(self.predicates[wl_name(p)], list(a))

    def problem(self, objects: list[str], goal: list[str], static: list[str]):
        from wlplan.planning import Problem

        pos = [self.atom(g) for g in goal if not g.endswith("!")]
        neg = [self.atom(g.rstrip("!")) for g in goal if g.endswith("!")]
        return Problem(self.domain, objects, [self.atom(s) for s in static], [], [], pos, neg, [])

    def state(self, facts: list[str]):
        from wlplan.planning import State

        return State([self.atom(f) for f in facts])

    def dataset(self, groups: list[tuple[object, list[object]]]):
        from wlplan.data import DomainDataset, ProblemDataset

        return DomainDataset(self.domain, [ProblemDataset(p, s) for p, s in groups])


def record_objects(r: StateRecord) -> list[str]:
    seen: dict[str, None] = {}
    for f in (*r.facts, *(r.goal or ()), *(r.static or ())):
        if f.startswith("decision("):
            args = parse_decision(f[len("decision(") : f.rfind(")")])[1]
        else:
            args = parse_atom(f)[1]
        for a in args:
            seen.setdefault(a, None)
    return list(seen)


def wlplan_features(side: WlplanSide, records: list[StateRecord], fg, collect: bool):
    """One wlplan dataset per instance (records grouped, order kept)."""
    by_instance: dict[str, list[int]] = {}
    for i, r in enumerate(records):
        by_instance.setdefault(r.domain_hash, []).append(i)
    groups, order = [], []
    for idx in by_instance.values():
        objs: dict[str, None] = {}
        for i in idx:
            for o in record_objects(records[i]):
                objs.setdefault(o, None)
        r0 = records[idx[0]]
        prob = side.problem(list(objs), r0.goal or [], r0.static or [])
        groups.append((prob, [side.state(records[i].facts) for i in idx]))
        order += idx
    ds = side.dataset(groups)
    if collect:
        fg.collect(ds)
    X = np.asarray(fg.embed(ds), dtype=np.float64)
    out = np.zeros_like(X)
    out[np.asarray(order)] = X
    return out


def engine_states(task: GroundTask, n: int, steps: int, seed: int) -> BatchState:
    sim = make_simulator_for(task, "fast")
    rng = np.random.default_rng(seed)
    bs = sim.reset(n, rng)
    seen = []
    for _ in range(steps):
        sim.step(bs, uniform_choice(sim.applicable(bs), rng), rng)
        seen.append(bs.copy())
    allbs = BatchState(*(np.concatenate([getattr(s, f) for s in seen]) for f in FIELDS))
    return allbs.take(np.flatnonzero(~allbs.done))


def best_of(fn, repeat: int) -> float:
    """The least CPU time (``time.process_time``: this process's threads, user + system)
    of ``repeat`` calls: wall time is unreliable on the shared machine."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def fit_chi(Xtr, ytr, Xte, yte, seed: int) -> dict:
    fit = fit_ridge(Xtr, ytr, rng=np.random.default_rng(seed))
    return {
        "lambda": fit.lam,
        "chi_train": chi(ytr, predict(Xtr, fit.coef, fit.intercept), fit.sigma2),
        "chi_cv": fit.row(fit.lam).chi_cv,
        "chi_test": chi(yte, predict(Xte, fit.coef, fit.intercept), fit.sigma2),
        "columns": int(Xtr.shape[1]),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", choices=sorted(FAMILIES), default="toolbox")
    p.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS)
    p.add_argument("--states", type=int, default=400, help="random walks for the speed batch")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--data", type=Path, default=None, help="training data (default: transfer's)")
    args = p.parse_args(argv)
    try:
        import wlplan
        from wlplan.feature_generator import init_feature_generator
    except ImportError:
        print("wlplan is not installed: pip install wlplan (the anchor of this benchmark)")
        return 1
    module, train_sizes, _, _ = FAMILIES[args.family]
    data = args.data or ROOT / "docs" / "results-data" / "transfer" / f"train-{args.family}.jsonl"
    ds = read_dataset(data)
    held = label(train_sizes[-1])  # the largest training instance is the test split
    records = ds.records
    test_idx = [i for i, r in enumerate(records) if r.instance == held]
    train_idx = [i for i, r in enumerate(records) if r.instance != held]
    if not test_idx:
        raise SystemExit(f"{data}: no records of instance {held}")
    train = [records[i] for i in train_idx]
    test = [records[i] for i in test_idx]
    tr_keep, _ = value_rows(train, drop_unreached=True)
    te_keep, _ = value_rows(test, drop_unreached=True)
    ytr = np.array([train[i].value() for i in tr_keep])
    yte = np.array([test[i].value() for i in te_keep])
    tasks = [task_of(module, s) for s in train_sizes]
    result: dict = {
        "family": args.family,
        "cpu": cpu_name(),
        "wlplan": wlplan.__version__.__version__
        if hasattr(wlplan.__version__, "__version__")
        else str(wlplan.__version__),
        "iterations": args.iterations,
        "load_at_start": os.getloadavg()[0],
        "train": f"{len(tr_keep)} states of {', '.join(label(s) for s in train_sizes[:-1])}",
        "test": f"{len(te_keep)} states of {held}",
    }
    # -- χ on the same split --------------------------------------------------------------
    spaces = {
        h: LiftedSpace.from_records("WL", [train[i] for i in tr_keep], args.iterations, h)
        for h in WL_HASHES
    }
    chis = {
        f"relplan WL ({h} hash)": fit_chi(
            sp.encode_records([train[i] for i in tr_keep]),
            ytr,
            sp.encode_records([test[i] for i in te_keep]),
            yte,
            args.seed,
        )
        for h, sp in spaces.items()
    }
    side = WlplanSide(tasks)
    for multiset in (False, True):
        fg = init_feature_generator(
            "wl", side.domain, "ilg", args.iterations, "none", multiset_hash=multiset
        )
        Xtr = wlplan_features(side, [train[i] for i in tr_keep], fg, collect=True)
        Xte = wlplan_features(side, [test[i] for i in te_keep], fg, collect=False)
        name = f"wlplan wl ({'multiset' if multiset else 'set'} hash)"
        chis[name] = fit_chi(Xtr, ytr, Xte, yte, args.seed)
    result["chi"] = chis
    # -- states per second on engine states of the test instance ----------------------------
    task = tasks[-1]
    bs = engine_states(task, args.states, 10, args.seed)
    n = len(bs)
    graphs = TaskGraphs(task)
    repeat = 5
    t_hash = {
        h: best_of(lambda sp=sp: sp.columns(graphs.batch(bs)), repeat) for h, sp in spaces.items()
    }
    from relplan.learn.dataset import state_facts

    facts = [state_facts(task, bs.state(b)) for b in range(n)]
    prob = side.problem(
        list(task.objects),
        [task.facts[f] for f in task.goal.pos] + [task.facts[f] + "!" for f in task.goal.neg],
        list(task.static_facts),
    )
    fg = init_feature_generator("wl", side.domain, "ilg", args.iterations, "none", True)
    fg.collect(side.dataset([(prob, [side.state(f) for f in facts[:200]])]))
    states = [side.state(f) for f in facts]
    t_convert = best_of(lambda: [side.state(f) for f in facts], repeat)
    ds_w = side.dataset([(prob, states)])
    t_embed = best_of(lambda: fg.embed(ds_w), repeat)
    result["load_after"] = os.getloadavg()[0]
    result["speed"] = {
        "states": n,
        **{f"relplan WL, {h} hash (engine rows -> columns)": n / t for h, t in t_hash.items()},
        "wlplan embed (dataset of State objects)": n / t_embed,
        "wlplan convert + embed": n / (t_embed + t_convert),
        **{f"ratio relplan {h} hash / wlplan embed": t_embed / t for h, t in t_hash.items()},
    }
    print(f"{args.family}: train {result['train']}; test {result['test']}")
    print(f"CPU: {result['cpu']}; wlplan {result['wlplan']}; {args.iterations} iterations")
    print("| features | columns | λ | χ_train | χ_cv | χ_test |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, c in chis.items():
        print(
            f"| {name} | {c['columns']} | {c['lambda']:g} | {c['chi_train']:.3f} | "
            f"{c['chi_cv']:.3f} | {c['chi_test']:.3f} |"
        )
    print(f"speed on {n} engine states of {held} (CPU time, best of {repeat}):")
    for k, v in result["speed"].items():
        if k != "states":
            print(f"  {k}: {v:.1f}x" if k.startswith("ratio") else f"  {k}: {v:,.0f} states/s")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
