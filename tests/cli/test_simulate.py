"""`relplan simulate`: per-episode outcomes, summary, trace, engines, chaining loops."""

from __future__ import annotations

import json

import pytest
from testsupport import DOMAINS, ROOT, runner

from relplan.cli import app

LOOPING = ROOT / "tests" / "sim" / "fixtures" / "looping.rules"


def simulate(*args: str) -> dict:
    result = runner.invoke(app, ["simulate", *args, "--format", "json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_json_report_keys_and_consistency() -> None:
    report = simulate(str(DOMAINS / "toolbox.rules"), "--episodes", "40", "--seed", "3")
    assert set(report) == {"episodes", "success_rate", "mean_decisions", "total_decisions"}
    eps = report["episodes"]
    assert len(eps) == 40
    for e in eps:
        assert set(e) == {"success", "dead_end", "decisions", "time", "return"}
        assert not (e["success"] and e["dead_end"]) and e["decisions"] >= 1
        # step cost 1 per decision, +100 at the goal, -100 at a dead end (discount 1)
        expected = -e["decisions"] + 100 * e["success"] - 100 * e["dead_end"]
        assert e["return"] == expected
    assert report["total_decisions"] == sum(e["decisions"] for e in eps)
    assert report["mean_decisions"] == report["total_decisions"] / 40
    assert report["success_rate"] == sum(e["success"] for e in eps) / 40
    # random play on the toolbox mostly ends with two arms holding screws
    assert sum(e["dead_end"] for e in eps) > 20


def test_horizon_domain_ends_at_100_decisions() -> None:
    report = simulate(str(DOMAINS / "toolbox-horizon.rules"), "--episodes", "20", "--seed", "1")
    for e in report["episodes"]:
        assert not e["dead_end"]
        assert e["success"] or e["decisions"] == 100


def test_seed_determinism_and_engines_agree() -> None:
    args = [str(DOMAINS / "toolbox.rules"), "--episodes", "25", "--seed", "9"]
    auto = simulate(*args)
    assert simulate(*args) == auto
    for engine in ("numba", "fast", "reference"):  # the compiled one, numpy, the oracle
        assert simulate(*args, "--engine", engine) == auto, engine
    # an episode is the same in any batch: the first 7 of 25 are the 7 of a run of 7
    seven = simulate(str(DOMAINS / "toolbox.rules"), "--episodes", "7", "--seed", "9")
    assert seven["episodes"] == auto["episodes"][:7]
    assert simulate(str(DOMAINS / "toolbox.rules"), "--episodes", "25", "--seed", "10") != auto


def test_engine_numba_without_numba_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from relplan.cli import simulate as command

    monkeypatch.setattr(command, "HAVE_NUMBA", False)
    args = ["simulate", str(DOMAINS / "toolbox.rules"), "--engine", "numba"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        "error: --engine numba needs the numba package",
        "    hint: pip install numba, or use --engine fast (the same episodes, slower)",
    ]


def test_text_output_and_trace() -> None:
    args = ["simulate", str(DOMAINS / "toolbox.rules"), "--episodes", "2", "--seed", "3"]
    plain = runner.invoke(app, args)
    assert plain.exit_code == 0
    lines = plain.stdout.splitlines()
    assert lines[0].startswith("episode 1: ") and "decisions" in lines[0]
    assert lines[-1].startswith("2 episodes: success rate")
    traced = runner.invoke(app, [*args, "--trace"])
    assert traced.exit_code == 0
    steps = [x for x in traced.stdout.splitlines() if x.startswith("  ")]
    assert steps and "+(busy" in traced.stdout and "WAIT" in traced.stdout
    # one trace line per decision
    report = simulate(str(DOMAINS / "toolbox.rules"), "--episodes", "2", "--seed", "3")
    assert len(steps) == report["total_decisions"]


def test_trace_in_json_lists_changed_facts() -> None:
    report = simulate(str(DOMAINS / "toolbox.rules"), "--episodes", "1", "--seed", "0", "--trace")
    trace = report["episodes"][0]["trace"]
    assert len(trace) == report["episodes"][0]["decisions"]
    first = trace[0]
    assert first["decision"].startswith("activate_") or first["decision"] == "WAIT"
    assert all(f.startswith("(") for s in trace for f in s["added"] + s["removed"])


def test_chaining_loop_is_a_diagnostic_naming_the_rules() -> None:
    for engine in ("numba", "fast", "reference"):
        result = runner.invoke(app, ["simulate", str(LOOPING), "--engine", engine])
        assert result.exit_code == 1
        assert "RP302" in result.stderr and "turn_off" in result.stderr
        assert "Traceback" not in result.output
    fast = runner.invoke(app, ["simulate", str(LOOPING)])
    assert "turn_on" in fast.stderr


def test_bad_arguments() -> None:
    bad = runner.invoke(app, ["simulate", str(DOMAINS / "toolbox.rules"), "--episodes", "0"])
    assert bad.exit_code == 1 and "at least 1" in bad.stderr
    policy = runner.invoke(app, ["simulate", str(DOMAINS / "toolbox.rules"), "--policy", "smart"])
    assert policy.exit_code != 0
