"""The benchmark suite: every planner x heuristic on every suite domain, against the optimum.

    python benchmarks/bench_suite.py                      # the full grid (long: run under nice)
    python benchmarks/bench_suite.py --episodes 5 --domains tireworld crossing --planners mc default
    python benchmarks/bench_suite.py --markdown suite.md --figure docs/figures/suite

For each domain of the suite (the six domains written for issue 14, the thesis's toolbox,
and the earlier shipped domains), each planner setting and each heuristic, it runs
``--episodes`` episodes (seed 0, episode i seeded by (0, i) as ``relplan run`` does) and
reports the success rate, mean steps of the successful episodes, mean return and planning
milliseconds per decision; where the exact solver finishes (at most ``--max-states``
states) also the optimal success probability within the horizon (P*) and success / P*.
A cell stops early when its episodes have used ``--cell-seconds`` of planning time (the
episodes it ran are reported; the table says how many).

Planner settings (``--planners``), all at N = 100 simulations per decision but the default
(its own budget, :data:`relplan.plan.defaults.DEFAULT`):

- ``mc``: the thesis's flat Monte-Carlo (max backup, random first actions); with a
  heuristic, rollouts truncated after 5 decisions (``relplan run --heuristic H``);
- ``mc-mean``: mean backup, round-robin first actions, rollouts to the episode's horizon
  (``--rollout-horizon remaining``); with a heuristic, truncated after 3;
- ``uct``: the Python UCT; with a heuristic, new leaves valued by it (depth 0);
- ``thts``: the compiled THTS with MaxUCT backups; with a heuristic, new decision nodes
  initialised from it (PROST) and leaves valued by it;
- ``thts-rollout``: the same, but leaves valued by a random rollout to the end of the
  episode (the heuristic only initialises new decision nodes);
- ``default``: what ``relplan run FILE`` runs with no planner options
  (:data:`relplan.plan.defaults.DEFAULT`); its heuristic column is the heuristic given on
  top of it.

Milliseconds are planning time on whatever machine runs it; compare them within one run
only (the CPU is printed). Ratios to the exact optimum do not depend on the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relplan.ground import GroundTask, ground
from relplan.lang.load import load_file
from relplan.plan.defaults import DEFAULT, PlannerSetting, build_planner
from relplan.plan.episode import run_episode
from relplan.plan.exact import StateSpaceTooLarge, solve
from relplan.plan.heuristic import HeuristicError, HeuristicRequest, make_heuristic
from relplan.plan.protocol import make_simulator_for

ROOT = Path(__file__).resolve().parents[1]
SUITE = [
    "tireworld",
    "crossing",
    "elevator",
    "slippery-blocks",
    "sysadmin",
    "delivery",
    "toolbox",
]
HEURISTICS = ["none", "goal-count", "hmax", "hadd", "hff"]

PLANNERS: dict[str, tuple[PlannerSetting, PlannerSetting]] = {
    # name: (setting without a heuristic, setting with one)
    "mc": (PlannerSetting("mc"), PlannerSetting("mc", depth=5)),
    "mc-mean": (
        PlannerSetting(
            "mc", backup="mean", first_action="round-robin", rollout_horizon="remaining"
        ),
        PlannerSetting(
            "mc", backup="mean", first_action="round-robin", rollout_horizon="remaining", depth=3
        ),
    ),
    "uct": (PlannerSetting("uct"), PlannerSetting("uct", depth=0)),
    "thts": (
        PlannerSetting("thts", backup="maxuct"),
        PlannerSetting("thts", backup="maxuct", init="heuristic", depth=0),
    ),
    "thts-rollout": (
        PlannerSetting("thts", backup="maxuct"),
        PlannerSetting("thts", backup="maxuct", init="heuristic"),
    ),
    "default": (DEFAULT, DEFAULT),
}


@dataclass
class Cell:
    domain: str
    planner: str
    heuristic: str
    episodes: int
    successes: int
    mean_steps: float | None
    mean_return: float
    ms_per_decision: float
    optimum: float | None
    note: str = ""

    @property
    def success(self) -> float:
        return self.successes / self.episodes if self.episodes else math.nan

    @property
    def ratio(self) -> float | None:
        if self.optimum is None or not self.episodes or self.optimum <= 0:
            return None
        return self.success / self.optimum


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def optimum(task: GroundTask, max_states: int) -> tuple[float | None, int | None]:
    try:
        sol = solve(task, max_states=max_states, include_horizon=True)
    except StateSpaceTooLarge:
        return None, None
    return sol.success_probability, sol.reachable_states


def run_cell(
    task: GroundTask,
    path: Path,
    planner: str,
    heuristic: str,
    episodes: int,
    cell_seconds: float,
    p_star: float | None,
) -> Cell:
    plain, with_h = PLANNERS[planner]
    if planner == "default":
        setting = DEFAULT if heuristic == "none" else DEFAULT.with_heuristic(heuristic)
    else:
        setting = plain if heuristic == "none" else dataclasses.replace(with_h, heuristic=heuristic)
    try:
        h = None
        if setting.heuristic != "none" or setting.depth is not None:
            request = HeuristicRequest(task=task, domain_path=path, quiet=True)
            h = make_heuristic(setting.heuristic, request)
        the_planner = build_planner(task, setting, h)
    except (HeuristicError, ValueError) as exc:
        return Cell(path.stem, planner, heuristic, 0, 0, None, math.nan, math.nan, p_star, str(exc))
    sim = make_simulator_for(task)
    # one decision first, untimed: compiling numba code (the kernel, thts) is not planning
    the_planner.plan(sim.reset(1, np.random.default_rng(0)), np.random.default_rng(0))
    the_planner.reset()
    results = []
    spent = 0.0
    for i in range(episodes):
        r = run_episode(task, the_planner, 0, i, simulator=sim, keep_records=False)
        results.append(r)
        spent += r.seconds
        if spent > cell_seconds and i + 1 < episodes:
            break
    ok = [r for r in results if r.success]
    decisions = sum(r.steps for r in results)
    return Cell(
        domain=path.stem,
        planner=planner,
        heuristic=heuristic,
        episodes=len(results),
        successes=len(ok),
        mean_steps=sum(r.steps for r in ok) / len(ok) if ok else None,
        mean_return=sum(r.return_ for r in results) / len(results),
        ms_per_decision=1000 * spent / max(decisions, 1),
        optimum=p_star,
        note="" if len(results) == episodes else f"stopped after {len(results)} episodes",
    )


def markdown(cells: list[Cell], cpu: str, episodes: int) -> str:
    lines = [
        f"Suite run: {episodes} episodes per cell (fewer where a cell hit its time budget: "
        f"n column), N = 100 simulations per decision, seed 0; CPU: {cpu}.",
        "",
        "| domain | P* | planner | heuristic | n | success | success / P* | steps | return "
        "| ms / decision |",
        "| --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for c in cells:
        if not c.episodes:
            lines.append(
                f"| {c.domain} | {_f(c.optimum, 3)} | {c.planner} | {c.heuristic} | 0 | "
                f"— | — | — | — | — ({c.note}) |"
            )
            continue
        lines.append(
            f"| {c.domain} | {_f(c.optimum, 3)} | {c.planner} | {c.heuristic} | {c.episodes} "
            f"| {c.success:.0%} | {_f(c.ratio, 2)} | {_f(c.mean_steps, 1)} "
            f"| {c.mean_return:.1f} | {c.ms_per_decision:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _f(x: float | None, digits: int) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def figure(cells: list[Cell], stem: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    domains = list(dict.fromkeys(c.domain for c in cells))
    settings = list(dict.fromkeys((c.planner, c.heuristic) for c in cells))
    grid = np.full((len(settings), len(domains)), np.nan)
    counts = np.zeros_like(grid)
    for c in cells:
        if c.episodes:
            counts[settings.index((c.planner, c.heuristic)), domains.index(c.domain)] = c.episodes
            value = c.ratio if c.ratio is not None else c.success
            grid[settings.index((c.planner, c.heuristic)), domains.index(c.domain)] = min(
                value, 1.2
            )
    fig, ax = plt.subplots(figsize=(1.2 * len(domains) + 3, 0.45 * len(settings) + 1.5))
    im = ax.imshow(grid, vmin=0, vmax=1.1, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(domains)), domains, rotation=30, ha="right")
    ax.set_yticks(range(len(settings)), [f"{p} / {h}" for p, h in settings])
    for (i, j), v in np.ndenumerate(grid):
        if np.isfinite(v):
            label = f"{v:.2f}\nn={int(counts[i, j])}"
            ax.text(j, i, label, ha="center", va="center", fontsize=6.5, color="w")
    fig.colorbar(im, ax=ax, label="success / P* (success where P* is unknown)")
    ax.set_title("relplan suite: planner / heuristic against the optimum")
    save_figure(fig, stem)


def save_figure(fig: Any, stem: Path) -> None:
    """``fig`` to STEM.png and STEM.svg (each written whole, then moved into place)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    stem.parent.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        tmp = stem.with_name(f".{stem.name}.tmp.{ext}")
        fig.savefig(tmp, dpi=110)
        tmp.replace(stem.with_suffix(f".{ext}"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--domains", nargs="+", default=SUITE)
    p.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=list(PLANNERS))
    p.add_argument("--heuristics", nargs="+", default=HEURISTICS)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--cell-seconds", type=float, default=120.0)
    p.add_argument("--max-states", type=int, default=100_000)
    p.add_argument("--markdown", type=Path, default=None)
    p.add_argument("--figure", type=Path, default=None, help="path stem for .png and .svg")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    cpu = cpu_name()
    print(f"CPU: {cpu}", flush=True)
    cells: list[Cell] = []
    for name in args.domains:
        path = ROOT / "domains" / f"{name}.rules"
        result = load_file(path)
        assert result.domain is not None, name
        task = ground(result.domain)
        t0 = time.perf_counter()
        p_star, states = optimum(task, args.max_states)
        print(
            f"{name}: P* = {_f(p_star, 4)} ({states or 'too many'} states, "
            f"{time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
        for planner in args.planners:
            for heuristic in args.heuristics:
                c = run_cell(
                    task, path, planner, heuristic, args.episodes, args.cell_seconds, p_star
                )
                cells.append(c)
                print(
                    f"  {planner:8s} {heuristic:10s} n={c.episodes:3d} success={c.success:.2f} "
                    f"ratio={_f(c.ratio, 2)} steps={_f(c.mean_steps, 1)} "
                    f"ms={c.ms_per_decision:.1f} {c.note}",
                    flush=True,
                )
    text = markdown(cells, cpu, args.episodes)
    sys.stdout.write(text)
    for target, content in ((args.markdown, text), (args.json, None)):
        if target is None:
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.tmp")
        if content is None:
            content = json.dumps([c.__dict__ for c in cells], indent=1, allow_nan=True)
        tmp.write_text(content, encoding="utf-8")
        tmp.replace(target)
    if args.figure is not None:
        figure(cells, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
