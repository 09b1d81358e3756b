"""`relplan simulate` on random durations: the lengths it draws fit their declared
distributions (goodness of fit at a fixed seed), and the trace records them."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats
from testsupport import StrictRunner

from relplan.cli import app

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "sim" / "fixtures" / "durations.rules"
TOOLBOX = ROOT / "domains" / "toolbox-durations.rules"
runner = StrictRunner()
ALPHA = 0.01  # a fixed seed, so the outcome is fixed: at this level a correct sampler passes


def drawn_lengths(path: Path, episodes: int, seed: int) -> dict[str, list[float]]:
    """Every length the trace of `relplan simulate --trace` shows, by activity name."""
    args = ["simulate", str(path), "-n", str(episodes), "--seed", str(seed), "--trace"]
    result = runner.invoke(app, [*args, "--format", "json"])
    assert result.exit_code == 0, result.output
    out: dict[str, list[float]] = defaultdict(list)
    for e in json.loads(result.stdout)["episodes"]:
        for s in e["trace"]:
            for fact, length in s.get("started", {}).items():
                out[fact.strip("()").split()[0]].append(length)
    return out


def test_drawn_lengths_fit_their_distributions() -> None:
    """Seed 5, 300 episodes of 60 decisions: chi-square for discrete(1 2 3 p=[.5 .3 .2]),
    Kolmogorov-Smirnov for uniform(0.5 2.5) and exponential(1.5); each p-value > 0.01.
    (both X) is the longer of discrete(1 4) and uniform(2 3) at one uniform: 4 with
    probability .5, else uniform on [2, 2.5)."""
    lengths = drawn_lengths(FIXTURE, 300, 5)
    d = np.array(lengths["d"])
    assert len(d) > 500 and set(d.tolist()) == {1.0, 2.0, 3.0}
    observed = [np.sum(d == x) for x in (1.0, 2.0, 3.0)]
    assert stats.chisquare(observed, len(d) * np.array([0.5, 0.3, 0.2])).pvalue > ALPHA
    u = np.array(lengths["u"])
    assert len(u) > 500
    assert stats.kstest(u, "uniform", args=(0.5, 2.0)).pvalue > ALPHA
    e = np.array(lengths["e"])
    assert len(e) > 500
    assert stats.kstest(e, "expon", args=(0.0, 1.5)).pvalue > ALPHA
    both = np.array(lengths["both"])
    assert stats.binomtest(int(np.sum(both == 4.0)), len(both), 0.5).pvalue > ALPHA
    low = both[both != 4.0]
    assert stats.kstest(low, "uniform", args=(2.0, 0.5)).pvalue > ALPHA


def test_the_toolbox_grasps_take_one_two_or_three_units() -> None:
    lengths = drawn_lengths(TOOLBOX, 200, 1)["grasping"]
    counts = [lengths.count(x) for x in (1.0, 2.0, 3.0)]
    assert sum(counts) == len(lengths) > 300
    assert stats.chisquare(counts).pvalue > ALPHA


def test_the_same_seed_gives_the_same_episodes_on_every_engine() -> None:
    reports = []
    for engine in ("auto", "fast", "reference"):
        args = ["simulate", str(FIXTURE), "-n", "40", "--seed", "2", "--engine", engine]
        result = runner.invoke(app, [*args, "--format", "json"])
        assert result.exit_code == 0, result.output
        reports.append(json.loads(result.stdout))
    assert reports[0] == reports[1] == reports[2]


def test_the_text_trace_shows_the_drawn_length() -> None:
    result = runner.invoke(app, ["simulate", str(TOOLBOX), "-n", "3", "--seed", "0", "--trace"])
    assert result.exit_code == 0, result.output
    starts = re.findall(r"\+\(grasping [^)]*\)=(\S+)", result.stdout)
    assert starts and set(starts) <= {"1", "2", "3"}
