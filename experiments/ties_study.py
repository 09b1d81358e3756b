"""What decides the 10-rollout success of flat MC on toolbox under the 'first maximum' tie rule.

    python experiments/ties_study.py [--episodes 100] [--seed 1] [--rollouts 10]

Runs standard MC (rollouts ignore dead ends, max backup, the thesis setting) under variants
of the tie rule and of the task and prints success, mean steps of the successful episodes
and how the decisions were taken:

- ties random / first (the decision with the lowest index: WAIT, then the grounder's order)
- first in other orders of the non-WAIT decisions: reversed, and fixed random permutations
  (WAIT stays first, as in rai's FOL_World::get_actions, which lists WAIT, then each decision
  rule's substitutions in an order that follows the state's fact order)
- first, but WAIT last (a tie goes to the first non-WAIT action)
- first, with a time cost of 1 per time unit (rai FOL_World's default timeCost, which makes
  a WAIT over a running activity cost 2 and the other decisions 1)

Every variant plays the same episodes (same seeds); only the choice among tied actions (or
the task's time cost) differs. Per decision it counts the 'blind' steps (no rollout reached
the goal: every tried action has the same Q) and how often WAIT was taken.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from relplan.ground import ground
from relplan.lang import load_file
from relplan.plan.episode import run_episode
from relplan.plan.mc import MCOptions, MCPlanner
from relplan.plan.protocol import TIE_TOLERANCE, Decision

ROOT = Path(__file__).resolve().parents[1]


class OrderedTies(MCPlanner):
    """mc whose ties go to the tied action that comes first in ``order`` (a permutation of
    the decision indices). Planned with ties="first" so that the generator is consumed
    exactly as by the plain 'first' planner: only the choice among tied actions changes."""

    def __init__(self, task, options, order: np.ndarray, stats: dict[str, int]):
        super().__init__(task, dataclasses.replace(options, ties="first"))
        self.rank = np.empty(len(order), dtype=np.int64)
        self.rank[order] = np.arange(len(order))
        self.stats = stats

    def plan(self, state, rng) -> Decision:
        d = super().plan(state, rng)
        tried = (d.visits > 0) & d.applicable
        q = np.where(tried, d.q, -np.inf)
        top = q.max()
        tied = np.flatnonzero(tried & (q >= top - TIE_TOLERANCE * max(1.0, abs(top))))
        action = int(tied[np.argmin(self.rank[tied])])
        self.stats["decisions"] += 1
        self.stats["blind"] += int(d.successes is not None and d.successes.sum() == 0)
        self.stats["wait"] += int(action == 0)
        self.stats["tied"] += int(tied.size > 1)
        return dataclasses.replace(d, action=action)


class Counting(MCPlanner):
    def __init__(self, task, options, stats: dict[str, int]):
        super().__init__(task, options)
        self.stats = stats

    def plan(self, state, rng) -> Decision:
        d = super().plan(state, rng)
        self.stats["decisions"] += 1
        self.stats["blind"] += int(d.successes is not None and d.successes.sum() == 0)
        self.stats["wait"] += int(d.action == 0)
        tried = (d.visits > 0) & d.applicable
        q = np.where(tried, d.q, -np.inf)
        top = q.max()
        self.stats["tied"] += int((q >= top - TIE_TOLERANCE * max(1.0, abs(top))).sum() > 1)
        return d


def play(task, make, episodes: int, seed: int) -> dict[str, float]:
    stats = {"decisions": 0, "blind": 0, "wait": 0, "tied": 0}
    planner = make(stats)
    results = [run_episode(task, planner, seed, i, keep_records=False) for i in range(episodes)]
    ok = [r for r in results if r.success]
    return {
        "success": len(ok) / episodes,
        "steps": float(np.mean([r.steps for r in ok])) if ok else float("nan"),
        "dead_ends": sum(r.dead_end for r in results),
        **{k: v for k, v in stats.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rollouts", type=int, default=10)
    ap.add_argument("--permutations", type=int, default=4)
    ap.add_argument("--only", nargs="*", default=None, help="variants whose name contains any")
    args = ap.parse_args()
    domain = load_file(ROOT / "domains" / "toolbox.rules").domain
    assert domain is not None
    task = ground(domain)
    timed = dataclasses.replace(task, options=dataclasses.replace(task.options, time_cost=1.0))
    opts = MCOptions(rollouts=args.rollouts, rollout_dead_ends=False)
    n = len(task.decisions)
    grounder = np.arange(n)
    variants: list[tuple[str, object, object]] = [
        ("ties random", task, lambda s: Counting(task, opts, s)),
        ("first (WAIT, grounder order)", task, lambda s: OrderedTies(task, opts, grounder, s)),
        (
            "first, reversed non-WAIT order",
            task,
            lambda s: OrderedTies(task, opts, np.r_[0, np.arange(n - 1, 0, -1)], s),
        ),
        (
            "first, WAIT last",
            task,
            lambda s: OrderedTies(task, opts, np.r_[np.arange(1, n), 0], s),
        ),
    ]
    for p in range(args.permutations):
        perm = np.r_[0, 1 + np.random.default_rng(100 + p).permutation(n - 1)]
        variants.append(
            (f"first, permutation {p}", task, lambda s, perm=perm: OrderedTies(task, opts, perm, s))
        )
    variants.append(("first, time cost 1", timed, lambda s: OrderedTies(timed, opts, grounder, s)))
    variants.append(("ties random, time cost 1", timed, lambda s: Counting(timed, opts, s)))
    print(
        f"toolbox, mc N = {args.rollouts}, rollouts ignore dead ends, {args.episodes} episodes, "
        f"seed {args.seed}"
    )
    print(f"{'variant':34} {'success':>7} {'steps':>6} {'dead':>5} {'blind %':>7} {'WAIT %':>6}")
    if args.only:
        variants = [v for v in variants if any(o in v[0] for o in args.only)]
    for name, t, make in variants:
        r = play(t, make, args.episodes, args.seed)
        print(
            f"{name:34} {r['success']:7.0%} {r['steps']:6.1f} {r['dead_ends']:5d} "
            f"{100 * r['blind'] / r['decisions']:7.1f} {100 * r['wait'] / r['decisions']:6.1f}",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
