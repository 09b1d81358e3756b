"""Small random planning tasks: items move through stages by instant rules and activities.

Each task has 1-3 items that must all reach the last of 2-4 stages (``st0`` .. ``stM``),
and 1-2 agents that are resources: an activity needs a free agent for its duration. Every
stage ``i`` has a way on to ``i + 1``, drawn as either

- an **instant** decision with random outcomes (success, failure: nothing happens, and
  sometimes a break or a slip back a stage), or
- an **activity** started by a decision (an agent and the item are busy for 1, 2 or 3 time
  units) whose ``Terminate`` rule draws the outcome;

and some stages get a **risky shortcut** to ``i + 2`` (or the last stage) that is quicker
but breaks the item with probability 0.2-0.5. A broken item is broken for good: either a
declared dead end, or (in about half the tasks) not declared, so the goal is silently out
of reach. WAIT is on; rewards: goal 100, step cost 1, dead end 50 when declared.

Everything is drawn from ``random.Random(seed)``: the same seed, the same text.
:func:`random_task` gives the text of one task; :func:`solvable_tasks` draws tasks until
the exact solver handles them within their horizon (at most ``max_states`` states, a
success probability above 0) and returns them with the solver's figures.

``python -m relplan.gen.random_tasks SEED`` prints a task.
"""

from __future__ import annotations

import argparse
import random
import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class Transition:
    """One way from stage ``src`` to stage ``dst``."""

    src: int
    dst: int
    kind: str  # "instant" or "activity"
    success: float
    fail: float
    broken: float
    back: float  # slip back to stage src - 1 (0 when src == 0)
    duration: float  # activities only


@dataclass(frozen=True)
class Spec:
    """What a random task is made of (drawn from the seed)."""

    seed: int
    items: int
    agents: int
    stages: int  # the last stage's index: items go st0 -> ... -> st{stages}
    starts: tuple[int, ...]  # each item's start stage
    transitions: tuple[Transition, ...]
    declared_dead_ends: bool
    horizon: int


def _probs(rng: random.Random, success: float, risky: float, can_go_back: bool) -> tuple:
    """(success, fail, broken, back) in hundredths, summing to exactly 1."""
    s = round(success * 100)
    rest = 100 - s
    broken = round(rest * risky)
    back = round((rest - broken) * rng.uniform(0, 0.5)) if can_go_back else 0
    fail = rest - broken - back
    return s / 100, fail / 100, broken / 100, back / 100


def spec(seed: int) -> Spec:
    """The random task for ``seed``."""
    rng = random.Random(seed)
    items = rng.choice((1, 2, 2, 3))
    agents = rng.choice((1, 2, 2))
    stages = rng.choice((2, 3, 3, 4)) if items < 3 else rng.choice((2, 3))
    starts = tuple(rng.choice((0, 0, 0, 1)) for _ in range(items))
    transitions = []
    for i in range(stages):
        kind = rng.choice(("instant", "activity", "activity"))
        risky = rng.choice((0.0, 0.0, 0.3, 0.6))
        s, f, b, k = _probs(rng, rng.uniform(0.5, 0.95), risky, i > 0)
        dur = float(rng.choice((1, 2, 3)))
        transitions.append(Transition(i, i + 1, kind, s, f, b, k, dur))
        if i + 2 <= stages and rng.random() < 0.5:
            # a risky shortcut: skips a stage, breaks the item with 20-50 %
            dst = stages if rng.random() < 0.3 else i + 2
            s = rng.uniform(0.5, 0.8)
            b = min(rng.uniform(0.2, 0.5), 1 - s)
            s_, f_, b_, _ = _probs(rng, s, b / (1 - s) if s < 1 else 0.0, False)
            kind = rng.choice(("instant", "activity"))
            transitions.append(Transition(i, dst, kind, s_, f_, b_, 0.0, 1.0))
    declared = rng.random() < 0.5
    horizon = 6 * items * stages + 10
    return Spec(seed, items, agents, stages, starts, tuple(transitions), declared, horizon)


def _num(x: float) -> str:
    text = f"{x:.2f}".rstrip("0").rstrip(".")
    return text[1:] if text.startswith("0.") else text


def _outcomes(t: Transition, src: str, dst: str, back: str, extra: str) -> list[tuple]:
    """(probability, literal text) of the outcomes with a positive probability."""
    out = [(t.success, f"{src}! {dst} {extra}"), (t.fail, f"{extra}")]
    out.append((t.broken, f"{src}! (broken X) {extra}"))
    if t.back > 0:
        out.append((t.back, f"{src}! {back} {extra}"))
    return [(p, text.strip()) for p, text in out if p > 0]


