"""`relplan collect` over several instances, `relplan fit --features WL`, `ridge-WL` on a
bigger instance, and the refusals: another domain's file in one collect, another domain's
task for a lifted model."""

from __future__ import annotations

from pathlib import Path

from testsupport import ROOT, runner

from relplan.cli import app
from relplan.gen import toolbox_family as tf
from relplan.learn.dataset import read_dataset
from relplan.learn.lifted import DEFAULT_ITERATIONS


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def write_family(tmp_path: Path, *sizes: tuple[int, int]) -> list[str]:
    paths = []
    for a, m in sizes:
        p = tmp_path / f"tb_{a}x{m}.rules"
        p.write_text(tf.whole_text(a, m))
        paths.append(str(p))
    return paths


def test_collect_fit_and_run_a_lifted_model_on_a_bigger_instance(tmp_path: Path) -> None:
    small = write_family(tmp_path, (3, 3), (3, 4))
    data = tmp_path / "d.jsonl"
    r = invoke("collect", *small, "-o", str(data), "-n", "20", "-e", "2", "-q")
    assert r.exit_code == 0, r.output
    assert "4 complete episode(s) of 2 instances" in r.output
    ds = read_dataset(data)
    assert ds.instances == list(dict.fromkeys(r.domain_hash for r in ds.records))
    assert len(ds.instances) == 2
    assert {r.instance for r in ds.records} == set(small)
    assert sorted({r.episode for r in ds.records}) == [0, 1, 2, 3]  # numbered on
    r = invoke("fit", str(data), "--features", "WL", "-o", str(tmp_path / "m"))
    assert r.exit_code == 0, r.output
    assert "of 2 instances" in r.output
    assert f"colours after {DEFAULT_ITERATIONS} iterations" in r.output
    (big,) = write_family(tmp_path, (5, 5))
    r = invoke(
        "run", big, "--heuristic", "ridge-WL", "--model", str(tmp_path / "m"),
        "-n", "5", "--episodes", "1", "--seed", "1",
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    # the tree search takes it through the same protocol
    r = invoke(
        "run", big, "--planner", "thts", "--heuristic", "ridge-WL", "--model",
        str(tmp_path / "m"), "--depth", "3", "-n", "5", "--episodes", "1", "--seed", "1",
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "thts" in r.output and "heuristic ridge-WL" in r.output


def test_collect_refuses_an_instance_of_another_domain(tmp_path: Path) -> None:
    (small,) = write_family(tmp_path, (3, 3))
    blocks = str(ROOT / "domains" / "blocks.rules")
    out = tmp_path / "d.jsonl"
    r = invoke("collect", small, blocks, "-o", str(out), "-n", "5", "-e", "1", "-q")
    assert r.exit_code == 1
    assert f"error: {blocks} is not an instance of the domain of {small}" in r.output
    assert "predicates" in r.output
    assert not out.exists()
    r = invoke("collect", small, small, "-o", str(out), "-n", "5", "-e", "1", "-q")
    assert r.exit_code == 1
    assert f"error: {small} is the same task as {small}" in r.output


def test_a_lifted_model_refuses_another_domain(tmp_path: Path) -> None:
    (small,) = write_family(tmp_path, (3, 3))
    data = tmp_path / "d.jsonl"
    assert invoke("collect", small, "-o", str(data), "-n", "20", "-e", "1", "-q").exit_code == 0
    assert invoke("fit", str(data), "--features", "PC", "-o", str(tmp_path / "m")).exit_code == 0
    blocks = str(ROOT / "domains" / "blocks.rules")
    r = invoke("run", blocks, "--heuristic", "ridge-PC", "--model", str(tmp_path / "m"))
    assert r.exit_code == 1
    text = " ".join(r.output.split())  # the console wraps long lines
    assert "was trained on instances of domain 'toolbox_family'" in text
    assert "this task has no predicates free, " in text and "hasscrew" in text
    assert "--force" in text


def test_a_learned_value_is_read_after_random_decisions_in_the_tree_search(
    tmp_path: Path, monkeypatch
) -> None:
    """`run --heuristic ridge-WL` without --depth: the tree search values its leaves by
    TREE_DEPTH random decisions plus V̂, and the default planner drops its initialisation
    from V̂ (PROST's recipe for h_add, which a learned value misleads: 1/10 against 10/10
    on 6x6 toolboxes, docs/heuristics.md); a --depth or --init the user gives is kept."""
    import relplan.cli.run as run_cli
    from relplan.learn.lifted_heuristic import TREE_DEPTH

    (small,) = write_family(tmp_path, (3, 3))
    data, m = tmp_path / "d.jsonl", str(tmp_path / "m")
    assert invoke("collect", small, "-o", str(data), "-n", "20", "-e", "1", "-q").exit_code == 0
    assert invoke("fit", str(data), "--features", "WL", "-o", m).exit_code == 0
    seen: list[dict] = []
    make = run_cli._make_planner

    def spy(task, name, **kw):
        seen.append({"planner": name.value, "depth": kw["depth"], "init": kw["init"]})
        return make(task, name, **kw)

    monkeypatch.setattr(run_cli, "_make_planner", spy)
    base = ("run", small, "--heuristic", "ridge-WL", "--model", m, "-n", "5", "-e", "1")
    r = invoke(*base)  # the default planner
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "thts", "depth": TREE_DEPTH, "init": "none"}
    assert f"using --depth {TREE_DEPTH} --init none (a learned value)" in r.output
    r = invoke(*base, "--planner", "thts")
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "thts", "depth": TREE_DEPTH, "init": "none"}
    r = invoke(*base, "--init", "heuristic")  # the user's --init stays
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "thts", "depth": TREE_DEPTH, "init": "heuristic"}
    r = invoke(*base, "--depth", "0")  # and the user's --depth
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "thts", "depth": 0, "init": "heuristic"}
    r = invoke(*base, "--planner", "mc")  # mc's own default depth for a heuristic
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "mc", "depth": 5, "init": "none"}
    r = invoke("run", small, "--heuristic", "hadd", "-n", "5", "-e", "1")  # not learned
    assert r.exit_code == 0, r.output
    assert seen[-1] == {"planner": "thts", "depth": 0, "init": "heuristic"}


