"""thts agrees with the Python uct under the same options (statistically, not draw for draw).

Both planners run 40 episodes (episodes 0..39 of seed 0) on three small suite domains and
the two with random durations (toolbox-durations: grasps of 1, 2 or 3 units;
courier-deadline: a highway of 1 or 9 units, whose spread decides) with the same options:
N = 16 simulations per decision in waves of 4, UCB1 constant 1, leaves evaluated by a
random rollout to the end of the episode, tree reuse, the mean backup, and
self-loops searched like any other child (``loops=False``: uct has no such rule). The
success rates and the mean returns must agree within a 99.9 % confidence interval of their
difference (normal approximation, |Δ| <= 3.29 · SE with SE from both samples; a difference
of two identical constant samples is 0). The draws differ between the two (thts draws in
its own order), so this is a test of the same algorithm, not of the same numbers; it is
deterministic by seed, so it either always passes or always fails.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from relplan.ground import ground
from relplan.lang.load import load_file
from relplan.plan.episode import run_episodes
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.uct import UCTOptions, UCTPlanner

DOMAINS = Path(__file__).resolve().parents[2] / "domains"
Z = 3.29  # two-sided 99.9 %
N, WAVE, EPISODES = 16, 4, 40


def _within(a: np.ndarray, b: np.ndarray) -> tuple[bool, float, float]:
    diff = float(a.mean() - b.mean())
    se = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    return abs(diff) <= Z * se + 1e-9, diff, Z * se


@pytest.mark.parametrize(
    "name",
    [
        "tireworld.rules",
        "sysadmin.rules",
        "crossing.rules",
        "toolbox-durations.rules",
        "courier-deadline.rules",
    ],
)
def test_thts_agrees_with_uct(name: str) -> None:
    task = ground(load_file(DOMAINS / name).domain)
    thts = THTSPlanner(task, THTSOptions(rollouts=N, wave=WAVE, loops=False))
    uct = UCTPlanner(task, UCTOptions(rollouts=N, wave=WAVE))
    a_run, b_run = run_episodes(task, thts, EPISODES, 0), run_episodes(task, uct, EPISODES, 0)
    for measure in ("success", "return_"):
        a = np.array([float(getattr(e, measure)) for e in a_run.episodes])
        b = np.array([float(getattr(e, measure)) for e in b_run.episodes])
        ok, diff, bound = _within(a, b)
        assert ok, f"{name} {measure}: thts - uct = {diff:.3f}, beyond ±{bound:.3f}"
