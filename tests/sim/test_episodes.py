"""The random policy and the episode runner behind `relplan simulate`."""

from __future__ import annotations

import numpy as np
from testsupport import DOMAINS, load_task, task_from_text

from relplan.sim import make_simulator
from relplan.sim.episodes import random_decisions, run_random_episodes, summary


def test_random_decisions_are_applicable_and_uniform() -> None:
    rng = np.random.default_rng(0)
    app = rng.random((500, 9)) < 0.4
    app[7] = False
    picks = random_decisions(app, rng)
    assert picks[7] == 0
    assert all(app[b, picks[b]] for b in range(500) if app[b].any())
    many = np.zeros((60_000, 5), dtype=bool)
    many[:, [1, 3, 4]] = True
    freq = np.bincount(random_decisions(many, rng), minlength=5) / 60_000
    assert freq[0] == freq[2] == 0
    assert np.allclose(freq[[1, 3, 4]], 1 / 3, atol=0.01)
    assert (random_decisions(np.zeros((3, 4), dtype=bool), rng) == 0).all()


def test_discounted_return() -> None:
    text = (
        (DOMAINS / "toolbox-horizon.rules")
        .read_text("utf-8")
        .replace("discount = 1.0", "discount = 0.9")
    )
    task = task_from_text(text)
    eps = run_random_episodes(make_simulator(task), 5, seed=2)
    for e in eps:
        assert e.outcome in ("success", "horizon")
        # step cost 1 per decision, goal +100 at the last one
        n = e.decisions
        expected = -sum(0.9**t for t in range(n)) + (100 * 0.9 ** (n - 1) if e.success else 0)
        assert np.isclose(e.ret, expected)


NO_WAIT = """
domain stuck
types { t }
objects { A : t }
predicates { (used t) (won t) }
options { wait = off }
DecisionRule use { X: t { (used X)! } { (used X) } }
start { }
goal { (won A) }
"""


def test_episode_without_any_decision_ends() -> None:
    task = task_from_text(NO_WAIT)
    eps = run_random_episodes(make_simulator(task), 3, seed=0)
    assert [(e.decisions, e.outcome, e.success, e.dead_end) for e in eps] == [
        (1, "no decision", False, False)
    ] * 3
    report = summary(eps)
    assert report["success_rate"] == 0 and report["total_decisions"] == 3


def test_many_episodes_span_batches() -> None:
    task = load_task(DOMAINS / "toolbox.rules")
    sim = make_simulator(task)
    a = run_random_episodes(sim, 1500, seed=4)
    b = run_random_episodes(sim, 1500, seed=4)
    assert len(a) == 1500 and [e.to_json() for e in a] == [e.to_json() for e in b]
    # each episode ends one way: the goal (never in fewer decisions than the optimum, 13),
    # a dead end, or else the horizon (after exactly 100 decisions); WAIT is on: never stuck
    horizon = task.options.horizon
    for e in a:
        assert [e.success, e.dead_end, e.truncated].count(True) == 1 and not e.stuck
        assert e.decisions <= horizon
        assert e.truncated == (e.decisions == horizon and not (e.success or e.dead_end))
        assert not e.success or e.decisions >= 13
    ends = {k: sum(e.outcome == k for e in a) for k in ("success", "dead end", "horizon")}
    assert ends["success"] > 0 and ends["dead end"] > 0, ends  # random play meets both