def test_collect_with_the_default_planner_and_fit_the_set_hash(tmp_path: Path) -> None:
    """`collect --planner thts` records the tree's Q per action (the targets); `fit --hash
    set` writes a set-hash WL model that `run` loads; bad values are refused clearly."""
    small = write_family(tmp_path, (3, 3), (3, 4))
    data = tmp_path / "d.jsonl"
    r = invoke("collect", *small, "-o", str(data), "--planner", "thts", "-n", "20", "-e", "1", "-q")
    assert r.exit_code == 0, r.output
    live = [r for r in read_dataset(data).records if r.actions]
    assert live and all(a.q is not None for r in live for a in r.actions)
    assert sum(a.rollouts for a in live[0].actions) <= 20  # -n: the tree's trials
    m = tmp_path / "m"
    r = invoke("fit", str(data), "--features", "WL", "--hash", "set", "-o", str(m))
    assert r.exit_code == 0, r.output
    assert "(set hash)" in r.output
    (big,) = write_family(tmp_path, (4, 4))
    r = invoke("run", big, "--heuristic", "ridge-WL", "--model", str(m), "-n", "5", "-e", "1")
    assert r.exit_code == 0, r.output
    for args, expect in (
        (["collect", small[0], "-o", str(data), "--planner", "uct"], "collect runs mc or thts"),
        (["collect", small[0], "-o", str(data), "--planner", "thts", "--twin"], "--twin is an mc"),
        (["fit", str(data), "-f", "WL", "--hash", "bag", "-o", str(m)], "not a WL hash"),
    ):
        r = invoke(*args)
        assert r.exit_code == 1 and expect in r.output, (args, r.output)
        assert "Traceback" not in r.output