def random_task(seed: int) -> str:
    """The ``.rules`` text of the random task for ``seed``."""
    sp = spec(seed)
    items = [f"I{j + 1}" for j in range(sp.items)]
    agents = [f"A{k + 1}" for k in range(sp.agents)]
    activities = [
        f"  (work{n} agent item)" for n, t in enumerate(sp.transitions) if t.kind == "activity"
    ]
    breaks = any(t.broken > 0 for t in sp.transitions)
    if not breaks:
        ends = "nothing breaks."
    elif sp.declared_dead_ends:
        ends = "a broken item is a declared dead end."
    else:
        ends = "a broken item is a dead end nobody declared."
    lines = [
        f"# Random task {seed} (relplan.gen.random_tasks): {sp.items} item(s) through stages "
        f"st0 .. st{sp.stages}, {sp.agents} agent(s); {ends}",
        "",
        f"domain random_{seed}",
        "",
        "types { agent, item }",
        "",
        "objects {",
        f"  {', '.join(agents)} : agent",
        f"  {', '.join(items)} : item",
        "}",
        "",
        "predicates {",
        *(f"  (st{i} item)" for i in range(sp.stages + 1)),
        *(["  (broken item)"] if breaks else []),
        "  (busy thing)",
        "}",
        "",
    ]
    if activities:
        lines += ["activities {", *activities, "}", ""]
    lines += [
        "options {",
        "  wait = on",
        "  discount = 1.0",
        f"  horizon = {sp.horizon}",
        "}",
        "",
        "rewards {",
        "  goal = 100",
        "  step_cost = 1",
        f"  dead_end = {50 if sp.declared_dead_ends and breaks else 0}",
        "}",
        "",
    ]
    for n, t in enumerate(sp.transitions):
        src, dst = f"(st{t.src} X)", f"(st{t.dst} X)"
        back = f"(st{t.src - 1} X)"
        if t.kind == "instant":
            outs = _outcomes(t, src, dst, back, "")
            lines += [
                f"DecisionRule step{n} {{",
                "  X: item",
                f"  {{ {src} (busy X)! }}",
                *(f"  {{ {text} }}" if text else "  { }" for _, text in outs),
            ]
            if len(outs) > 1:
                lines.append(f"  p=[{' '.join(_num(p) for p, _ in outs)}]")
            lines += ["}", ""]
            continue
        act = f"(work{n} A X)"
        trigger = f"(Terminate work{n} A X)"
        lines += [
            f"DecisionRule start{n} {{",
            "  A: agent, X: item",
            f"  {{ {src} (busy A)! (busy X)! }}",
            f"  {{ {act}={t.duration:.1f} (busy A) (busy X) }}",
            "}",
            "",
            f"Rule end{n} {{",
            "  A: agent, X: item",
            f"  {{ {trigger} }}",
        ]
        outs = _outcomes(t, src, dst, back, f"{trigger}! {act}! (busy A)! (busy X)!")
        lines += [f"  {{ {text} }}" for _, text in outs]
        if len(outs) > 1:
            lines.append(f"  p=[{' '.join(_num(p) for p, _ in outs)}]")
        lines += ["}", ""]
    lines += [
        "start { " + " ".join(f"(st{s} {x})" for s, x in zip(sp.starts, items, strict=True)) + " }",
        "",
        "goal { " + " ".join(f"(st{sp.stages} {x})" for x in items) + " }",
        "",
    ]
    if sp.declared_dead_ends and breaks:
        lines += ["deadend broken_item {", "  X: item", "  { (broken X) }", "}", ""]
    return "\n".join(lines)


@dataclass(frozen=True)
class SolvedTask:
    """A random task with the exact solver's figures within its horizon."""

    seed: int
    text: str
    states: int
    success_probability: float
    expected_decisions: float | None


def solvable_tasks(
    count: int, seed: int = 0, max_states: int = 5_000, min_success: float = 0.5
) -> list[SolvedTask]:
    """``count`` random tasks the exact solver solves within their horizon (at most
    ``max_states`` reachable states, an optimal success probability of at least
    ``min_success``), drawn from the task seeds ``seed, seed + 1, ...`` in order: the same
    arguments, the same tasks. Tasks whose best policy usually fails are left out by
    default: a planner's success / P* on them cannot be measured in a few hundred
    episodes (its standard error is sqrt((1 - P*) / (P* n)))."""
    from relplan.ground import ground
    from relplan.lang import load_text
    from relplan.plan.exact import StateSpaceTooLarge, solve

    out: list[SolvedTask] = []
    s = seed
    while len(out) < count:
        text = random_task(s)
        result = load_text(text, name=f"random-{s}.rules")
        if result.domain is None:  # a bug in the generator, not bad luck
            raise ValueError(
                f"random task {s} does not load: "
                + "; ".join(d.headline() for d in result.diagnostics if d.is_error)
            )
        task = ground(result.domain)
        try:
            sol = solve(task, max_states=max_states, include_horizon=True)
        except StateSpaceTooLarge:
            s += 1
            continue
        if sol.success_probability > 0 and sol.success_probability >= min_success:
            out.append(
                SolvedTask(
                    s, text, sol.reachable_states, sol.success_probability, sol.expected_decisions
                )
            )
        s += 1
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m relplan.gen.random_tasks", description="Print the random task SEED."
    )
    p.add_argument("seed", type=int)
    args = p.parse_args(argv)
    sys.stdout.write(random_task(args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
