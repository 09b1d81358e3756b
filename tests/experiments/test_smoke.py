"""experiments/smoke.toml end to end: serial, local processes and Dask agree; resume works."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from relplan.experiments import load_config, run_experiment

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "experiments" / "smoke.toml"
TIMING = {"seconds", "seconds_per_decision", "cpu_seconds"}


def _numbers(out: Path) -> dict[str, dict]:
    """Every run row without its timings, by key."""
    rows = {}
    for line in (out / "runs.jsonl").read_text().splitlines():
        row = json.loads(line)
        rows[row["key"]] = {k: v for k, v in row.items() if k not in TIMING}
    return rows


def _fits(out: Path) -> dict[str, dict]:
    rows = {}
    for line in (out / "fits.jsonl").read_text().splitlines():
        row = json.loads(line)
        rows[row["key"]] = {k: v for k, v in row.items() if k not in TIMING}
    return rows


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("smoke") / "serial"
    run_experiment(SMOKE, out, executor="serial")
    return out


def test_serial_writes_every_output(serial: Path) -> None:
    cfg = load_config(SMOKE)
    assert cfg.planning is not None
    n_runs = len(cfg.planners) * len(cfg.planning.rollouts) * len(cfg.planning.rollout_dead_ends)
    n_runs *= cfg.planning.runs
    runs = _numbers(serial)
    assert len(runs) == n_runs
    for row in runs.values():
        assert row["success"] + row["dead_end"] + row["truncated"] == 1
        assert row["steps"] >= 1
    csv_lines = (serial / "runs.csv").read_text().splitlines()
    assert len(csv_lines) == n_runs + 1
    # datasets: `states = N` parts keep exactly N records; episode parts whole episodes
    train = (serial / "datasets" / "train.jsonl").read_text().splitlines()
    assert len(train) == 24
    dead = [
        json.loads(x) for x in (serial / "datasets" / "dead-end.jsonl").read_text().splitlines()
    ]
    assert len({r["episode"] for r in dead}) == 3
    assert sum(r["explored"] for r in dead) > 0  # the exploring part explored
    # models loadable by the learning library, χ tables complete
    from relplan.learn.model import load_model

    for ref in ("train-F", "train-FA", "dead-end-F", "dead-end-FA"):
        model = load_model(serial / "models" / ref)
        assert model.coef.size == model.meta.n_features
    chi = (serial / "chi.csv").read_text().splitlines()
    assert len(chi) == 1 + 4 * 3
    summary = json.loads((serial / "summary.json").read_text())
    assert len(summary) == len(cfg.planners) * 2 * 2
    for name in ("smoke-success", "smoke-steps", "smoke-chi"):
        for ext in ("png", "svg"):
            assert (serial / "figures" / f"{name}.{ext}").stat().st_size > 1000


def test_local_processes_equal_serial(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "local"
    run_experiment(SMOKE, out, executor="local", jobs=2)
    assert _numbers(out) == _numbers(serial)
    assert _fits(out) == _fits(serial)
    for name in ("train", "test", "dead-end"):
        assert (out / "datasets" / f"{name}.jsonl").read_text() == (
            serial / "datasets" / f"{name}.jsonl"
        ).read_text()


def test_dask_equals_serial(serial: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    out = tmp_path / "dask"
    # an in-process cluster with 2 workers, reached by address as a remote one would be
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        run_experiment(SMOKE, out, executor="dask", scheduler=cluster.scheduler_address)
    assert _numbers(out) == _numbers(serial)
    assert _fits(out) == _fits(serial)


def test_resume_skips_finished_runs(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "resume"
    shutil.copytree(serial, out)
    lines = (out / "runs.jsonl").read_text().splitlines(keepends=True)
    kept = lines[: len(lines) // 2]
    # an interrupted write leaves a torn last line: it must be dropped, not crash the rerun
    (out / "runs.jsonl").write_text("".join(kept) + lines[-1][: len(lines[-1]) // 2])
    # an interrupted dataset stage: one episode missing
    ep = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    (out / "episodes.jsonl").write_text("".join(ep[:-1]))
    res = run_experiment(SMOKE, out, executor="serial", figures=False)
    t = res.result.timing
    assert t["planning"].reused == len(kept)
    assert t["planning"].computed == len(lines) - len(kept)
    assert t["datasets"].computed == 1
    assert t["fits"].computed == 0  # the re-collected episode is the same episode
    assert _numbers(out) == _numbers(serial)
    # and a third run has nothing left to do
    res = run_experiment(SMOKE, out, executor="serial", figures=False)
    assert res.result.timing["planning"].computed == 0


def test_config_change_recomputes_only_what_it_changes(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "changed"
    shutil.copytree(serial, out)
    text = SMOKE.read_text().replace("runs = 2", "runs = 3")
    cfg_path = tmp_path / "smoke4.toml"
    cfg_path.write_text(
        text.replace(
            '"../domains/toolbox.rules"',
            repr(str(ROOT / "domains" / "toolbox.rules")).replace("'", '"'),
        )
    )
    res = run_experiment(cfg_path, out, executor="serial", figures=False)
    old = _numbers(serial)
    new = _numbers(out)
    assert res.result.timing["planning"].computed == len(new) - len(old)
    assert {k: new[k] for k in old} == old


def test_resume_fills_a_hole_in_a_states_part_exactly(serial: Path, tmp_path: Path) -> None:
    """Regression: with the first episode of a `states = N` part missing and a later one
    kept, the rerun used to guess the hole's size and collect extra episodes; it must
    collect just the hole."""
    out = tmp_path / "hole"
    shutil.copytree(serial, out)
    ep = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    hole = [x for x in ep if json.loads(x)["key"] == "data:train/part0/episode0"]
    assert hole and any(json.loads(x)["key"] == "data:train/part0/episode1" for x in ep)
    (out / "episodes.jsonl").write_text("".join(x for x in ep if x not in hole))
    res = run_experiment(SMOKE, out, executor="serial", figures=False)
    assert res.result.timing["datasets"].computed == 1
    assert (out / "datasets" / "train.jsonl").read_text() == (
        serial / "datasets" / "train.jsonl"
    ).read_text()
    assert _numbers(out) == _numbers(serial)


def test_serial_files_are_the_same_line_for_line(serial: Path, tmp_path: Path) -> None:
    """Regression: results were appended in the order of a set of futures."""
    out = tmp_path / "again"
    run_experiment(SMOKE, out, executor="serial", figures=False)
    for name in ("episodes.jsonl", "runs.jsonl", "fits.jsonl"):
        keys = [json.loads(x)["key"] for x in (out / name).read_text().splitlines()]
        assert keys == [json.loads(x)["key"] for x in (serial / name).read_text().splitlines()]
