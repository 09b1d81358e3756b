"""uct's and thts's chance nodes on continuous durations: exact timer keys against the grid.

    python benchmarks/bench_uct_grid.py [--planner uct|thts] [--episodes N] [--rollouts N]

A chance node keys its children by the resulting state, timers included; a continuous
duration gives a new timer with every draw, so with exact keys every simulation through
it makes a new child, visited once, and the search below it never deepens. The grid
(``UCTOptions.timer_grid``, ``THTSOptions.timer_grid``; default a quarter of the smallest
continuous mean) rounds timers up to cells. On ``domains/courier-deadline.rules`` with the
highway made ``exponential(2.6)`` (the same mean; late with probability e^(-6/2.6) = 0.0995, so the
back road's 94 beats the highway's 75.7) this prints, per setting: the children of the
root's highway chance node after the first decision's search, the tree's size, the
episodes' mean return and how often the first decision was the back road.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from relplan.ground import ground
from relplan.lang import load_text
from relplan.plan.episode import run_episode
from relplan.plan.thts import THTSOptions, THTSPlanner
from relplan.plan.uct import UCTOptions, UCTPlanner, default_timer_grid

ROOT = Path(__file__).resolve().parents[1]


def task_of():
    text = (ROOT / "domains" / "courier-deadline.rules").read_text()
    text = text.replace("discrete(1.0 9.0 p=[.8 .2])", "exponential(2.6)")
    return ground(load_text(text, "courier-exponential.rules").domain)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--rollouts", type=int, default=200)
    ap.add_argument("--planner", choices=("uct", "thts"), default="uct")
    args = ap.parse_args()
    task = task_of()
    highway = task.decision_index("take_highway V")
    print(
        f"{args.planner}: default grid {default_timer_grid(task):g}; "
        f"{args.rollouts} simulations per decision"
    )
    for grid in (0.0, None, 0.25):
        planner = make(args.planner, task, args.rollouts, grid)
        returns, backroad = [], 0
        c0 = time.process_time()
        for e in range(args.episodes):
            res = run_episode(task, planner, 0, e, keep_records=True)
            returns.append(res.return_)
            backroad += res.records[0].action != highway
        cpu = time.process_time() - c0
        # the branching, on one fresh search of the start state
        fresh = make(args.planner, task, args.rollouts, grid)
        fresh.plan(fresh.sim.reset(1, np.random.default_rng(0)), np.random.default_rng(1))
        children, visits, size = branching(fresh, highway)
        label = "exact keys" if grid == 0.0 else f"grid {planner.grid:g}"
        print(
            f"  {label:<12} highway: {children:>4} children of {visits:>4} visits, "
            f"tree {size:>5} nodes  "
            f"mean return {np.mean(returns):7.2f}  back road first {backroad}/{args.episodes}"
            f"  planning CPU {cpu:.1f} s"
        )
    return 0


def make(planner: str, task, rollouts: int, grid: float | None) -> UCTPlanner | THTSPlanner:
    if planner == "uct":
        return UCTPlanner(task, UCTOptions(rollouts=rollouts, timer_grid=grid))
    # solve=False: the back road is deterministic and would be solved (its trials stop)
    return THTSPlanner(task, THTSOptions(rollouts=rollouts, timer_grid=grid, solve=False))


def branching(p: UCTPlanner | THTSPlanner, action: int) -> tuple[int, int, int]:
    """(children, visits) of the root's chance node of ``action``, and the tree's size."""
    if isinstance(p, UCTPlanner):
        assert p.root is not None
        return len(p.root.children.get(action, {})), int(p.root.n[action]), p.root.size()
    tree, root = p.tree, p.root
    c0 = int(tree.cn0[root])
    j = next(k for k in range(c0, c0 + int(tree.ncn[root])) if tree.c_action[k] == action)
    children, ch = 0, int(tree.c_child[j])
    while ch >= 0:
        children, ch = children + 1, int(tree.sibling[ch])
    return children, int(tree.c_n[j]), int(tree.size[0])


if __name__ == "__main__":
    raise SystemExit(main())
