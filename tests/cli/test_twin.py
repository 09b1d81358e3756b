"""`relplan collect --twin` and the noise-floor line of `relplan fit`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from testsupport import TOOLBOX, runner

from relplan.cli import app
from relplan.learn.dataset import read_dataset
from relplan.learn.noise import noise_floor

FLOOR = re.compile(
    r"noise floor of the (test|training) targets: χ ≥ ([0-9.e-]+) \((\d+) (states|state-action "
    r"pairs) with twin estimates\)"
)


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("twin-cli")
    paths = {"train": d / "train.jsonl", "test": d / "test.jsonl", "twin": d / "twin.jsonl"}
    for name, seed, extra in (("train", "1", ()), ("test", "2", ()), ("twin", "2", ("--twin",))):
        args = ["collect", TOOLBOX, "-o", str(paths[name]), "-n", "30", "-e", "2", "-s", seed]
        r = invoke(*args, "-q", *extra)
        assert r.exit_code == 0, r.output
        assert ("twin estimates for" in r.output) == bool(extra)
    return paths


def test_collect_twin_adds_twins_and_changes_nothing_else(data: dict[str, Path]) -> None:
    plain = [json.loads(x) for x in data["test"].read_text().splitlines()]
    twin = [json.loads(x) for x in data["twin"].read_text().splitlines()]
    assert len(plain) == len(twin)
    n_twins = 0
    for p, t in zip(plain, twin, strict=True):
        for a in t["actions"]:
            n_twins += "twin" in a
            a.pop("twin", None)
            a.pop("twin_successes", None)
        assert p == t
    assert n_twins > 0
    assert "twin" not in data["test"].read_text()
    assert "twice" in invoke("collect", "--help").output


def test_fit_prints_the_floor_of_a_twinned_test_set(data: dict[str, Path], tmp_path: Path) -> None:
    twins = read_dataset(data["twin"]).records
    for kind, unit, target in (("F", "states", "V"), ("FA", "state-action pairs", "Q")):
        base = ["fit", str(data["train"]), "-f", kind, "-o", str(tmp_path / kind)]
        r = invoke(*base, "--test", str(data["twin"]))
        assert r.exit_code == 0, r.output
        lines = r.output.splitlines()
        m = [FLOOR.fullmatch(x.strip()) for x in lines]
        found = [x for x in m if x is not None]
        assert len(found) == 1, r.output
        which, chi, rows, got_unit = found[0].groups()
        assert which == "test" and got_unit == unit
        # σ² is the training targets' (as χ_test uses), printed on the line before
        sigma2 = float(re.search(r"σ² of the training targets = ([0-9.e+-]+)", r.output)[1])
        expect = noise_floor(twins, target, sigma2=sigma2)  # type: ignore[arg-type]
        assert int(rows) == expect.rows
        assert float(chi) == pytest.approx(expect.chi, rel=5e-3)
        # the floor line comes after the χ table
        assert lines.index(found[0].string) > next(i for i, x in enumerate(lines) if "χ_test" in x)
        # a test set without twins: no floor line; everything else as before
        plain = invoke(*base, "--test", str(data["test"]))
        assert plain.exit_code == 0 and "noise floor" not in plain.output
        assert len(plain.output.splitlines()) == len(lines) - 1
    # without --test: the training set's own twins, if it has any
    r = invoke("fit", str(data["twin"]), "-f", "F", "-o", str(tmp_path / "own"))
    assert r.exit_code == 0 and "noise floor of the training targets: χ ≥" in r.output
    r = invoke("fit", str(data["train"]), "-f", "F", "-o", str(tmp_path / "none"))
    assert r.exit_code == 0 and "noise floor" not in r.output


def test_floor_over_the_kept_rows_when_unreached_rows_are_left_out(
    data: dict[str, Path], tmp_path: Path
) -> None:
    base = ["fit", str(data["train"]), "-f", "FA", "-o", str(tmp_path / "m")]
    r = invoke(*base, "--test", str(data["twin"]), "--drop-unreached")
    assert r.exit_code == 0, r.output
    found = [m for m in (FLOOR.fullmatch(x.strip()) for x in r.output.splitlines()) if m]
    assert len(found) == 1, r.output
    sigma2 = float(re.search(r"σ² of the training targets = ([0-9.e+-]+)", r.output)[1])
    twins = read_dataset(data["twin"]).records
    expect = noise_floor(twins, "Q", sigma2=sigma2, drop_unreached=True)
    assert int(found[0].group(3)) == expect.rows < noise_floor(twins, "Q").rows
    assert float(found[0].group(2)) == pytest.approx(expect.chi, rel=5e-3)
    # twins without their success counts (an older relplan's) cannot be dropped by
    old = tmp_path / "old.jsonl"
    recs = [json.loads(x) for x in data["twin"].read_text().splitlines()]
    for rec in recs:
        for a in rec["actions"]:
            a.pop("twin_successes", None)
    old.write_text("".join(json.dumps(rec) + "\n" for rec in recs))
    r = invoke(*base, "--test", str(old), "--drop-unreached")
    assert r.exit_code == 0 and "χ ≥" not in r.output
    assert "noise floor: not measured with --drop-unreached" in r.output
