"""`relplan fit`: χ table, model files, plot, and clear errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from testsupport import TOOLBOX, runner

from relplan.cli import app
from relplan.learn.model import load_model


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("fit")
    train, test = d / "train.jsonl", d / "test.jsonl"
    for path, seed in ((train, "1"), (test, "2")):
        r = invoke("collect", TOOLBOX, "-o", str(path), "-n", "30", "-e", "2", "--seed", seed, "-q")
        assert r.exit_code == 0, r.output
    return train, test


@pytest.mark.parametrize("kind", ["F", "FF2", "FA", "FF2A", "FxA"])
def test_fit_prints_the_chi_table_and_writes_the_model(tmp_path: Path, data, kind: str) -> None:
    train, test = data
    base = tmp_path / f"m-{kind}"
    plot = tmp_path / "chi.png"
    args = ["fit", str(train), "--features", kind, "--test", str(test), "-o", str(base)]
    r = invoke(*args, "--plot", str(plot))
    assert r.exit_code == 0, r.output
    for word in ("χ_train", "χ_cv", "χ_test", "chosen λ =", "← chosen", "features"):
        assert word in r.output
    assert r.output.count("1e-06") == 1 and "100" in r.output
    meta = json.loads(base.with_suffix(".json").read_text())
    assert meta["kind"] == kind and meta["training"]["chi_test"] is not None
    assert load_model(base).kind.value == kind
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_given_lambda_and_custom_grid(tmp_path: Path, data) -> None:
    train, _ = data
    r = invoke(
        "fit",
        str(train),
        "-f",
        "F",
        "--lambda",
        "0.5",
        "--lambdas",
        "0.1,1",
        "-o",
        str(tmp_path / "m"),
    )
    assert r.exit_code == 0, r.output
    assert "chosen λ = 0.5 (by --lambda)" in r.output
    assert load_model(tmp_path / "m").meta.lam == 0.5


def test_bad_input(tmp_path: Path, data) -> None:
    train, _ = data
    out = str(tmp_path / "m")
    cases = [
        (["fit", str(train), "-f", "FX", "-o", out], "unknown feature kind"),
        (
            ["fit", str(train), "-f", "F", "--lambda", "lots", "-o", out],
            "neither 'auto' nor a number",
        ),
        (["fit", str(train), "-f", "F", "--lambda", "-1", "-o", out], ">= 0"),
        (["fit", str(tmp_path / "none.jsonl"), "-f", "F", "-o", out], "no such dataset file"),
        (["fit", str(train), "-f", "F", "-o", str(tmp_path / "x" / "m")], "does not exist"),
        (
            ["fit", str(train), "-f", "F", "-o", out, "--plot", str(tmp_path / "c.gif")],
            "figure format",
        ),
    ]
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    cases.append((["fit", str(empty), "-f", "F", "-o", out], "empty"))
    finals = tmp_path / "finals.jsonl"
    finals.write_text(
        "".join(line + "\n" for line in train.read_text().splitlines() if '"actions":[]' in line)
    )
    cases.append((["fit", str(finals), "-f", "FA", "-o", out], "no state lists any action"))
    cases.append((["fit", str(finals), "-f", "F", "-o", out], "no state with a rollout"))
    other = tmp_path / "other.jsonl"
    other.write_text(
        train.read_text().replace(
            json.loads(train.read_text().splitlines()[0])["domain_hash"], "0123abcd"
        )
    )
    cases.append(
        (
            ["fit", str(train), "-f", "F", "--test", str(other), "-o", out],
            "test data come from domain",
        )
    )
    bad = tmp_path / "bad.jsonl"
    bad.write_text(train.read_text().splitlines()[0] + "\n" + '{"v": 1}\n')
    cases.append((["fit", str(bad), "-f", "F", "-o", out], "bad.jsonl:2: invalid record"))
    for args, expect in cases:
        r = invoke(*args)
        assert r.exit_code != 0, args
        assert expect in r.output, (args, r.output)
        assert "Traceback" not in r.output


def test_run_takes_the_model_path_fit_wrote(tmp_path: Path, data) -> None:
    """Regression: `fit -o M` writes M.npz + M.json; `run --model M` must find the pair."""
    train, _ = data
    base = tmp_path / "toolbox-F"
    assert invoke("fit", str(train), "-f", "F", "--lambda", "1", "-o", str(base)).exit_code == 0
    for spelling in (base, base.with_suffix(".json"), base.with_suffix(".npz")):
        r = invoke("run", TOOLBOX, "--heuristic", "ridge-F", "--model", str(spelling),
                   "--depth", "2", "--rollouts", "5", "--episodes", "1", "-q")  # fmt: skip
        assert r.exit_code == 0, r.output


def test_drop_unreached(tmp_path: Path, data) -> None:
    train, test = data
    base = str(tmp_path / "m")
    r = invoke("fit", str(train), "-f", "FA", "--test", str(test), "-o", base, "--drop-unreached")
    assert r.exit_code == 0, r.output
    assert "left out" in r.output and "test rows that no rollout reached the goal for" in r.output
    meta = json.loads((tmp_path / "m.json").read_text())
    assert meta["training"]["drop_unreached"] is True
    # data without success counts (an older relplan's) cannot tell unreached rows apart
    old = tmp_path / "old.jsonl"
    recs = [json.loads(x) for x in train.read_text().splitlines()]
    for rec in recs:
        for a in rec["actions"]:
            a.pop("successes", None)
    old.write_text("".join(json.dumps(rec) + "\n" for rec in recs))
    r = invoke("fit", str(old), "-f", "F", "-o", base, "--drop-unreached")
    assert r.exit_code == 1 and "no success counts" in r.output and "Traceback" not in r.output
