"""Lifted features (WL, PC): graphs from engine states and from records agree, colours do
not depend on object names, object order or PYTHONHASHSEED, models transfer and refuse
other domains."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import relplan
from relplan.gen import toolbox_family as tf
from relplan.ground.task import GroundTask
from relplan.learn.dataset import Dataset, make_record
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.lifted import LiftedSpace, wl_colours
from relplan.learn.lifted_heuristic import LiftedRidgeHeuristic, check_signature
from relplan.learn.model import RidgeModel, load_model, save_model
from relplan.learn.state_graph import TaskGraphs, graphs_from_records
from relplan.learn.train import episode_groups, fit_model
from relplan.plan.protocol import make_simulator_for, uniform_choice
from relplan.sim.batch import BatchState

ROOT = Path(__file__).resolve().parents[2]
FIELDS = ("facts", "timers", "time", "steps", "last", "success", "dead_end", "truncated")


def ground_text(text: str) -> GroundTask:
    return relplan.ground(relplan.load_text(text).domain)


def toolbox(agents: int, objects: int) -> GroundTask:
    return ground_text(tf.whole_text(agents, objects))


def random_states(task: GroundTask, n: int = 40, steps: int = 12, seed: int = 0) -> BatchState:
    """States of random walks (every step's batch, concatenated), with running activities."""
    sim = make_simulator_for(task, "fast")
    rng = np.random.default_rng(seed)
    bs = sim.reset(n, rng)
    seen = []
    for _ in range(steps):
        sim.step(bs, uniform_choice(sim.applicable(bs), rng), rng)
        seen.append(bs.copy())
    return BatchState(*(np.concatenate([getattr(s, f) for s in seen]) for f in FIELDS))


def records_of(task: GroundTask, bs: BatchState, values: np.ndarray | None = None):
    """Records of the rows of ``bs``, with one action whose best return is ``values[b]``."""
    out = []
    for b in range(len(bs)):
        acts = [] if values is None else [(0, float(values[b]), float(values[b]), 1)]
        out.append(
            make_record(
                task,
                bs.state(b),
                episode=b,
                step=0,
                success=False,
                dead_end=False,
                truncated=False,
                actions=acts,
                successes=None if values is None else [1],
            )
        )
    return out


@pytest.mark.parametrize("kind", ["WL", "PC"])
def test_engine_and_record_graphs_give_the_same_counts(kind: str) -> None:
    task = toolbox(3, 4)
    bs = random_states(task)
    assert (bs.timers > 0).any() and (bs.last >= 0).any()  # running activities, decisions
    g_engine = TaskGraphs(task).batch(bs)
    g_records = graphs_from_records(records_of(task, bs))
    space = LiftedSpace.from_graphs(kind, g_records, 2)
    X1 = space.encode(g_engine).toarray()
    X2 = space.encode(g_records).toarray()
    assert space.n_features > 20
    np.testing.assert_array_equal(X1, X2)
    coef = np.random.default_rng(0).normal(size=space.n_features)
    np.testing.assert_allclose(space.predict(g_engine, coef, 1.5), X1 @ coef + 1.5, atol=1e-9)


def _renamed_text(agents: int, objects: int) -> tuple[str, dict[str, str]]:
    """The toolbox text with every object renamed and the objects declared in reverse."""
    text = tf.whole_text(agents, objects)
    arms = [f"A{i}" for i in range(1, agents + 1)]
    longs = ["Handle", *(f"Long{i}" for i in range(1, objects))]
    names = {a: f"robot_{chr(ord('z') - i)}" for i, a in enumerate(arms)}
    names |= {o: f"part{7 * i + 3}" for i, o in enumerate(longs)}
    decl_a = f"  {', '.join(arms)} : agent"
    decl_o = f"  {', '.join(longs)} : object"
    text = text.replace(decl_a, "  " + ", ".join(reversed(arms)) + " : agent")
    text = text.replace(decl_o, "  " + ", ".join(reversed(longs)) + " : object")
    pattern = re.compile(r"\b(" + "|".join(sorted(names, key=len, reverse=True)) + r")\b")
    head, sep, problem = text.partition("problem toolbox_")
    return head + sep + pattern.sub(lambda m: names[m.group(1)], problem), names


def _map_states(src: GroundTask, dst: GroundTask, bs: BatchState, names: dict[str, str]):
    pattern = re.compile(r"\b(" + "|".join(sorted(names, key=len, reverse=True)) + r")\b")

    def rename(text: str) -> str:
        return pattern.sub(lambda m: names[m.group(1)], text)

    fmap = np.array([dst.fact_index[rename(f)] for f in src.facts])
    dmap = np.array([dst.decision_index(rename(d.name)) for d in src.decisions])
    out = BatchState.empty(len(bs), dst.n_facts)
    out.facts[:, fmap] = bs.facts
    out.timers[:, fmap] = bs.timers
    out.time[:], out.steps[:] = bs.time, bs.steps
    out.last[:] = np.where(bs.last >= 0, dmap[np.maximum(bs.last, 0)], -1)
    return out


@pytest.mark.parametrize("kind", [FeatureKind.WL, FeatureKind.PC])
def test_renaming_every_object_gives_the_same_heuristic_values(kind: FeatureKind) -> None:
    task = toolbox(3, 4)
    bs = random_states(task, seed=3)
    values = np.random.default_rng(1).normal(50, 10, len(bs))
    ds = Dataset(path="mem", records=records_of(task, bs, values))
    model = fit_model(ds, kind, lam=1.0).model
    assert model.meta.facts == [] and model.meta.actions == []
    blob = json.dumps(model.meta.model_dump(by_alias=True))
    for name in [*task.objects]:
        assert name not in blob.replace("toolbox_3x4", "")  # no object name anywhere

    text, names = _renamed_text(3, 4)
    other = ground_text(text)
    assert other.domain_hash != task.domain_hash  # another instance...
    assert other.signature.hash == task.signature.hash  # ...of the same domain
    assert other.objects != task.objects
    bs2 = _map_states(task, other, bs, names)
    h1 = LiftedRidgeHeuristic(model, task)
    h2 = LiftedRidgeHeuristic(model, other)
    applicable = np.ones((len(bs), task.n_decisions), dtype=bool)
    v1 = h1.state_values(bs, applicable)
    v2 = h2.state_values(bs2, applicable)
    assert np.std(v1) > 1.0  # the values vary: the check is not vacuous
    np.testing.assert_allclose(v1, v2, atol=1e-9)


def test_colours_do_not_depend_on_python_hash_seed(tmp_path: Path) -> None:
    code = (
        "import relplan, numpy as np\n"
        "from relplan.gen import toolbox_family as tf\n"
        "from relplan.learn.state_graph import TaskGraphs\n"
        "from relplan.learn.lifted import wl_colours\n"
        "t = relplan.ground(relplan.load_text(tf.whole_text(3, 3)).domain)\n"
        "from relplan.sim.batch import BatchState\n"
        "bs = BatchState.empty(1, t.n_facts)\n"
        "for f in ('(free A1)', '(grasped A2 Handle)', '(held Handle)', '(hasscrew A3)'):\n"
        "    bs.facts[0, t.fact_index[f]] = True\n"
        "print(sorted(int(x) for x in wl_colours(TaskGraphs(t).batch(bs), 3)[-1]))\n"
    )
    outs = set()
    for seed in ("1", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        r = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
        outs.add(r.stdout.strip())
    assert len(outs) == 1


def test_wl_refinement_separates_what_counts_cannot() -> None:
    """Iteration 0 counts atoms by predicate; one iteration tells apart an arm that holds
    the part and the screw from two arms holding one each (same predicate counts)."""
    task = toolbox(3, 3)
    idx = task.fact_index
    base = ["(grasped A1 Handle)", "(hasscrew A2)", "(free A2)"]
    same_arm = ["(grasped A1 Handle)", "(hasscrew A1)", "(free A2)"]
    bs = BatchState.empty(2, task.n_facts)
    for row, facts in enumerate((base, same_arm)):
        for f in facts:
            bs.facts[row, idx[f]] = True
    g = TaskGraphs(task).batch(bs)
    c0, c1 = wl_colours(g, 1)
    keep = g.counted()

    def counts(c: np.ndarray, row: int) -> list[int]:
        return sorted(c[keep & (g.graph == row)].tolist())

    assert counts(c0, 0) == counts(c0, 1)  # the same atoms by predicate...
    assert counts(c1, 0) != counts(c1, 1)  # ...told apart by who holds what


def test_lifted_model_file_round_trip_and_refusals(tmp_path: Path) -> None:
    task = toolbox(3, 3)
    bs = random_states(task, n=10, steps=6)
    values = np.linspace(0, 30, len(bs))
    ds = Dataset(path="mem", records=records_of(task, bs, values))
    model = fit_model(ds, FeatureKind.WL, lam=0.1, iterations=3).model
    save_model(model, tmp_path / "m")
    again = load_model(tmp_path / "m")
    assert again.meta.iterations == 3 and again.kind is FeatureKind.WL
    np.testing.assert_array_equal(again.space.vocabulary, model.space.vocabulary)
    applicable = np.ones((len(bs), task.n_decisions), dtype=bool)
    np.testing.assert_allclose(
        LiftedRidgeHeuristic(again, task).state_values(bs, applicable),
        LiftedRidgeHeuristic(model, task).state_values(bs, applicable),
    )
    # a six-arm instance of the same domain is accepted
    check_signature(again, toolbox(6, 6))
    # another domain is refused, naming what it lacks
    other = relplan.ground(relplan.load_file(ROOT / "domains" / "blocks.rules").domain)
    with pytest.raises(LearnError) as e:
        check_signature(again, other, where="m.json")
    assert "m.json was trained on instances of domain 'toolbox_family'" in e.value.message
    assert "this task has no predicates busy, free" in e.value.message
    check_signature(again, other, force=True)
    # an edited colour list is refused
    js = tmp_path / "m.json"
    meta = json.loads(js.read_text())
    meta["colours"] = list(reversed(meta["colours"]))
    js.write_text(json.dumps(meta))
    with pytest.raises(LearnError, match="not sorted and distinct"):
        load_model(tmp_path / "m")


def test_fit_refuses_records_without_goal() -> None:
    task = toolbox(3, 3)
    bs = random_states(task, n=4, steps=3)
    recs = [r.model_copy(update={"goal": None}) for r in records_of(task, bs, np.ones(len(bs)))]
    with pytest.raises(LearnError, match="need each record's goal"):
        fit_model(Dataset(path="old.jsonl", records=recs), FeatureKind.WL, lam=1.0)


def test_ridge_model_of_facts_is_unchanged_by_lifted_fields(tmp_path: Path) -> None:
    task = toolbox(3, 3)
    bs = random_states(task, n=6, steps=4)
    ds = Dataset(path="mem", records=records_of(task, bs, np.arange(len(bs), dtype=float)))
    model = fit_model(ds, FeatureKind.F, lam=1.0).model
    _, js = save_model(model, tmp_path / "f")
    meta = json.loads(js.read_text())
    assert not {"colours", "iterations", "signature"} & set(meta)
    assert isinstance(load_model(tmp_path / "f"), RidgeModel)


def test_values_are_clipped_to_what_the_state_can_still_pay() -> None:
    task = toolbox(3, 3)
    bs = random_states(task, n=8, steps=4)
    values = np.linspace(0, 300, len(bs))  # targets beyond the goal reward of 100
    model = fit_model(
        Dataset(path="mem", records=records_of(task, bs, values)), FeatureKind.WL, lam=1e-6
    ).model
    h = LiftedRidgeHeuristic(model, task)
    v = h.state_values(bs, np.ones((len(bs), task.n_decisions), dtype=bool))
    live = np.flatnonzero(~bs.done)
    ceiling = h.ceiling.values(bs, live)
    assert ceiling.max() <= 99.0  # goal 100, at least one more step at cost 1
    assert (v[live] <= ceiling).all() and (v[live] == ceiling).any() and v.min() < 50


def test_the_ceiling_bounds_the_optimal_values() -> None:
    """h_max's distance is admissible, so its value is never below V* (an estimate such as
    h_add's, which overcounts, would cut optimal values: planting it fails this test)."""
    from relplan.plan.exact import solve

    task = toolbox(3, 3)
    bs = random_states(task, n=60, steps=12, seed=3)
    live = np.flatnonzero(~bs.done)
    v_star = solve(task).state_values(bs.take(live))
    ceiling = LiftedRidgeHeuristic(_screw_model(task), task).ceiling.values(bs, live)
    assert (ceiling >= v_star - 1e-9).all()
    assert np.isinf(v_star).any() and (ceiling < 96).any()  # dead states; varied bounds


def _screw_model(task: GroundTask) -> RidgeModel:
    """A WL model that values every screw in hand at 20 more (as the small toolboxes teach)."""
    bs = random_states(task, n=30, steps=8, seed=1)
    screws = [f for f, t in enumerate(task.facts) if t.startswith("(hasscrew")]
    values = 40.0 + 20.0 * bs.facts[:, screws].sum(axis=1)
    ds = Dataset(path="mem", records=records_of(task, bs, values))
    return fit_model(ds, FeatureKind.WL, lam=1e-3).model


def test_a_dead_end_the_relaxation_proves_is_worth_a_dead_end() -> None:
    """Every arm holding a screw leaves no arm to hold a part: the toolbox family declares
    no dead end, the model (screws are progress) values the state highly, and h_max proves
    it dead, so the heuristic gives it the worst return an episode can have."""
    small, big = toolbox(3, 3), toolbox(5, 5)
    model = _screw_model(small)
    h = LiftedRidgeHeuristic(model, big)
    sim = make_simulator_for(big, "fast")
    bs = sim.reset(2, np.random.default_rng(0))
    for f, t in enumerate(big.facts):
        if t.startswith("(hasscrew"):
            bs.facts[0, f] = True
        if t.startswith("(free") and not t.startswith("(free A1)"):
            bs.facts[1, f] = False  # row 1: only A1 free, four screws: not proven dead
        if t.startswith("(hasscrew") and not t.startswith("(hasscrew A1)"):
            bs.facts[1, f] = True
    bs.facts[0, [f for f, t in enumerate(big.facts) if t.startswith("(free")]] = False
    raw = model.space.predict(h.graphs.batch(bs, np.arange(2)), h.coef, h.b)
    assert raw[0] > 100  # the model alone would prefer it to the goal
    v = h.state_values(bs, sim.applicable(bs))
    o = big.options
    assert v[0] == -o.dead_end_cost - o.step_cost * o.horizon
    assert -50 < v[1] <= 99.0


def test_set_hash_sees_which_neighbour_colours_not_how_many(tmp_path: Path) -> None:
    """With the set hash a node's colour says which (label, colour) messages it gets, not
    how many: a part grasped by one arm and by two look alike after one iteration (the
    graphs have the same colours, in other numbers); the multiset hash tells them apart.
    The model file keeps the hash, and a load predicts what the fitted model does."""
    task = toolbox(3, 3)
    bs = BatchState.empty(2, task.n_facts)
    for row, facts in enumerate(
        (["(grasped A1 Handle)"], ["(grasped A1 Handle)", "(grasped A2 Handle)"])
    ):
        for f in facts:
            bs.facts[row, task.fact_index[f]] = True
    g = TaskGraphs(task).batch(bs)

    def colour_sets(wl_hash: str) -> list[set[int]]:
        c1 = wl_colours(g, 1, wl_hash)[1]
        return [{int(c) for c in c1[g.graph == row]} for row in (0, 1)]

    one, two = colour_sets("set")
    assert one == two
    one, two = colour_sets("multiset")
    assert one != two and len(two - one) == 1  # the Handle grasped twice
    with pytest.raises(LearnError, match="unknown WL hash"):
        wl_colours(g, 1, "bag")

    states = random_states(task, n=10, steps=6)
    ds = Dataset(path="mem", records=records_of(task, states, np.linspace(0, 30, len(states))))
    fits = {h: fit_model(ds, FeatureKind.WL, lam=0.1, wl_hash=h).model for h in ("multiset", "set")}
    assert not np.array_equal(fits["set"].space.vocabulary, fits["multiset"].space.vocabulary)
    applicable = np.ones((len(states), task.n_decisions), dtype=bool)
    for h, model in fits.items():
        _, js = save_model(model, tmp_path / h)
        assert json.loads(js.read_text()).get("wl_hash") == (None if h == "multiset" else h)
        again = load_model(tmp_path / h)
        assert again.space.hash == h
        np.testing.assert_allclose(
            LiftedRidgeHeuristic(again, task).state_values(states, applicable),
            LiftedRidgeHeuristic(model, task).state_values(states, applicable),
        )
    # a PC model has no WL hash: an edited file that says otherwise is refused
    pc = fit_model(ds, FeatureKind.PC, lam=0.1).model
    _, js = save_model(pc, tmp_path / "pc")
    meta = json.loads(js.read_text())
    js.write_text(json.dumps({**meta, "wl_hash": "set"}))
    with pytest.raises(LearnError, match="has no 'wl_hash'"):
        load_model(tmp_path / "pc")


def test_cross_validation_holds_out_whole_episodes() -> None:
    """A lifted fit's CV folds keep each (instance, episode) together. Here every episode
    repeats one random state five times with a noise target: held out by state, each row's
    copies are in the training folds and the CV picks a λ that fits the noise (10 here);
    held out by episode, the noise cannot be learnt and the CV picks the largest λ."""
    task = toolbox(3, 3)
    states = random_states(task, n=30, steps=1, seed=5)
    noise = np.random.default_rng(2).normal(50, 10, len(states))
    recs = []
    for b, rec in enumerate(records_of(task, states, noise)):
        recs += [rec.model_copy(update={"episode": b, "step": s}) for s in range(5)]
    model = fit_model(Dataset(path="mem", records=recs), FeatureKind.WL).model
    assert model.meta.lam == 100.0
    groups = episode_groups(recs, np.arange(len(recs)))
    assert len(set(groups.tolist())) == len(states)
    other = [r.model_copy(update={"instance": "other"}) for r in recs[:5]]
    assert episode_groups(recs[:5] + other, np.arange(10)).tolist() == [0] * 5 + [1] * 5


def test_a_blend_weighs_the_learned_value_against_the_relaxation() -> None:
    from relplan.learn.lifted_heuristic import BlendedHeuristic
    from relplan.plan.heuristic import HeuristicRequest, make_heuristic

    task = toolbox(3, 3)
    bs = random_states(task, n=8, steps=4)
    values = np.random.default_rng(4).normal(40, 20, len(bs))
    model = fit_model(
        Dataset(path="mem", records=records_of(task, bs, values)), FeatureKind.WL, lam=1.0
    ).model
    learned = LiftedRidgeHeuristic(model, task)
    hadd = make_heuristic("hadd", HeuristicRequest(task=task))
    applicable = np.ones((len(bs), task.n_decisions), dtype=bool)
    v, h = learned.state_values(bs, applicable), hadd.state_values(bs, applicable)
    assert np.abs(v - h).max() > 1.0
    for w in (0.0, 0.3, 1.0):
        blend = BlendedHeuristic(learned, hadd, w)
        np.testing.assert_allclose(blend.state_values(bs, applicable), w * v + (1 - w) * h)
    assert blend.name == "ridge-WL+hadd" and blend.tree_depth == learned.tree_depth
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        BlendedHeuristic(learned, hadd, 1.5)


def test_set_hash_refines_only_the_tied_messages_and_agrees_with_a_full_sort() -> None:
    """wl_colours' set hash sorts all messages once and then only the ones that tied; a
    plain implementation that deduplicates every node's messages at every iteration gives
    the same colours (on states where ties split at later iterations)."""
    from relplan.learn.lifted import _GOLDEN, _segments, mix

    task = toolbox(4, 5)
    g = TaskGraphs(task).batch(random_states(task, n=30, steps=8, seed=7))
    order, _, _ = _segments(g.dst, g.n_nodes)
    src, label, dst = g.src[order], g.label[order], g.dst[order]
    c, plain, splits = g.colour, [g.colour], []
    for _ in range(4):
        msg = mix(c[src] ^ label)
        o = np.lexsort((msg, dst))
        d, m = dst[o], msg[o]
        first = np.ones(len(d), dtype=bool)
        first[1:] = (d[1:] != d[:-1]) | (m[1:] != m[:-1])
        splits.append(int(first.sum()))
        receivers, starts = np.unique(d[first], return_index=True)
        agg = np.zeros(g.n_nodes, dtype=np.uint64)
        agg[receivers] = np.add.reduceat(m[first], starts)
        with np.errstate(over="ignore"):
            c = mix(c * _GOLDEN + agg)
        plain.append(c)
    assert splits[-1] > splits[0]  # ties of the first iteration split later
    for a, b in zip(plain, wl_colours(g, 4, "set"), strict=True):
        np.testing.assert_array_equal(a, b)
